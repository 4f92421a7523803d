"""The vectorised IK engine against OpenSim's InverseKinematicsSolver (the ``opensim`` engine) on
the same calibrated inputs, and against truth.

Bar: <= 0.5 deg RMS difference to OpenSim on every observed coordinate; against truth no worse
than OpenSim's own result + 0.05 deg. Datasets: virtual DUO-GAIT sensors on the project's model
(thigh-less method, synthetic-preset noise), the OpenSense sensor set with thigh sensors, the
official Rajagopal 2016 model (``../shared/reference``) with DUO-GAIT sensors and an unlocked
subtalar, and the OpenSense tutorial's real Xsens walking on the official OpenSense model
calibrated by OpenSim's IMUPlacer (``../shared/real/opensense``). OpenSim computes every
reference here.
"""

from __future__ import annotations


import numpy as np
import pytest

from biofatigue.errors import ValidationError
from biofatigue.ik import IKConfig, InverseKinematics
from biofatigue.io import OrientationTable

MAX_RMS_VS_OPENSIM_DEG = 0.5
TRUTH_SLACK_DEG = 0.05


def _run(cal, rec=None, engine="vectorised", **cfg):
    kw = {}
    if rec is not None:
        kw = dict(gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2, static_window_s=cal.window_s_)
    return InverseKinematics(IKConfig(engine=engine, **cfg)).run(cal.model_, cal.orientations_, **kw)


def _observed(ik):
    """Coordinates the solver moves (not locked, not coupled, not translations)."""
    locked = set(ik.report_["locked"])
    return [c for c in ik.coordinates_.columns
            if c not in locked and not c.endswith("_beta") and np.ptp(ik.coordinates_[c].to_numpy()) > 0]


def _rms_deg(a, b, cols):
    wrap = lambda x: (x + 180.0) % 360.0 - 180.0  # noqa: E731
    return {c: float(np.sqrt(np.nanmean(wrap(np.degrees(a[c].to_numpy() - b[c].to_numpy())) ** 2)))
            for c in cols}


def _compare(vec, ref, truth=None):
    assert vec.report_["engine"] == "vectorised" and ref.report_["engine"] == "opensim"
    assert list(vec.coordinates_.columns) == list(ref.coordinates_.columns)
    cols = _observed(ref)
    assert set(cols) == set(_observed(vec))
    rms = _rms_deg(vec.coordinates_, ref.coordinates_, cols)
    bad = {c: round(v, 3) for c, v in rms.items() if not v <= MAX_RMS_VS_OPENSIM_DEG}
    assert not bad, f"RMS difference to OpenSim over {MAX_RMS_VS_OPENSIM_DEG} deg: {bad}"
    # what the solver does not move is identical (locks, unobserved coordinates at defaults)
    for c in set(vec.coordinates_.columns) - set(cols):
        if c.endswith("_beta"):
            continue
        assert np.nanmax(np.abs(vec.coordinates_[c] - ref.coordinates_[c])) < np.radians(0.01), c
    if truth is not None:
        t = truth.loc[vec.coordinates_.index]
        tc = [c for c in cols if c in t.columns]
        e_vec = _rms_deg(vec.coordinates_, t, tc)
        e_ref = _rms_deg(ref.coordinates_, t, tc)
        worse = {c: (round(e_vec[c], 3), round(e_ref[c], 3)) for c in tc
                 if not e_vec[c] <= e_ref[c] + TRUTH_SLACK_DEG}
        assert not worse, f"vectorised worse than OpenSim against truth (vec, opensim): {worse}"
    return rms


@pytest.fixture(scope="module")
def duo_pair(duo_case):
    rec, cal = duo_case
    return rec, _run(cal, rec), _run(cal, rec, engine="opensim")


def test_duo_gait_thighless_matches_opensim_and_truth(duo_pair):
    rec, vec, ref = duo_pair
    assert vec.report_["thighless"] and vec.report_["sensors"] == ref.report_["sensors"]
    rms = _compare(vec, ref, rec.true_coordinates)
    assert {"hip_flexion_r", "knee_angle_l", "ankle_angle_r", "lumbar_extension"} <= set(rms)
    assert vec.failures_.empty and not vec.report_["unconverged_frames"]


def test_duo_gait_outputs_and_report(duo_pair, tmp_path):
    from biofatigue.io import read_table

    rec, vec, ref = duo_pair
    out = vec.write(tmp_path / "ik.mot")
    back = read_table(out).data
    assert list(back.columns) == list(vec.coordinates_.columns)
    assert np.allclose(back["knee_angle_r"].to_numpy(), np.degrees(vec.coordinates_["knee_angle_r"].to_numpy()),
                       atol=1e-6)
    import json

    rep = json.loads((tmp_path / "ik_report.json").read_text())
    assert rep["engine"] == "vectorised" and rep["config"]["engine"] == "vectorised"
    assert vec.frames_per_s_ > ref.frames_per_s_


def test_thigh_sensors_match_opensim(thigh_case):
    rec, cal, _ = thigh_case
    vec, ref = _run(cal, rec), _run(cal, rec, engine="opensim")
    assert vec.thighless_ == {}
    _compare(vec, ref, rec.true_coordinates)


def test_non_finite_frames_are_nan_rows_like_opensim(duo_case):
    rec, cal = duo_case
    q = cal.orientations_.quaternions.copy()
    q[[10, 11], 2] = np.nan
    table = OrientationTable(cal.orientations_.time_s, cal.orientations_.labels, q)
    ik = InverseKinematics(IKConfig(engine="vectorised", thighless="off")).run(cal.model_, table)
    assert np.isnan(ik.coordinates_.iloc[[10, 11]].to_numpy()).all()
    assert np.isfinite(ik.coordinates_.iloc[12]["knee_angle_r"])
    failed = ik.failures_[ik.failures_["kind"] == "failed"]
    assert list(failed["frame"]) == [10, 11] and "tibia_r_imu" in failed["reason"].iloc[0]


def test_unknown_engine_is_an_error():
    with pytest.raises(ValidationError, match="engine"):
        IKConfig(engine="fast")


def _official_case(path):
    from biofatigue.calibration import ImuCalibration
    from biofatigue.ik._virtual import DEFAULT_NOISE, WalkingMotion, virtual_recording
    from biofatigue.model import load_model

    labels = ["pelvis_imu", "torso_imu", "tibia_r_imu", "tibia_l_imu", "calcn_r_imu", "calcn_l_imu"]
    model = load_model(path)  # the official file + DUO-GAIT sensor frames
    rng = np.random.default_rng(5)
    mounting = {}
    for lab in labels:
        axis = rng.normal(size=3)
        mounting[lab] = tuple(np.degrees(axis / np.linalg.norm(axis) * np.radians(rng.uniform(3, 15))))
    rec = virtual_recording(model, WalkingMotion(static_s=2.5, walk_s=4.0), labels, sampling_rate_hz=64.0,
                            mounting_deg=mounting, earth_heading_deg=-70.0, noise=DEFAULT_NOISE, seed=2)
    table = OrientationTable(rec.time_s, rec.labels, rec.quaternions_earth)
    cal = ImuCalibration().run(table, model, gyro_rad_s=rec.gyro_rad_s, acc_m_s2=rec.acc_m_s2)
    return rec, cal


def test_official_rajagopal_model_matches_opensim(reference_model_path):
    """A model the project did not build: the official Rajagopal 2016 (clamped ranges, locked
    subtalar and mtp), DUO-GAIT sensor frames added, subtalar unlocked."""
    rec, cal = _official_case(reference_model_path)
    cfg = dict(unlock=("subtalar_angle_r", "subtalar_angle_l"))
    vec, ref = _run(cal, rec, **cfg), _run(cal, rec, engine="opensim", **cfg)
    assert "subtalar_angle_r" in _observed(vec)
    _compare(vec, ref, rec.true_coordinates)


# ------------------------------------------------------------------------------- real data
T_END_S = 4.0


@pytest.fixture(scope="module")
def real_case(opensense_tutorial):
    """OpenSim's IMUPlacer-calibrated official model + the tutorial's walking rotated to ground
    (sensor-to-OpenSim rotation and OpenSim's heading correction), as the OpenSense tutorial."""
    from biofatigue.io import read_orientations

    model_path, walk_path = opensense_tutorial
    return model_path, read_orientations(walk_path)


@pytest.mark.parametrize("unlock", [(), ("subtalar_angle_r", "subtalar_angle_l")])
def test_real_opensense_walking_matches_opensim(real_case, unlock):
    model_path, table = real_case
    runs = {}
    for engine in ("vectorised", "opensim"):
        runs[engine] = InverseKinematics(IKConfig(engine=engine, time_range_s=(0.0, T_END_S), unlock=unlock)
                                         ).run(model_path, table)
    vec, ref = runs["vectorised"], runs["opensim"]
    assert "femur_r_imu" in vec.report_["sensors"] and vec.thighless_ == {}
    rms = _compare(vec, ref)
    assert ("subtalar_angle_r" in rms) == bool(unlock)
    # the model's locks hold exactly (OpenSim: within its constraint penalty)
    for c in ("mtp_angle_r", "lumbar_extension") + (() if unlock else ("subtalar_angle_l",)):
        assert c in vec.report_["model_locked_kept"]
        assert np.ptp(vec.coordinates_[c].to_numpy()) == 0.0


def test_jacobian_shortcuts_match_the_full_evaluation(duo_case):
    """The engine's two shortcuts give the full evaluation's numbers: partial velocities of only
    the coordinates being solved (the Jacobian's columns for them), and the rotations of bodies
    that those coordinates do not move given instead of recomputed (the start pose's knee step)."""
    from scipy.spatial.transform import Rotation

    from biofatigue._opensim import opensim
    from biofatigue.ik._vectorised import VectorisedIK
    from biofatigue.model import offset_frames

    rec, cal = duo_case
    model = opensim().Model(cal.model_)
    model.finalizeConnections()
    frames = offset_frames(model)
    labels = list(cal.orientations_.labels)
    solver = VectorisedIK(model, labels, frames, {lab: 1.0 for lab in labels})
    kin = solver.kin
    q_obs = cal.orientations_.quaternions[::7]
    r_go = Rotation.from_quat(q_obs.reshape(-1, 4), scalar_first=True).as_matrix().reshape(len(q_obs), -1, 3, 3)
    r_go = r_go @ np.stack([s.r_bs.T for s in solver.sensors])  # the body orientations they imply
    rng = np.random.default_rng(0)
    q = np.tile(kin.default_values, (len(r_go), 1))
    q[:, solver.free] += rng.normal(scale=0.2, size=(len(r_go), len(solver.free)))
    q = kin.apply_couplers(q)
    shanks = [labels.index("tibia_r_imu"), labels.index("tibia_l_imu")]
    knees = [kin.coordinate_names.index(c) for c in ("knee_angle_r", "knee_angle_l")]
    res_all, jac_all = solver._residuals(q, r_go, shanks, solver.free)
    res, jac = solver._residuals(q, r_go, shanks, knees)
    np.testing.assert_array_equal(res, res_all)
    np.testing.assert_allclose(jac, jac_all[:, :, [solver.free.index(c) for c in knees]], rtol=0, atol=1e-14)
    fixed = solver._fixed_bodies(shanks, knees)
    assert set(fixed) == {"femur_r", "femur_l"}
    known = kin.body_rotations(q, fixed)
    res_k, jac_k = solver._residuals(q, r_go, shanks, knees, known=known)
    np.testing.assert_array_equal(res_k, res)
    np.testing.assert_array_equal(jac_k, jac)


def _solver_and_poses(duo_case, every=11, seed=0):
    from scipy.spatial.transform import Rotation

    from biofatigue._opensim import opensim
    from biofatigue.ik._vectorised import VectorisedIK
    from biofatigue.model import offset_frames

    rec, cal = duo_case
    model = opensim().Model(cal.model_)
    model.finalizeConnections()
    labels = list(cal.orientations_.labels)
    solver = VectorisedIK(model, labels, offset_frames(model), {lab: 1.0 for lab in labels})
    q_obs = cal.orientations_.quaternions[::every]
    r_go = Rotation.from_quat(q_obs.reshape(-1, 4), scalar_first=True).as_matrix().reshape(len(q_obs), -1, 3, 3)
    rng = np.random.default_rng(seed)
    q = np.tile(solver.kin.default_values, (len(r_go), 1))
    q[:, solver.free] += rng.normal(scale=0.2, size=(len(r_go), len(solver.free)))
    return solver, solver.kin.apply_couplers(q), r_go, labels


def test_joint_rotation_built_on_a_start_is_the_product(duo_case):
    """``JointDefinition.rotation(start=S)`` (what body_rotations uses: rotations mixed into the
    parent's columns) gives ``S @ R_FM`` and the partial velocities ``S @ W`` of every joint."""
    from scipy.spatial.transform import Rotation

    solver, q, _, _ = _solver_and_poses(duo_case)
    start = Rotation.random(len(q), random_state=5).as_matrix()
    for j in solver.kin.joints:
        r, (cols, w) = j.rotation(q, partials=True)
        r_s, (cols_s, w_s) = j.rotation(q, partials=True, start=start)
        assert cols_s == cols, j.name
        np.testing.assert_allclose(r_s, start @ r, rtol=0, atol=1e-14, err_msg=j.name)
        np.testing.assert_allclose(w_s, start @ w, rtol=0, atol=1e-13, err_msg=j.name)
        np.testing.assert_allclose(j.rotation(q, start=j.parent_offset[0]), j.parent_offset[0] @ r,
                                   rtol=0, atol=1e-14, err_msg=j.name)


def test_residuals_and_jacobian_against_sensor_angles_and_finite_differences(duo_case):
    """The LM residuals (rotation vectors in the body frame) have the length of each sensor's
    orientation error computed by scipy, and their Jacobian (frame-last products, the inverse
    left Jacobian written entry by entry) matches central differences."""
    from scipy.spatial.transform import Rotation

    solver, q, r_go, labels = _solver_and_poses(duo_case, every=97)
    r_gob = r_go @ np.stack([s.r_bs.T for s in solver.sensors])
    sensors = list(range(len(labels)))
    res, jac = solver._residuals(q, r_gob, sensors, solver.free)
    rots = solver.kin.body_rotations(q, [s.body for s in solver.sensors])
    for k, s in enumerate(solver.sensors):
        err = Rotation.from_matrix(np.swapaxes(rots[s.body] @ s.r_bs, 1, 2) @ r_go[:, k]).magnitude()
        np.testing.assert_allclose(np.linalg.norm(res[:, 3 * k:3 * k + 3], axis=1), err, rtol=0, atol=1e-12)
    h = 1e-6
    for m, c in enumerate(solver.free):
        dq = np.zeros_like(q)
        dq[:, c] = h
        plus, _ = solver._residuals(solver._full((q + dq)[:, solver.free], q, solver.free), r_gob, sensors,
                                    solver.free, jacobian=False)
        minus, _ = solver._residuals(solver._full((q - dq)[:, solver.free], q, solver.free), r_gob, sensors,
                                     solver.free, jacobian=False)
        np.testing.assert_allclose(jac[:, :, m], (plus - minus) / (2 * h), rtol=0, atol=1e-7,
                                   err_msg=solver.kin.coordinate_names[c])


def test_left_jacobian_inverse_is_the_series_form():
    from biofatigue.ik._vectorised import _left_jacobian_inverse

    rng = np.random.default_rng(1)
    phi = np.concatenate([rng.normal(scale=0.5, size=(50, 3)), rng.normal(scale=1e-8, size=(5, 3))])
    th = np.linalg.norm(phi, axis=1)
    k = np.zeros((len(phi), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    k -= np.swapaxes(k, 1, 2)
    c = np.where(th < 1e-6, 1 / 12, 1 / np.maximum(th, 1e-300) ** 2
                 - (1 + np.cos(th)) / (2 * np.maximum(th, 1e-300) * np.sin(np.maximum(th, 1e-300))))
    series = np.eye(3) - 0.5 * k + c[:, None, None] * (k @ k)
    np.testing.assert_allclose(_left_jacobian_inverse(phi, -2.0).transpose(2, 0, 1), -2.0 * series,
                               rtol=0, atol=1e-14)


def test_thighless_helpers_match_their_plain_forms():
    """The knee fit's rotation terms (``Omega``, built once per fit) and the thigh orientation by
    a numpy quaternion product give the cross-product and scipy forms."""
    from scipy.interpolate import make_interp_spline
    from scipy.spatial.transform import Rotation

    from biofatigue.ik._thighless import (KneeGeometry, ShankMeasurement, _cross, _model_acceleration,
                                          _ppoly, thigh_orientation)

    rng = np.random.default_rng(2)
    grid = np.linspace(-0.3, 2.4, 60)
    h_tab = np.stack([0.02 * np.sin(grid), -0.4 + 0.01 * grid ** 2, 0.003 * np.cos(grid)], axis=1)
    spline = make_interp_spline(grid, h_tab, k=5)
    geo = KneeGeometry("r", "knee_angle_r", 0.0, (0.0, 2.1), np.zeros(3), "femur_r", "tibia_r", "pelvis",
                       spline, make_interp_spline(grid, 0.3 * np.stack([grid, 0.1 * grid, -0.05 * grid], 1), k=3),
                       _ppoly(spline))
    n = 40
    meas = ShankMeasurement(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 10, rng.normal(size=(n, 3)))
    q, qd, qdd = rng.uniform(0.1, 1.5, n - 2), rng.normal(size=n - 2), rng.normal(size=n - 2) * 10
    sl = slice(1, n - 1)
    d, dq, _, _ = _model_acceleration(geo, meas, q, qd, qdd, sl)
    w, a = meas.omega_rad_s[sl], meas.alpha_rad_s2[sl]
    h, h1, h2, h3 = (spline(q, j) for j in range(4))
    qd_, qdd_ = qd[:, None], qdd[:, None]
    d_ref = -(_cross(a, h) + _cross(w, _cross(w, h)) + 2 * _cross(w, h1) * qd_ + h2 * qd_ ** 2 + h1 * qdd_)
    dq_ref = -(_cross(a, h1) + _cross(w, _cross(w, h1)) + 2 * _cross(w, h2) * qd_ + h3 * qd_ ** 2 + h2 * qdd_)
    np.testing.assert_allclose(d, d_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dq, dq_ref, rtol=1e-10, atol=1e-12)
    shank = Rotation.random(n, random_state=3)
    knee = rng.uniform(0.0, 2.0, n)
    femur = thigh_orientation(geo, shank, knee)
    ref = shank * geo.tibia_in_femur(knee).inv()
    np.testing.assert_allclose((femur.inv() * ref).magnitude(), 0.0, atol=1e-12)
