"""IK accuracy against the truth that generated the virtual sensors (stated tolerances)."""

from __future__ import annotations

import numpy as np
import pytest

from biofatigue.consts import DEFAULT_JOINT_COORDINATES
from biofatigue.ik import IKConfig, InverseKinematics


def rmse_deg(est, truth, columns):
    common = est.index
    out = {}
    for c in columns:
        e = np.degrees(est[c].to_numpy() - truth.loc[common, c].to_numpy())
        out[c] = float(np.sqrt(np.nanmean(e**2)))
    return out


@pytest.fixture(scope="module")
def duo_ik(duo_case):
    rec, cal = duo_case
    ik = InverseKinematics().run(cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s,
                                 acc_m_s2=rec.acc_m_s2, static_window_s=cal.window_s_)
    return rec, ik


# goals (deg) for the DUO-GAIT set after calibration, thigh-less method on
GOALS = {"pelvis_tilt": 2, "pelvis_list": 2, "lumbar_extension": 2, "lumbar_bending": 2,
         "ankle_angle_r": 2, "ankle_angle_l": 2,
         "hip_flexion_r": 5, "hip_flexion_l": 5, "knee_angle_r": 5, "knee_angle_l": 5,
         "hip_adduction_r": 4, "hip_adduction_l": 4, "hip_rotation_r": 4, "hip_rotation_l": 4,
         "subtalar_angle_r": 4, "subtalar_angle_l": 4,
         "pelvis_rotation": 2, "lumbar_rotation": 2}


def test_duo_gait_sensors_thighless_meet_goals(duo_ik):
    rec, ik = duo_ik
    assert set(ik.thighless_) == {"r", "l"}
    assert len(ik.failures_) == 0
    err = rmse_deg(ik.coordinates_, rec.true_coordinates, GOALS)
    bad = {c: round(e, 2) for c, e in err.items() if e > GOALS[c]}
    assert not bad, f"RMSE over goal: {bad} (all: {err})"
    # the thigh-less knee is much better than the goal on this data: guard against regressions
    assert err["knee_angle_r"] < 1.5 and err["knee_angle_l"] < 1.5, err


def test_unobserved_coordinates_locked_and_model_locks_honoured(duo_ik):
    rec, ik = duo_ik
    for c in ("arm_flex_r", "elbow_flex_l", "mtp_angle_r", "pelvis_tx"):
        assert c in ik.locked_coordinates_
        assert np.ptp(ik.coordinates_[c].to_numpy()) == 0.0  # never drifts
    # the model locks the subtalar: kept locked unless asked (IKConfig.unlock / --unlock)
    assert "subtalar_angle_r" in ik.locked_coordinates_
    assert "subtalar_angle_r" in ik.report_["model_locked_kept"] and ik.report_["unlocked"] == []
    assert "femur_r_imu" in ik.labels_used_ and ik.weights_["femur_r_imu"] == IKConfig().thighless_weight


def test_orientation_only_without_thighs_crouches(duo_case):
    """The reason for the thigh-less method: without it hip and knee are not observable."""
    rec, cal = duo_case
    ik = InverseKinematics(IKConfig(thighless="off", time_range_s=(4.0, 5.0))).run(
        cal.model_, cal.orientations_)
    err = rmse_deg(ik.coordinates_, rec.true_coordinates, ["knee_angle_r", "pelvis_tilt"])
    assert err["knee_angle_r"] > 10.0
    assert err["pelvis_tilt"] < 2.0


def test_all_opensense_sensors_with_thighs_clean_within_1_deg(thigh_case):
    rec, cal, model = thigh_case
    # the virtual truth moves the subtalar, which the project's model locks: free it on request
    ik = InverseKinematics(IKConfig(unlock=("subtalar_angle_r", "subtalar_angle_l"))).run(cal.model_, cal.orientations_, gyro_rad_s=rec.gyro_rad_s,
                                 acc_m_s2=rec.acc_m_s2, static_window_s=cal.window_s_)
    assert ik.thighless_ == {}  # real thigh sensors: no virtual ones
    cols = [c for c in DEFAULT_JOINT_COORDINATES]
    err = rmse_deg(ik.coordinates_, rec.true_coordinates, cols)
    assert max(err.values()) <= 1.0, err
