"""3CC(-r) ODE against its analytic properties; RC_d; apply(); invalid parameters."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from biofatigue.errors import ValidationError
from biofatigue.intensity import (JOINT_GROUPS, COORDINATE_STRENGTH, IntensityConfig,
                                  ThreeCCParameters, analytic_endurance_time_s, apply,
                                  endurance_time_s, rc_d, rc_hat, simulate, simulate_3cc)

HIP = JOINT_GROUPS["hip"]


def _params(group="hip", rest=None):
    g = JOINT_GROUPS[group]
    return ThreeCCParameters(g.fatigue_f, g.recovery_r, g.rest_r if rest is None else rest)


@pytest.mark.parametrize("group, tl", [("hip", 0.3), ("hip", 0.6), ("knee", 0.5),
                                       ("ankle", 0.8), ("shoulder", 0.4)])
def test_endurance_time_matches_analytic_within_2_percent(group, tl):
    g = JOINT_GROUPS[group]
    expected = analytic_endurance_time_s(tl, g.fatigue_f, g.recovery_r)
    t = np.linspace(0.0, 1.3 * expected, 1301)  # 0.1 % of ET resolution
    res = simulate_3cc(t, np.full_like(t, tl), _params(group))
    np.testing.assert_allclose(res.ma + res.mr + res.mf, 1.0, atol=1e-9)
    assert np.all(res.ma >= -1e-9) and np.all(res.mr >= -1e-9) and np.all(res.mf >= -1e-9)
    assert endurance_time_s(res) == pytest.approx(expected, rel=0.02)


def test_no_failure_at_or_below_the_sustainable_load():
    tl_limit = HIP.recovery_r / (HIP.fatigue_f + HIP.recovery_r)
    t = np.linspace(0.0, 4000.0, 401)
    res = simulate_3cc(t, np.full_like(t, 0.98 * tl_limit), _params())
    assert analytic_endurance_time_s(0.98 * tl_limit, HIP.fatigue_f, HIP.recovery_r) == np.inf
    assert endurance_time_s(res) == np.inf
    assert res.ma[-1] == pytest.approx(0.98 * tl_limit, rel=2e-3)  # still meeting the target
    # MF approaches its steady state F TL / R
    assert res.mf[-1] == pytest.approx(HIP.fatigue_f * 0.98 * tl_limit / HIP.recovery_r, rel=0.05)


def test_recovery_during_rest_and_faster_with_rest_multiplier():
    t = np.linspace(0.0, 400.0, 801)
    tl = np.where(t < 200.0, 0.4, 0.0)
    slow = simulate_3cc(t, tl, _params(rest=1.0))
    fast = simulate_3cc(t, tl, _params(rest=15.0))
    k = np.searchsorted(t, 201.0)
    for res in (slow, fast):
        np.testing.assert_allclose(res.ma + res.mr + res.mf, 1.0, atol=1e-9)
        assert np.all(np.diff(res.mf[k:]) < 0)  # fatigue recovers during rest
        assert res.ma[-1] < 1e-6  # active units return to rest
    # 3CC-r: MF decays at r R instead of R -> exp(-r R dt) vs exp(-R dt)
    dt = t[-1] - t[k]
    assert fast.mf[-1] / fast.mf[k] == pytest.approx(np.exp(-15.0 * HIP.recovery_r * dt), rel=0.02)
    assert slow.mf[-1] / slow.mf[k] == pytest.approx(np.exp(-HIP.recovery_r * dt), rel=0.02)


def test_rc_d_shape_floor_and_monotonic():
    mf = np.linspace(0.0, 0.3, 301)
    curve = rc_d(rc_hat(mf, 0.7), 0.8)
    assert curve[0] == 1.0 and curve[-1] == pytest.approx(0.8)
    assert np.all(np.diff(curve) < 0) and np.all(curve >= 0.8 - 1e-12)
    drop = -np.diff(curve)
    assert drop[0] > 10 * drop[-1]  # rapid initial drop, slower asymptotic decline
    # per column, global normalisation: the less fatigued joint stays above the floor
    two = rc_d(rc_hat(np.column_stack([mf, mf / 2]), 1.0), 0.7)
    assert two[-1, 0] == pytest.approx(0.7) and two[-1, 1] > 0.75
    assert np.all(rc_d(np.ones(5), 0.5) == 1.0)  # no fatigue, no change


def _gait_torques(duration_s=8.0, rate_hz=25.0):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    ph = 2 * np.pi * t / 1.1
    return pd.DataFrame({
        "pelvis_tilt_moment": 3.0 * np.sin(ph), "pelvis_tx_force": 20.0 * np.cos(ph),
        "hip_flexion_r_moment": 60.0 * np.sin(ph), "knee_angle_r_moment": -40.0 * np.sin(ph + 1),
        "ankle_angle_l_moment": -90.0 * np.clip(np.sin(ph), 0, None),
        "lumbar_extension_moment": 30.0 + 5 * np.sin(2 * ph),
    }, index=pd.Index(t, name="time"))


def test_apply_scales_joints_passes_through_others():
    tq = _gait_torques()
    res = simulate(tq, 0.3, config=IntensityConfig(mass_kg=70.0))
    out = apply(tq, 0.3, config=IntensityConfig(mass_kg=70.0))
    assert list(out.columns) == list(tq.columns) and out.index.equals(tq.index)
    pd.testing.assert_frame_equal(out, res.fatigued)
    for c in ("pelvis_tilt_moment", "pelvis_tx_force"):
        np.testing.assert_array_equal(out[c], tq[c])
    assert set(res.passthrough) == {"pelvis_tilt_moment", "pelvis_tx_force"}
    joints = list(res.groups)
    np.testing.assert_allclose(out[joints], tq[joints] * res.rc_d, rtol=1e-12)
    assert res.rc_d.iloc[0].eq(1.0).all()
    assert res.rc_d.to_numpy().min() == pytest.approx(0.7)  # floor u = 1 - level reached
    assert np.all(res.rc_d.to_numpy() >= 0.7 - 1e-12)
    np.testing.assert_allclose(res.ma + res.mr + res.mf, 1.0, atol=1e-9)
    # TL = |tau| / (MVT * mass): hip flexion positive direction
    mvt = COORDINATE_STRENGTH["hip_flexion_r"].mvt_positive_nm_kg * 70.0
    k = int(np.argmax(tq["hip_flexion_r_moment"]))
    assert res.target_load["hip_flexion_r_moment"].iloc[k] == pytest.approx(60.0 / mvt, rel=1e-3)
    assert apply(tq, 0.0).equals(tq)  # level 0: no change


def test_time_scale_repeats_the_motion():
    tq = _gait_torques(duration_s=5.0)
    base = simulate(tq, 0.2)
    long = simulate(tq, 0.2, config=IntensityConfig(time_scale=4.0))
    assert long.mf.iloc[-1].gt(3.0 * base.mf.iloc[-1]).all()


@pytest.mark.parametrize("make", [
    lambda tq: simulate(tq, 1.2),
    lambda tq: simulate(tq, -0.1),
    lambda tq: IntensityConfig(default_lambda=1.5),
    lambda tq: IntensityConfig(lambdas={"knee": -0.2}),
    lambda tq: rc_d(np.ones(3), 1.5),
    lambda tq: rc_hat(np.zeros(3), 2.0),
    lambda tq: ThreeCCParameters(-0.01, 0.001),
    lambda tq: ThreeCCParameters(0.01, -0.001),
    lambda tq: simulate(tq[["pelvis_tilt_moment", "pelvis_tx_force"]], 0.2),
], ids=["level>1", "level<0", "lambda>1", "lambda<0", "u>1", "rc_hat lambda", "F<0", "R<0",
        "no joints"])
def test_invalid_parameters_raise_with_expected_vs_actual(make):
    with pytest.raises(ValidationError, match=r"expected .*, got"):
        make(_gait_torques(duration_s=2.0))


def test_fixed_step_rk4_agrees_with_lsoda():
    """The fast fixed-step integrator (used by the synthesis) against the LSODA reference."""
    from biofatigue.intensity import OdeConfig, ThreeCCParameters, simulate_3cc

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 1 / 16)
    tl = np.clip(0.3 + 0.25 * np.sin(2 * np.pi * 0.9 * t)[:, None] + 0.05 * rng.standard_normal((len(t), 3)), 0, 1)
    p = ThreeCCParameters(np.array([0.0097, 0.015, 0.00589]), np.array([0.00091, 0.00149, 0.00058]))
    ref = simulate_3cc(t, tl, p)
    fast = simulate_3cc(t, tl, p, config=OdeConfig(method="rk4"))
    assert np.abs(fast.mf - ref.mf).max() < 1e-4 * max(1.0, ref.mf.max())
    assert np.abs(fast.ma - ref.ma).max() < 1e-3
    np.testing.assert_allclose(fast.ma + fast.mr + fast.mf, 1.0, atol=1e-9)
