"""Sagittal mirror of stances, checked against OpenSim's forward kinematics and inverse dynamics."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from biofatigue import consts
from biofatigue.errors import ValidationError
from biofatigue.learn._mirror import mirror, mirror_map

Q_COLS = list(consts.DEFAULT_MOTION_COORDINATES)
T_COLS = list(consts.DEFAULT_TORQUE_COLUMNS)
S = np.diag([1.0, 1.0, -1.0])  # the sagittal reflection in OpenSim's ground (z to the right)


def _motion(seed: int, n: int = 129, duration_s: float = 1.0) -> pd.DataFrame:
    """Smooth random motion of the default coordinates (angles in degrees, m), time index."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration_s, n)
    cols = {}
    for c in Q_COLS:
        if c in consts.TRANSLATIONAL_COORDINATES:
            base = {"pelvis_tx": 0.3, "pelvis_ty": 0.93, "pelvis_tz": -0.1}[c]
            cols[c] = base + 0.05 * np.sin(2 * np.pi * t * rng.uniform(0.5, 2) + rng.uniform(0, 6))
        else:
            cols[c] = rng.uniform(-10, 10) + rng.uniform(3, 12) * np.sin(
                2 * np.pi * t * rng.uniform(0.5, 2) + rng.uniform(0, 6))
    cols["knee_angle_r"] = np.abs(cols["knee_angle_r"]) + 5.0  # knees flex one way
    cols["knee_angle_l"] = np.abs(cols["knee_angle_l"]) + 5.0
    return pd.DataFrame(cols, index=pd.Index(t, name="time"))


def _radians(frame: pd.DataFrame) -> pd.DataFrame:
    out = frame.copy()
    for c in out.columns:
        if c not in consts.TRANSLATIONAL_COORDINATES:
            out[c] = np.deg2rad(out[c])
    return out


def test_mirror_map_is_an_involution_and_needs_both_sides():
    index, sign = mirror_map(Q_COLS)
    assert Q_COLS[index[Q_COLS.index("hip_flexion_r")]] == "hip_flexion_l"
    assert sign[Q_COLS.index("pelvis_list")] == -1 and sign[Q_COLS.index("pelvis_tilt")] == 1
    x = np.random.default_rng(0).normal(size=(7, len(T_COLS)))
    np.testing.assert_array_equal(mirror(mirror(x, T_COLS), T_COLS), x)
    with pytest.raises(ValidationError, match="no twin"):
        mirror_map(["hip_flexion_r", "pelvis_tilt"])


def test_mirrored_coordinates_pose_the_mirror_image_body():
    from biofatigue.model import build_model, frame_kinematics

    model = build_model(imu_frames=False)
    q = _motion(1)
    qm = pd.DataFrame(mirror(q.to_numpy(), Q_COLS), columns=Q_COLS, index=q.index)
    bodies = ["pelvis", "torso", "femur_r", "femur_l", "tibia_r", "tibia_l", "calcn_r", "calcn_l"]
    a = frame_kinematics(model, _radians(q), bodies, velocities=False, accelerations=False)
    b = frame_kinematics(model, _radians(qm), bodies, velocities=False, accelerations=False)
    twin = {"pelvis": "pelvis", "torso": "torso"} | {f"{s}_r": f"{s}_l" for s in ("femur", "tibia", "calcn")} \
        | {f"{s}_l": f"{s}_r" for s in ("femur", "tibia", "calcn")}
    for body, other in twin.items():
        np.testing.assert_allclose(b[other].position_m, a[body].position_m @ S, atol=1e-9)
        if body in ("pelvis", "torso"):  # symmetric bodies: R' = S R S
            np.testing.assert_allclose(b[other].rotation, S @ a[body].rotation @ S, atol=1e-9)


def test_inverse_dynamics_of_the_mirrored_motion_is_the_mirrored_torque():
    """OpenSim ID (gravity, inertia, no external loads) of a motion and of its mirror image."""
    from biofatigue.dynamics import InverseDynamics
    from biofatigue.model import build_model

    q = _motion(2)
    qm = pd.DataFrame(mirror(q.to_numpy(), Q_COLS), columns=Q_COLS, index=q.index)
    model = build_model(imu_frames=False)
    t = InverseDynamics(lowpass_hz=None).run(_radians(q), model).forces_[T_COLS].to_numpy()
    tm = InverseDynamics(lowpass_hz=None).run(_radians(qm), model).forces_[T_COLS].to_numpy()
    inner = slice(5, -5)  # away from the spline ends
    scale = np.abs(t[inner]).max(axis=0) + 1.0
    err = np.abs(tm[inner] - mirror(t, T_COLS)[inner]) / scale
    assert err.max() < 1e-6, dict(zip(T_COLS, err.max(axis=0).round(8)))
