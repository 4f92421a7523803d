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


@pytest.mark.parametrize("amplitude_m", [0.0, 0.03])
def test_standing_still_or_swaying_is_not_walking(amplitude_m):
    """Feet that do not move fore and aft, or sway a few cm under the pelvis, have no strides
    (a relative prominence alone would find some in any sway)."""
    t, heel, toe, pelvis = _analytic()
    heel[:, 0] *= amplitude_m / 0.3
    toe[:, 0] = 0.2 + (toe[:, 0] - 0.2) * amplitude_m / 0.3
    cfg = RelativeEventConfig(up_axis=2)
    with pytest.raises(ValidationError, match="do not move fore and aft"):
        RelativeEventDetector(cfg).run(t, heel, toe, pelvis, np.zeros(len(t)), "left")


def test_a_root_at_rest_is_one_that_does_not_travel():
    """On the spot (IMU IK), on a treadmill (sway and a slow drift along the belt) or
    overground (1.2 m/s with its sway)."""
    from biofatigue.events import root_at_rest

    t = np.arange(0.0, 30.0, 0.01)
    sway = 0.03 * np.sin(2 * np.pi * 0.9 * t)
    assert root_at_rest(t, np.zeros((len(t), 2)))
    assert root_at_rest(t, np.c_[sway + 0.01 * t, 0.02 * np.cos(2 * np.pi * 0.45 * t)])   # 0.3 m of drift
    assert not root_at_rest(t, np.c_[1.2 * t + sway, np.zeros_like(t)])
    assert not root_at_rest(t, np.c_[0.5 * np.cos(t / 4) * 8, 0.5 * np.sin(t / 4) * 8])   # a circle at 1 m/s


def _radians(path):
    d = read_table(path).data.copy()
    rot = [c for c in d.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
    d[rot] = np.deg2rad(d[rot].to_numpy())
    return d


@pytest.mark.parametrize("subject", ["sub_01", "sub_02"])
def test_a_walk_on_the_spot_follows_the_generators_gait_plan(fusion_data, subject):
    """The generator's true walk with its root held still, as IMU IK gives it: the planned
    strides found (gait initiation and stop aside) and no others, IC and FO against the plan the
    joint angles follow (which the run's IMU events match within a few samples; the generator's
    physical contact columns differ from the plan by 12-27 samples, its foot having no toes)."""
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
        every = pd.read_csv(truth / f"st_control_{foot}_foot_strides.csv")
        plan = every[~every["gait_initiation_or_stop"].astype(bool)]  # the walk's first and last steps
        det = found[found["foot"] == foot]
        # no spurious IC: each one detected lies near a planned one
        near = np.abs(det["ic_times"].to_numpy()[:, None] - every["plan_ic_times"].to_numpy()[None]).min(axis=1)
        assert near.max() < 0.3, near
        for event, (lo, hi) in (("ic", (-7.5, -3.5)), ("fo", (-2.5, 3.5))):
            planned = plan[f"plan_{event}_times"].to_numpy()
            times = det[f"{event}_times"].to_numpy()
            err = np.array([times[np.argmin(np.abs(times - x))] - x for x in planned]) * rate
            inside = np.abs(err) < 0.3 * rate
            assert inside.mean() >= 0.9, (foot, event, err)
            # measured on the demo preset's walks: IC 4.3-6.5 samples (34-51 ms) before the plan,
            # FO -1.7..+3.2 samples, MAD <= 0.9
            assert lo <= np.median(err[inside]) <= hi and np.median(np.abs(err[inside] - np.median(err[inside]))) <= 1.0
        # positions relative to the pelvis do not change with the root's travel (an invariance,
        # not a validation): the same events either way
        np.testing.assert_allclose(det["ic_times"], travelled[travelled["foot"] == foot]["ic_times"], atol=1e-6)
    assert found["stride_lengths"].isna().all() and travelled["stride_lengths"].notna().all()
    # DUO-GAIT's outlier rules (the tiny course's short straights flag most strides, the
    # truth's own too) keep about as many strides as on the true events
    true = pd.concat([pd.read_csv(truth / f"st_control_{f}_foot_strides.csv") for f in ("left", "right")])
    assert found["is_outlier"].mean() <= true["is_outlier"].mean() + 0.15 and (~found["is_outlier"]).sum() >= 4
