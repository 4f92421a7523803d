"""IK stage behaviour: per-frame failures, bad input, output file, the thigh-less fit itself."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biofatigue.model import frame_in_base, offset_frames
from biofatigue.errors import ValidationError
from biofatigue.ik import IKConfig, InverseKinematics, fit_knee_angle, knee_geometry, shank_measurement
from biofatigue.ik._thighless import relative_heading
from biofatigue.io import OrientationTable, read_table


def test_failed_frames_are_reported_not_interpolated(duo_case):
    rec, cal = duo_case
    o = cal.orientations_
    q = o.quaternions.copy()
    t_bad = [3.0, 3.015625 + 0.015625, 3.25]
    idx = [int(np.argmin(np.abs(o.time_s - tb))) for tb in t_bad]
    q[idx, o.labels.index("tibia_r_imu")] = np.nan
    table = OrientationTable(o.time_s, o.labels, q)
    ik = InverseKinematics(IKConfig(time_range_s=(2.9, 3.4), thighless="off")).run(cal.model_, table)
    failed = ik.failures_[ik.failures_["kind"] == "failed"]
    t_rel = ik.coordinates_.index.to_numpy()
    assert sorted(failed["time_s"]) == pytest.approx(sorted(o.time_s[idx]))
    assert all("tibia_r_imu" in r for r in failed["reason"])
    assert list(failed["frame"]) == [int(np.argmin(np.abs(t_rel - o.time_s[i]))) for i in idx]
    rows = ik.coordinates_.loc[o.time_s[idx]]
    assert rows.isna().all().all()  # NaN, not interpolated
    good = ik.coordinates_.drop(index=o.time_s[idx])
    assert np.isfinite(good["hip_flexion_r"]).all()
    assert ik.report_["failed_frames"] == 3


def test_missing_required_sensor_is_a_clear_error(duo_case):
    rec, cal = duo_case
    table = cal.orientations_.select([lab for lab in cal.orientations_.labels if lab != "pelvis_imu"])
    with pytest.raises(ValidationError, match="pelvis_imu"):
        InverseKinematics().run(cal.model_, table)


def test_thighless_on_without_accelerations_is_an_error(duo_case):
    rec, cal = duo_case
    with pytest.raises(ValidationError, match="accelerations"):
        InverseKinematics(IKConfig(thighless="on")).run(cal.model_, cal.orientations_)


def test_time_range_outside_data_is_an_error(duo_case):
    rec, cal = duo_case
    with pytest.raises(ValidationError, match="outside the data"):
        InverseKinematics(IKConfig(time_range_s=(100.0, 101.0))).run(cal.model_, cal.orientations_)


def test_bad_config_values():
    with pytest.raises(ValidationError, match="thigh-less"):
        IKConfig(thighless="maybe")
    with pytest.raises(ValidationError, match="accuracy"):
        IKConfig(accuracy=0.0)


def test_written_mot_degrees_with_beta_in_radians(duo_case, tmp_path):
    rec, cal = duo_case
    ik = InverseKinematics(IKConfig(time_range_s=(1.0, 1.2), thighless="off")).run(cal.model_, cal.orientations_)
    path = ik.write(tmp_path / "ik.mot")
    table = read_table(path)
    assert table.in_degrees is True
    assert "vectorised orientation IK" in table.header  # the header names the engine
    slow = InverseKinematics(IKConfig(time_range_s=(1.0, 1.2), thighless="off", engine="opensim")).run(
        cal.model_, cal.orientations_)
    assert "OrientationsReference" in read_table(slow.write(tmp_path / "ik_opensim.mot")).header
    assert (tmp_path / "ik_report.json").is_file()
    np.testing.assert_allclose(table.data["hip_flexion_r"].to_numpy(),
                               np.degrees(ik.coordinates_["hip_flexion_r"].to_numpy()), atol=1e-9)
    np.testing.assert_allclose(table.data["knee_angle_r_beta"].to_numpy(),
                               ik.coordinates_["knee_angle_r_beta"].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(table.data["pelvis_ty"].to_numpy(), ik.coordinates_["pelvis_ty"].to_numpy())


def _measurement(rec, cal, side, shank_heading_deg=0.0):
    frames = offset_frames(cal.model_)
    lab = cal.orientations_.labels
    q = cal.orientations_.quaternions

    def parts(name):
        _, qm, pos = frame_in_base(frames[name])
        mount = Rotation.from_quat(qm, scalar_first=True)
        j = lab.index(name)
        return Rotation.from_quat(q[:, j], scalar_first=True) * mount.inv(), mount, pos, j

    rp, mp, pp, jp = parts("pelvis_imu")
    rt, mt, pt, jt = parts(f"tibia_{side}_imu")
    rt = Rotation.from_rotvec([0.0, np.radians(shank_heading_deg), 0.0]) * rt  # Earth-frame drift
    geo = knee_geometry(cal.model_, f"tibia_{side}")
    meas = shank_measurement(geo, pelvis_rot=rp, pelvis_mount=mp, pelvis_acc=rec.acc_m_s2[:, jp],
                             pelvis_gyro=rec.gyro_rad_s[:, jp], pelvis_sensor_pos_m=pp,
                             shank_rot=rt, shank_mount=mt, shank_acc=rec.acc_m_s2[:, jt],
                             shank_gyro=rec.gyro_rad_s[:, jt], shank_sensor_pos_m=pt,
                             dt=1.0 / 64.0)
    return geo, meas


def test_heading_shifted_measurement_is_shank_measurement_of_turned_shank(duo_case):
    """The heading search's measurement, computed once for all headings, equals
    shank_measurement with the shank orientations turned about the vertical."""
    from biofatigue.ik._thighless import HeadingShiftedMeasurement

    rec, cal = duo_case
    frames = offset_frames(cal.model_)
    lab, q = cal.orientations_.labels, cal.orientations_.quaternions

    def parts(name):
        _, qm, pos = frame_in_base(frames[name])
        mount = Rotation.from_quat(qm, scalar_first=True)
        j = lab.index(name)
        return dict(rot=Rotation.from_quat(q[:, j], scalar_first=True) * mount.inv(), mount=mount, pos=pos,
                    acc=rec.acc_m_s2[:, j], gyro=rec.gyro_rad_s[:, j])

    p, t = parts("pelvis_imu"), parts("tibia_l_imu")
    geo = knee_geometry(cal.model_, "tibia_l")
    kw = dict(pelvis_mount=p["mount"], pelvis_acc=p["acc"], pelvis_gyro=p["gyro"], pelvis_sensor_pos_m=p["pos"],
              shank_mount=t["mount"], shank_acc=t["acc"], shank_gyro=t["gyro"], shank_sensor_pos_m=t["pos"],
              dt=1.0 / 64.0)
    shifted = HeadingShiftedMeasurement(geo, pelvis_rot=p["rot"], shank_rot=t["rot"], **kw)
    for delta_deg in (0.0, 7.5, -12.0):
        d = np.radians(delta_deg)
        ref = shank_measurement(geo, pelvis_rot=p["rot"],
                                shank_rot=Rotation.from_rotvec([0.0, -d, 0.0]) * t["rot"], **kw)
        got = shifted(d)
        for a, b in ((got.omega_rad_s, ref.omega_rad_s), (got.alpha_rad_s2, ref.alpha_rad_s2),
                     (got.relative_m_s2, ref.relative_m_s2)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_vectorised_stage_is_repeatable(duo_case):
    """Two runs of the default (vectorised, thigh-less) stage on the same input: the same angles,
    bit for bit (no state carried between runs, no order-dependent sums)."""
    rec, cal = duo_case
    runs = [InverseKinematics(IKConfig(time_range_s=(0.0, 5.0))).run(
        cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
        static_window_s=cal.window_s_) for _ in range(2)]
    assert runs[0].engine_ == "vectorised" and runs[0].thighless_
    np.testing.assert_array_equal(runs[0].coordinates_.to_numpy(), runs[1].coordinates_.to_numpy())
    assert set(runs[0].timings_s_) >= {"stage", "solve", "thighless", "thighless_heading_search"}


def test_knee_fit_recovers_truth_and_needs_the_accelerations(duo_case):
    rec, cal = duo_case
    geo, meas = _measurement(rec, cal, "r")
    anchor = (rec.time_s >= cal.window_s_[0]) & (rec.time_s <= cal.window_s_[1])
    q, info = fit_knee_angle(geo, meas, 1 / 64.0, anchor=anchor)
    truth = rec.true_coordinates["knee_angle_r"].to_numpy()
    assert info["converged"]
    assert np.degrees(np.sqrt(np.mean((q - truth) ** 2))) < 1.0
    # with the measurement removed (all samples invalid) only prior + anchor remain: no knee flexion
    q0, _ = fit_knee_angle(geo, meas, 1 / 64.0, anchor=anchor, valid=np.zeros(len(q), bool))
    assert np.degrees(np.sqrt(np.mean((q0 - truth) ** 2))) > 10.0


def test_knee_geometry_matches_model_fk(ik_model):
    """H(q) from the table equals the hip centre found by OpenSim FK at a knee angle off the grid."""
    from biofatigue._opensim import opensim

    osim = opensim()
    geo = knee_geometry(ik_model, "tibia_l")
    m = osim.Model(ik_model)
    state = m.initSystem()
    q = np.radians(37.3)
    m.getCoordinateSet().get("knee_angle_l").setValue(state, q, False)
    m.getCoordinateSet().get("knee_angle_l_beta").setValue(state, q, False)
    m.realizePosition(state)
    hip = m.getJointSet().get("hip_l").getChildFrame()
    p = hip.findStationLocationInAnotherFrame(state, osim.Vec3(0.0), m.getBodySet().get("tibia_l"))
    np.testing.assert_allclose(geo.hip_in_tibia(np.array([q]))[0], [p.get(0), p.get(1), p.get(2)], atol=1e-6)
    assert geo.femur_body == "femur_l" and geo.pelvis_body == "pelvis" and geo.coordinate == "knee_angle_l"


def test_knee_tables_by_batched_fk_match_opensim_fk(ik_model, monkeypatch):
    """The knee tables come from batched FK; OpenSim's FK, point by point, is the fallback for
    models batched FK cannot read: both give the same geometry."""
    import biofatigue.ik._thighless as thighless

    batched = knee_geometry(ik_model, "tibia_r")

    def unreadable(*args, **kwargs):
        raise ValidationError("joint type not supported by batched kinematics")

    monkeypatch.setattr(thighless, "_knee_table", unreadable)
    by_opensim = knee_geometry(ik_model, "tibia_r")
    q = np.linspace(*batched.range_rad, 301)
    np.testing.assert_allclose(batched.hip_in_tibia(q), by_opensim.hip_in_tibia(q), rtol=0, atol=1e-8)
    np.testing.assert_allclose(batched.hip_in_tibia_dq(q), by_opensim.hip_in_tibia_dq(q), rtol=0, atol=1e-6)
    np.testing.assert_allclose(batched.tibia_in_femur(q).as_rotvec(), by_opensim.tibia_in_femur(q).as_rotvec(),
                               rtol=0, atol=1e-8)
    np.testing.assert_allclose(batched.hip_in_pelvis_m, by_opensim.hip_in_pelvis_m, rtol=0, atol=1e-12)


def test_head_and_wrist_sensors_are_not_used_by_default(duo_case):
    rec, cal = duo_case
    o = cal.orientations_
    extra = ["head_imu", "hand_r_imu"]
    q = np.concatenate([o.quaternions, o.quaternions[:, :2]], axis=1)  # any orientation will do
    table = OrientationTable(o.time_s, o.labels + extra, q)
    ik = InverseKinematics(IKConfig(time_range_s=(1.0, 1.1), thighless="off")).run(cal.model_, table)
    assert not set(extra) & set(ik.labels_used_)
    assert set(extra) <= set(ik.report_["unused_labels"])
    assert "arm_flex_r" in ik.locked_coordinates_


def test_relative_heading_search_finds_shank_drift(duo_case):
    """A shank sensor whose Earth frame turned 8 deg (about the vertical) after calibration."""
    rec, cal = duo_case
    anchor = (rec.time_s >= cal.window_s_[0]) & (rec.time_s <= cal.window_s_[1])
    truth = rec.true_coordinates["knee_angle_r"].to_numpy()

    def fit(delta_rad):
        geo, meas = _measurement(rec, cal, "r", shank_heading_deg=8.0 - np.degrees(delta_rad))
        return fit_knee_angle(geo, meas, 1 / 64.0, anchor=anchor)

    q_bad, _ = fit(0.0)
    delta, _ = relative_heading(lambda d: fit(d)[1]["cost"], np.radians(15.0))
    assert np.degrees(delta) == pytest.approx(8.0, abs=1.5)
    q_fixed, _ = fit(delta)
    rmse = lambda q: np.degrees(np.sqrt(np.mean((q - truth) ** 2)))  # noqa: E731
    assert rmse(q_fixed) < 1.0 < rmse(q_bad)



def test_ik_runs_with_one_math_thread_whatever_the_caller_set(duo_case, monkeypatch):
    """The thigh-less fit is sensitive to BLAS summation order, so IK runs with one BLAS thread
    whatever the caller set (biofatigue/_threads.py); the caller's setting is restored after.
    The knee fit (the real one) is wrapped to record the thread counts it ran under."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import biofatigue.ik._solver as solver

    seen = []
    real_fit = solver.fit_knee_angle

    def recording_fit(*args, **kwargs):
        seen.append({i["filepath"]: i["num_threads"] for i in threadpool_info()})
        return real_fit(*args, **kwargs)

    monkeypatch.setattr(solver, "fit_knee_angle", recording_fit)
    rec, cal = duo_case
    results = []
    for threads in (2, 1):
        seen.clear()
        with threadpool_limits(limits=threads):
            ik = InverseKinematics(IKConfig(time_range_s=(1.0, 4.0))).run(
                cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2,
                static_window_s=cal.window_s_)
            after = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
        results.append(ik.coordinates_.to_numpy())
        assert seen and all(n == 1 for counts in seen for n in counts.values()), seen
        assert all(n == threads for p, n in after.items() if "opensim" not in p), after
    np.testing.assert_array_equal(results[0], results[1])
