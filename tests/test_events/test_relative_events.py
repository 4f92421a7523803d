"""Gait events of a motion whose root does not travel (an IMU IK result): the feet relative to
the pelvis (Zeni et al. 2008), against an analytic walk and the generator's gait plan."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from biofatigue import consts
from biofatigue.errors import ValidationError
from biofatigue.events import RelativeEventConfig, RelativeEventDetector, detect_strides_relative
from biofatigue.io import read_table


def _analytic(stride_s=1.1, n_strides=8, rate=100.0, lag_s=0.13):
    """Heel and toe swinging fore and aft under a still pelvis (z up, walking along +x)."""
    t = np.arange(0.0, stride_s * n_strides, 1.0 / rate)
    w = 2 * np.pi / stride_s
    heel = np.c_[0.3 * np.sin(w * t), np.full_like(t, 0.1), 0.05 + 0.03 * np.cos(w * t)]
    toe = np.c_[0.2 + 0.3 * np.sin(w * (t - lag_s)), np.full_like(t, 0.1), 0.05 * np.ones_like(t)]
    return t, heel, toe, np.zeros_like(heel) + [0.0, 0.0, 1.0]


def test_ic_at_the_heels_foremost_and_fo_at_the_toes_backmost_position():
    stride_s, lag_s = 1.1, 0.13  # FO at 62 % of the stride
    t, heel, toe, pelvis = _analytic(stride_s=stride_s, lag_s=lag_s)
    cfg = RelativeEventConfig(up_axis=2)
    det = RelativeEventDetector(cfg).run(t, heel, toe, pelvis, np.zeros(len(t)), "right")
    ic_true = stride_s * (0.25 + np.arange(8))                    # sin maxima
    fo_true = lag_s + stride_s * (0.75 + np.arange(-1, 8))        # the toe's sin minima
    s = det.strides_
    assert len(s) == 7
    np.testing.assert_allclose(s["ic_times"], ic_true[:7], atol=2e-3)
    np.testing.assert_allclose(s["fo_times"], [fo_true[(fo_true > a)][0] for a in ic_true[:7]], atol=2e-3)
    np.testing.assert_allclose(s["stride_times"], stride_s, atol=2e-3)
    # walking on the spot: no stride length, and no stride flagged for it
    assert s["stride_lengths"].isna().all() and not s["is_outlier"].any()


def test_a_motion_whose_feet_do_not_move_is_refused():
    t, heel, toe, pelvis = _analytic()
    heel[:, 0] = toe[:, 0] = 0.0
    cfg = RelativeEventConfig(up_axis=2)
    with pytest.raises(ValidationError, match="do not move fore and aft"):
        RelativeEventDetector(cfg).run(t, heel, toe, pelvis, np.zeros(len(t)), "left")


def _radians(path):
    d = read_table(path).data.copy()
    rot = [c for c in d.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
    d[rot] = np.deg2rad(d[rot].to_numpy())
    return d


@pytest.mark.parametrize("subject", ["sub_01", "sub_02"])
def test_a_walk_on_the_spot_follows_the_generators_gait_plan(fusion_data, subject):
    """The generator's true walk with its root held still, as IMU IK gives it: the planned
    strides found (gait initiation and stop aside), IC and FO against the plan the joint angles follow (which the run's IMU events
    match within a few samples); the same events with the root's true travel."""
    from biofatigue.model import load_model

    truth = fusion_data / "truth" / subject
    model = load_model(truth / "model.osim", imu_frames=False)
    moving = _radians(truth / "st_control_coordinates.mot")
    still = moving.copy()
    for c in consts.PELVIS_TRANSLATIONS:
        still[c] = still[c].iloc[0]
    found = detect_strides_relative(model, still)
    travelled = detect_strides_relative(model, moving)
    rate = 1.0 / float(np.median(np.diff(moving.index)))
    for foot in ("left", "right"):
        plan = pd.read_csv(truth / f"st_control_{foot}_foot_strides.csv")
        plan = plan[~plan["gait_initiation_or_stop"].astype(bool)]  # the walk's first and last steps
        det = found[found["foot"] == foot]
        for event, (lo, hi) in (("ic", (-8.0, 0.0)), ("fo", (-3.0, 4.0))):
            planned = plan[f"plan_{event}_times"].to_numpy()
            times = det[f"{event}_times"].to_numpy()
            err = np.array([times[np.argmin(np.abs(times - x))] - x for x in planned]) * rate
            inside = np.abs(err) < 0.3 * rate
            assert inside.mean() >= 0.9, (foot, event, err)
            # measured: IC 5-6 samples (45 ms) before the plan, FO within 2.3 samples, MAD <= 0.6
            assert lo <= np.median(err[inside]) <= hi and np.median(np.abs(err[inside] - np.median(err[inside]))) <= 2.0
        np.testing.assert_allclose(det["ic_times"], travelled[travelled["foot"] == foot]["ic_times"], atol=1e-6)
    assert found["stride_lengths"].isna().all() and travelled["stride_lengths"].notna().all()
    # DUO-GAIT's outlier rules (the tiny course's short straights flag most strides, the
    # truth's own too) keep about as many strides as on the true events
    true = pd.concat([pd.read_csv(truth / f"st_control_{f}_foot_strides.csv") for f in ("left", "right")])
    assert found["is_outlier"].mean() <= true["is_outlier"].mean() + 0.15 and (~found["is_outlier"]).sum() >= 4
