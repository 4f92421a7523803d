"""Calibration: sensor-to-OpenSim rotation, heading, static window, IMUPlacer offsets."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biofatigue.calibration import (
    CalibrationConfig,
    ImuCalibration,
    detect_static_window,
    heading_from_base_axis,
    mean_quaternion,
)
from biofatigue.errors import ValidationError
from biofatigue.io import OrientationTable, read_orientations

HEADING_DEG = 40.0  # the Earth-frame heading the fixtures use (checked against rec below)


def angle_deg(q1, q2):
    r = Rotation.from_quat(q1, scalar_first=True).inv() * Rotation.from_quat(q2, scalar_first=True)
    return float(np.degrees(r.magnitude()))


def test_mean_quaternion_is_sign_invariant_and_exact_for_symmetric_spread():
    base = Rotation.from_euler("xyz", [10, -20, 30], degrees=True)
    spread = Rotation.from_rotvec(np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.05, 0], [0, -0.05, 0]]))
    q = (base * spread).as_quat(scalar_first=True)
    q[1] *= -1  # the same orientation, other hemisphere
    m = mean_quaternion(q)
    assert angle_deg(m, base.as_quat(scalar_first=True)) < 1e-6


def test_projected_base_axis_heading_ignores_pitch():
    # a base sensor whose forward axis (x) is pitched 20 deg up, heading 40 deg about y
    r = Rotation.from_rotvec([0, np.radians(40), 0]) * Rotation.from_rotvec([0, 0, np.radians(20)])
    h = heading_from_base_axis(r.as_quat(scalar_first=True), "x")
    assert np.degrees(h) == pytest.approx(40.0, abs=1e-9)
    h_neg = heading_from_base_axis(r.as_quat(scalar_first=True), "-x")
    assert np.degrees(h_neg) == pytest.approx(40.0 - 180.0, abs=1e-9)
    with pytest.raises(ValidationError, match="axis"):
        heading_from_base_axis(r.as_quat(scalar_first=True), "w")


def test_calibration_recovers_mounting_heading_and_window(clean_rec, cal_model, cal_motion):
    rec, table = clean_rec
    assert np.degrees(rec.earth_heading_rad) == HEADING_DEG
    cal = ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    res = cal.result_
    assert res.heading_method == "walking"
    assert res.heading_deg == pytest.approx(HEADING_DEG, abs=0.5)
    assert res.window_detected
    assert res.window_s[0] == pytest.approx(0.0, abs=0.02)
    assert cal_motion.static_s - 0.5 < res.window_s[1] <= cal_motion.static_s
    for lab in rec.labels:
        err = angle_deg(res.offsets[lab]["quaternion_wxyz"], rec.mounting[lab])
        assert err < 0.5, (lab, err)
        np.testing.assert_allclose(res.offsets[lab]["position_m"], rec.sensor_positions_m[lab], atol=1e-12)
    # pre-rotated orientations: in the static pose every sensor = its body's default pose x mounting
    j = rec.labels.index("pelvis_imu")
    q_body = (Rotation.from_quat(cal.orientations_.quaternions[0, j], scalar_first=True)
              * Rotation.from_quat(rec.mounting["pelvis_imu"], scalar_first=True).inv())
    assert np.degrees(q_body.magnitude()) < 0.5  # pelvis default pose = identity in ground


def test_calibration_with_default_noise(noisy_rec, cal_model):
    rec, table = noisy_rec
    cal = ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    assert cal.result_.heading_deg == pytest.approx(HEADING_DEG, abs=2.0)
    for lab in rec.labels:
        assert angle_deg(cal.result_.offsets[lab]["quaternion_wxyz"], rec.mounting[lab]) < 1.5


def test_base_axis_heading_option(clean_rec, cal_model):
    rec, table = clean_rec
    cfg = CalibrationConfig(base_imu="pelvis_imu", base_heading_axis="x")  # auto -> base_axis
    cal = ImuCalibration(cfg).run(table, cal_model, acc_m_s2=rec.acc_m_s2)
    assert cal.result_.heading_method == "base_axis"  # the explicit base sensor wins
    # the pelvis sensor's x axis, projected: truth heading plus the mounting's own yaw about y
    m = Rotation.from_quat(rec.mounting["pelvis_imu"], scalar_first=True)
    fwd = m.apply([1.0, 0.0, 0.0])
    yaw = np.degrees(np.arctan2(-fwd[2], fwd[0]))
    assert cal.result_.heading_deg == pytest.approx(HEADING_DEG + yaw, abs=0.5)
    assert not cal.result_.window_detected or cal.result_.window_s[1] > 1.0


def test_given_window_is_used_and_checked(clean_rec, cal_model):
    rec, table = clean_rec
    cal = ImuCalibration(CalibrationConfig(calibration_window_s=(0.5, 1.5))).run(
        table, cal_model, acc_m_s2=rec.acc_m_s2)
    assert cal.result_.window_s == (0.5, 1.5) and not cal.result_.window_detected
    assert not cal.result_.window_clipped and cal.result_.window_requested_s == (0.5, 1.5)
    t = table.time_s
    with pytest.raises(ValidationError, match="outside the data"):
        ImuCalibration(CalibrationConfig(calibration_window_s=(-3.0, t[0] - 1.0))).run(table, cal_model)
    with pytest.raises(ValidationError, match="outside the data"):
        ImuCalibration(CalibrationConfig(calibration_window_s=(t[-1] + 1.0, 50.0 + t[-1]))).run(table, cal_model)
    # a window reaching beyond the data is clipped to it (and says so)
    cal = ImuCalibration(CalibrationConfig(calibration_window_s=(-2.0, 1.0))).run(table, cal_model)
    assert cal.result_.window_s == (float(t[0]), 1.0) and cal.result_.window_clipped
    with pytest.raises(ValidationError, match="T1 > T0"):
        ImuCalibration(CalibrationConfig(calibration_window_s=(1.0, 0.5))).run(table, cal_model)


def test_no_static_window_says_how_to_give_one(clean_rec, cal_model, cal_motion):
    rec, table = clean_rec
    walking = rec.time_s >= cal_motion.static_s + 1.0
    cut = OrientationTable(rec.time_s[walking], table.labels, table.quaternions[walking])
    with pytest.raises(ValidationError, match="--calibration-window T0:T1"):
        ImuCalibration().run(cut, cal_model, gyro_rad_s=rec.gyro_rad_s[walking])


def test_static_window_found_from_noisy_orientations(clean_rec_128hz, cal_model, cal_motion):
    """Without gyroscopes the rates come from differentiated orientations, which carry about fs
    times the orientation noise: 0.1 deg white noise per axis at 128 Hz (DUO-GAIT's rate) gives
    ~0.3 rad/s per axis, twice the 0.15 rad/s threshold. The still start is found all the same."""
    rec, _ = clean_rec_128hz
    q = rec.quaternions_earth
    rng = np.random.default_rng(3)
    noise = Rotation.from_rotvec(np.radians(0.1) * rng.standard_normal((q.size // 4, 3)))
    noisy = (Rotation.from_quat(q.reshape(-1, 4), scalar_first=True) * noise).as_quat(scalar_first=True)
    cal = ImuCalibration().run(OrientationTable(rec.time_s, rec.labels, noisy.reshape(q.shape)),
                                     cal_model)
    t0, t1 = cal.window_s_
    assert cal.result_.window_detected
    assert t0 - rec.time_s[0] < 0.2 and t1 - t0 >= 1.0 and t1 <= rec.time_s[0] + cal_motion.static_s


def test_static_window_detector_on_synthetic_rates():
    t = np.arange(0, 6, 0.01)
    rate = np.zeros((len(t), 2, 3))
    rate[t > 2.0, :, 0] = 2.0
    t0, t1 = detect_static_window(t, rate, threshold_rad_s=0.15, min_duration_s=0.5, max_duration_s=3.0,
                                  search_s=10.0, smoothing_s=0.1, margin_s=0.25)
    assert t0 == 0.0 and 1.6 < t1 < 1.8


def test_write_outputs(clean_rec, cal_model, tmp_path):
    from biofatigue._opensim import opensim

    rec, table = clean_rec
    cal = ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    out = cal.write(tmp_path / "cal")
    back = read_orientations(out["orientations"])
    np.testing.assert_array_equal(back.quaternions, cal.orientations_.quaternions)
    report = json.loads(out["report"].read_text())
    assert report["heading_method"] == "walking" and "tibia_r_imu" in report["offsets"]
    m = opensim().Model(str(out["model"]))
    assert m.hasComponent("/bodyset/tibia_r/tibia_r_imu")


def test_mismatched_signals_are_rejected(clean_rec, cal_model):
    rec, table = clean_rec
    with pytest.raises(ValidationError, match="do not match"):
        ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s[:10])


def test_no_walk_after_the_window(clean_rec, cal_model, cal_motion):
    """Standing only: 'auto' falls back to no heading correction (reported); 'walking' fails."""
    rec, table = clean_rec
    still = rec.time_s < cal_motion.static_s
    cut = OrientationTable(rec.time_s[still], table.labels, table.quaternions[still])
    kw = dict(gyro_rad_s=rec.gyro_rad_s[still], acc_m_s2=rec.acc_m_s2[still])
    cal = ImuCalibration(CalibrationConfig(calibration_window_s=(0.0, 1.0))).run(cut, cal_model, **kw)
    assert cal.result_.heading_method == "none" and "fallback" in cal.result_.heading_details
    with pytest.raises(ValidationError, match="no stride"):
        ImuCalibration(CalibrationConfig(heading_method="walking", calibration_window_s=(0.0, 1.0))).run(
            cut, cal_model, **kw)


def _drifted(table, drift_deg: dict[str, float], moved: dict[str, float] | None = None):
    """The recording as a later segment would see it: each sensor's Earth frame turned by its
    drift about Earth vertical (z, on the left); ``moved``: sensors re-strapped, turned about
    their own x axis (on the right)."""
    q = table.quaternions.copy()
    for lab, d in drift_deg.items():
        j = table.labels.index(lab)
        r = Rotation.from_rotvec([0.0, 0.0, np.radians(d)]) * Rotation.from_quat(q[:, j], scalar_first=True)
        q[:, j] = r.as_quat(scalar_first=True)
    for lab, a in (moved or {}).items():
        j = table.labels.index(lab)
        r = Rotation.from_quat(q[:, j], scalar_first=True) * Rotation.from_rotvec([np.radians(a), 0.0, 0.0])
        q[:, j] = r.as_quat(scalar_first=True)
    return OrientationTable(table.time_s, list(table.labels), q)


DRIFT_DEG = {"pelvis_imu": 1.0, "torso_imu": -2.0, "tibia_r_imu": 4.0, "tibia_l_imu": 0.5,
             "calcn_r_imu": -3.0, "calcn_l_imu": 2.5}


def test_drift_since_the_first_segment_is_removed_on_the_earth_side(clean_rec, cal_model):
    """A later segment of the same recording, each sensor's Earth frame drifted about the
    vertical: calibrated on its own, each drift ends up in that sensor's offset on its segment
    (a turn about the segment's long axis); with the first segment as reference, each sensor's
    drift relative to the sacrum's is found and removed, and the offsets are the first
    segment's (the sacrum's own drift is shared and taken up by the heading)."""
    rec, table = clean_rec
    kw = dict(gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    later = _drifted(table, DRIFT_DEG)
    first = ImuCalibration().run(table, cal_model, **kw).result_
    alone = ImuCalibration().run(later, cal_model, **kw).result_
    cal = ImuCalibration().run(later, cal_model, **kw, reference=(table, rec.gyro_rad_s))
    drift = cal.result_.drift_realignment
    assert drift["base_imu"] == "pelvis_imu" and not drift["not_realigned"]
    shift = alone.heading_deg - first.heading_deg  # alone: the feet's drift moves the heading
    for lab, d in DRIFT_DEG.items():
        assert drift["drift_deg"][lab] == pytest.approx(d - DRIFT_DEG["pelvis_imu"], abs=0.05), lab
        assert drift["pose_difference_deg"][lab] < 0.05
        q_ref = first.offsets[lab]["quaternion_wxyz"]
        assert angle_deg(cal.result_.offsets[lab]["quaternion_wxyz"], q_ref) < 0.05, lab
        # calibrated alone: what the heading did not take up is in the offset
        assert angle_deg(alone.offsets[lab]["quaternion_wxyz"], q_ref) == pytest.approx(abs(d - shift), abs=0.2), lab
    assert alone.drift_realignment is None
    assert cal.result_.heading_deg == pytest.approx(first.heading_deg + DRIFT_DEG["pelvis_imu"], abs=0.3)


def _turn_between(cal, other, lab: str) -> float:
    """Angle (deg) about ground vertical between two calibrations' ground orientations of ``lab``
    (mean over the recording); the rest of the rotation must be nil."""
    j = cal.orientations_.labels.index(lab)
    r = (Rotation.from_quat(cal.orientations_.quaternions[:, j], scalar_first=True)
         * Rotation.from_quat(other.orientations_.quaternions[:, j], scalar_first=True).inv())
    v = r.as_rotvec(degrees=True)
    assert np.abs(v[:, [0, 2]]).max() < 1e-6 and np.ptp(v[:, 1]) < 1e-6
    return float(v[:, 1].mean())


def test_a_sensor_moved_between_segments_keeps_its_own_calibration(clean_rec, cal_model):
    """Tilted 12 deg between the segments: listed and left as it was (it differs from the
    calibration without a reference by the two headings' difference only); the others realigned."""
    rec, table = clean_rec
    kw = dict(gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    later = _drifted(table, DRIFT_DEG, moved={"tibia_l_imu": 12.0})
    alone = ImuCalibration().run(later, cal_model, **kw)
    cal = ImuCalibration().run(later, cal_model, **kw, reference=(table, rec.gyro_rad_s))
    drift = cal.result_.drift_realignment
    assert drift["not_realigned"] == ["tibia_l_imu"]
    assert drift["pose_difference_deg"]["tibia_l_imu"] == pytest.approx(12.0, abs=0.5)
    assert "tibia_l_imu" not in drift["drift_deg"]
    assert drift["drift_deg"]["tibia_r_imu"] == pytest.approx(3.0, abs=0.05)
    headings = alone.heading_deg_ - cal.heading_deg_
    assert _turn_between(cal, alone, "tibia_l_imu") == pytest.approx(headings, abs=1e-6)
    assert _turn_between(cal, alone, "tibia_r_imu") == pytest.approx(headings - 3.0, abs=0.05)


def test_drift_reference_window_is_detected_even_when_the_trial_window_is_given(clean_rec, cal_model):
    rec, table = clean_rec
    kw = dict(gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    detected = ImuCalibration().run(table, cal_model, **kw).window_s_
    cal = ImuCalibration(CalibrationConfig(calibration_window_s=(0.5, 1.5))).run(
        _drifted(table, DRIFT_DEG), cal_model, **kw, reference=(table, rec.gyro_rad_s))
    assert cal.window_s_ == pytest.approx((0.5, 1.5), abs=0.02)
    assert cal.result_.drift_realignment["reference_window_s"] == list(detected)
    assert cal.result_.drift_realignment["drift_deg"]["calcn_r_imu"] == pytest.approx(-4.0, abs=0.05)


def test_a_sensor_missing_from_the_reference_is_left_and_listed(clean_rec, cal_model):
    rec, table = clean_rec
    kw = dict(gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    keep = [lab for lab in table.labels if lab != "calcn_l_imu"]
    ref = table.select(keep)
    later = _drifted(table, DRIFT_DEG)
    alone = ImuCalibration().run(later, cal_model, **kw)
    cal = ImuCalibration().run(later, cal_model, **kw,
                               reference=(ref, rec.gyro_rad_s[:, [table.labels.index(k) for k in keep]]))
    drift = cal.result_.drift_realignment
    assert drift["not_in_reference"] == ["calcn_l_imu"] and "calcn_l_imu" not in drift["drift_deg"]
    headings = alone.heading_deg_ - cal.heading_deg_
    assert _turn_between(cal, alone, "calcn_l_imu") == pytest.approx(headings, abs=1e-6)


def test_a_moved_base_sensor_leaves_every_drift_and_says_why(clean_rec, cal_model):
    rec, table = clean_rec
    cal = ImuCalibration().run(_drifted(table, DRIFT_DEG, moved={"pelvis_imu": 10.0}), cal_model,
                               gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
                               reference=(table, rec.gyro_rad_s))
    assert "pelvis_imu" in cal.result_.drift_realignment["skipped"]
    assert "base sensor" in cal.result_.drift_realignment["skipped"]


def test_drift_reference_is_validated():
    with pytest.raises(ValidationError, match="drift reference"):
        CalibrationConfig(drift_reference="previous")
    with pytest.raises(ValidationError, match="drift_pose_tolerance_deg"):
        CalibrationConfig(drift_pose_tolerance_deg=0.0)


def test_a_reference_without_a_static_window_leaves_the_drift_and_says_why(clean_rec, cal_model):
    rec, table = clean_rec
    walking = table.time_s > 2.5
    ref = OrientationTable(table.time_s[walking], list(table.labels), table.quaternions[walking])
    alone = ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    cal = ImuCalibration().run(table, cal_model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
                               reference=(ref, rec.gyro_rad_s[walking]))
    assert "static" in cal.result_.drift_realignment["skipped"]
    for lab in rec.labels:
        assert cal.result_.offsets[lab] == alone.result_.offsets[lab]
