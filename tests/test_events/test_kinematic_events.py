"""Kinematic (heel/toe position) event detection against the rigid-foot simulator's truth.

The simulator's contact is exact (its IC and FO are the instants the heel touches and the toe
leaves the ground). The speed criterion alone (``contact_height_m=None``) is within 2 samples of
them (median); the default refines its events to where the foot's lowest point crosses 5 mm
above the level of each stance end (the generator's contact definition), which on this exact
foot is a fixed bias of the definition: IC 2-3 samples early, FO 4-5 late (measured without
noise; with 2 mm of position noise IC -4..-1, FO 3..6).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from biofatigue.errors import ValidationError
from biofatigue.events import KinematicEventConfig, KinematicEventDetector
from footsim_events import WalkSpec, match_events, simulate_foot

#: IC/FO from the speed criterion alone, and the default (refined by the 5 mm contact height)
SPEED = KinematicEventConfig(contact_height_m=None)
DEFAULT = KinematicEventConfig()


def _opensim_frame(p, ground_offset_m):
    """Simulator z-up (x fwd, y left) -> OpenSim ground (x fwd, y up, z right), shifted up."""
    return np.c_[p[:, 0], p[:, 2] + ground_offset_m, -p[:, 1]]


@pytest.fixture(scope="module")
def walk():
    return simulate_foot(WalkSpec(n_strides=14, turn_at=(6, 7, 8), seed=5))


@pytest.mark.parametrize("ground_offset_m", [0.0, 0.063, -0.9])
def test_events_and_strides_from_heel_toe_positions(walk, ground_offset_m):
    det = KinematicEventDetector(SPEED).run(walk.time_s, _opensim_frame(walk.heel, ground_offset_m),
                                               _opensim_frame(walk.toe, ground_offset_m), "right")
    ic_err, ic_hits, ic_spur = match_events(walk.samples(walk.ic_times), det.ic_samples_)
    fo_err, fo_hits, fo_spur = match_events(walk.samples(walk.fo_times), det.fo_samples_)
    # The speed criterion has this foot model's biases: the heel arrives at 0.3 m/s and the
    # stop threshold (12 % of the p95 speed) is crossed just before contact (1-2 samples on
    # straight strides, up to 5 on the slower turn strides); the toe leaves the ground from rest
    # with zero acceleration (cubic): it would take ~45 ms to pass that threshold, so FO is
    # refined back to a low limit (2 % of the p95 speed).
    straight_ic = ~np.r_[walk.turning[1:], False][: len(ic_err)]
    assert np.all((ic_err >= -6) & (ic_err <= 0)), ic_err
    assert np.median(np.abs(ic_err[straight_ic])) <= 2
    assert np.all(np.abs(fo_err) <= 3), fo_err
    assert np.median(np.abs(fo_err[straight_ic])) <= 2
    assert ic_hits == len(walk.ic_times) and fo_hits == len(walk.fo_times)
    assert ic_spur == 0 and fo_spur == 0
    s = det.strides_
    straight = ~s["turning_step"].to_numpy()
    # detected stride k = walk stride k+1 (walk stride 0 starts from standing)
    np.testing.assert_allclose(s["stride_lengths"].to_numpy()[straight],
                               walk.stride_lengths[1:][straight], rtol=0.01)
    np.testing.assert_array_equal(s["turning_step"].to_numpy(), walk.turning[1:])
    # clearance: highest point of each swing of the foot's lowest point (heel or toe) above the
    # ground
    low = np.minimum(walk.heel[:, 2], walk.toe[:, 2])
    for _, row in s.iterrows():
        true_max = low[int(row["fo_samples"]): int(row["next_ic_samples"]) + 1].max()
        assert abs(row["clearances_max"] - true_max) < 0.003


@pytest.mark.parametrize("noise_m", [0.0005, 0.002])
def test_events_from_noisy_positions(walk, noise_m):
    """Position noise (as from IK) must not move the events: speeds come from low-passed positions."""
    rng = np.random.default_rng(11)
    heel = _opensim_frame(walk.heel, 0.0) + rng.normal(0.0, noise_m, walk.heel.shape)
    toe = _opensim_frame(walk.toe, 0.0) + rng.normal(0.0, noise_m, walk.toe.shape)
    det = KinematicEventDetector(SPEED).run(walk.time_s, heel, toe, "right")
    ic_err, ic_hits, ic_spur = match_events(walk.samples(walk.ic_times), det.ic_samples_)
    fo_err, fo_hits, fo_spur = match_events(walk.samples(walk.fo_times), det.fo_samples_)
    straight = ~np.r_[walk.turning[1:], False][: len(ic_err)]
    assert (ic_hits, fo_hits, ic_spur, fo_spur) == (len(walk.ic_times), len(walk.fo_times), 0, 0)
    assert np.median(np.abs(ic_err[straight])) <= 2 and np.median(np.abs(fo_err[straight])) <= 2
    assert np.all(np.abs(fo_err) <= 4), fo_err
    if noise_m >= 0.002:  # unfiltered speeds: the same noise delays FO (why positions are low-passed)
        raw = KinematicEventDetector(KinematicEventConfig(speed_lowpass_hz=None,
                                                          contact_height_m=None)).run(
            walk.time_s, heel, toe, "right")
        raw_err = match_events(walk.samples(walk.fo_times), raw.fo_samples_)[0]
        assert np.median(np.abs(raw_err)) > 2


def _noisy(walk, noise_m, seed, drift_m=None):
    rng = np.random.default_rng(seed)
    heel = _opensim_frame(walk.heel, 0.063) + rng.normal(0.0, noise_m, walk.heel.shape)
    toe = _opensim_frame(walk.toe, 0.063) + rng.normal(0.0, noise_m, walk.toe.shape)
    if drift_m is not None:
        heel[:, 1] += drift_m
        toe[:, 1] += drift_m
    return heel, toe


def _events(walk, det):
    ic_err, ic_hits, ic_spur = match_events(walk.samples(walk.ic_times), det.ic_samples_)
    fo_err, fo_hits, fo_spur = match_events(walk.samples(walk.fo_times), det.fo_samples_)
    assert (ic_hits, fo_hits, ic_spur, fo_spur) == (len(walk.ic_times), len(walk.fo_times), 0, 0)
    return ic_err, fo_err


@pytest.mark.parametrize("noise_m", [0.0, 0.0005, 0.002])
def test_default_contact_height_events(walk, noise_m):
    """The default: on the ground while the lowest point is within 5 mm of its stance end's level.

    On this exact rigid foot that is a fixed bias of the definition: the heel comes within 5 mm
    before it touches (it descends at 0.15 m/s: 2-3 samples), and the toe, leaving the ground
    from rest, takes 4-5 samples to rise 5 mm. Position noise (low-passed heights, a level from
    a low percentile) moves them by at most a sample.
    """
    heel, toe = _noisy(walk, noise_m, 12)
    det = KinematicEventDetector(DEFAULT).run(walk.time_s, heel, toe, "right")
    ic_err, fo_err = _events(walk, det)
    assert np.all((ic_err >= -4) & (ic_err <= -1)), ic_err
    assert np.all((fo_err >= 3) & (fo_err <= 6)), fo_err
    if noise_m == 0.0:
        assert np.all((ic_err >= -3) & (ic_err <= -2)), ic_err
        assert np.all((fo_err >= 4) & (fo_err <= 5)), fo_err
    # the stance is where the lowest point is within the contact height
    low = np.minimum(walk.heel[:, 2], walk.toe[:, 2])
    for a, b in zip(det.ic_samples_, det.fo_samples_[det.fo_samples_ > det.ic_samples_[0]]):
        assert low[a + 1:b - 1].max() < 0.005 + 4 * noise_m
    # event times between samples: the stance time is the true stance plus the definition's
    # bias (IC 2-3 samples early, FO 4-5 late), not rounded to whole samples
    s = det.strides_
    true_stance = walk.fo_times[1:] - walk.ic_times[:-1]
    got = 128.0 * (s["stance_times"].to_numpy() - true_stance[: len(s)])
    assert np.all((got >= 4.0) & (got <= 10.0)), got
    if noise_m == 0.0:
        assert np.all((got >= 6.0) & (got <= 8.0)), got


@pytest.mark.parametrize("noise_m", [0.0, 0.002])
@pytest.mark.parametrize("phase", [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
def test_default_events_with_a_drifting_stance_level(walk, noise_m, phase):
    """A foot whose lowest point drifts by several mm over a stance (a motion shown on a model of
    another size than the body that made it) keeps its events: each stance end has its own level.
    """
    drift = 0.005 * np.sin(2.0 * np.pi * (walk.time_s - walk.ic_times[0]) / 1.1 + phase)
    # the level moves by more than the contact height within every stance, which one level
    # per trial cannot follow
    spans = zip(walk.samples(walk.ic_times[:-1]), walk.samples(walk.fo_times[1:]))
    assert min(np.ptp(drift[a:b + 1]) for a, b in spans) > 0.005
    heel, toe = _noisy(walk, noise_m, 12, drift)
    det = KinematicEventDetector(DEFAULT).run(walk.time_s, heel, toe, "right")
    ic_err, fo_err = _events(walk, det)
    # the bands without drift (test_default_contact_height_events), IC up to 2 samples later:
    # a level sinking through the first 0.1 s of the stance lowers that end's level
    assert np.all((ic_err >= -4) & (ic_err <= 1)), ic_err
    assert np.all((fo_err >= 3) & (fo_err <= 6)), fo_err


def test_default_strides(walk):
    """Stride lengths, turns and clearances with the default events (as with the speed criterion)."""
    det = KinematicEventDetector(DEFAULT).run(walk.time_s, _opensim_frame(walk.heel, 0.063),
                                             _opensim_frame(walk.toe, 0.063), "right")
    s = det.strides_
    straight = ~s["turning_step"].to_numpy()
    np.testing.assert_allclose(s["stride_lengths"].to_numpy()[straight],
                               walk.stride_lengths[1:][straight], rtol=0.01)
    np.testing.assert_array_equal(s["turning_step"].to_numpy(), walk.turning[1:])
    # stride time: both ICs have the same bias, so the true stride time within half a sample
    np.testing.assert_allclose(s["stride_times"].to_numpy(), np.diff(walk.ic_times)[: len(s)],
                               atol=0.5 / 128.0)
    low = np.minimum(walk.heel[:, 2], walk.toe[:, 2])
    for _, row in s.iterrows():
        true_max = low[int(row["fo_samples"]): int(row["next_ic_samples"]) + 1].max()
        assert abs(row["clearances_max"] - true_max) < 0.003


@pytest.mark.parametrize("field, value, message", [
    ("contact_height_m", 0.0, "contact_height_m must be positive"),
    ("contact_level_s", -0.1, "contact_level_s must be positive"),
    ("contact_level_percentile", 101.0, "contact_level_percentile must be at most 100"),
])
def test_contact_height_settings_are_checked(field, value, message):
    with pytest.raises(ValidationError, match=message):
        KinematicEventConfig(**{field: value})


def test_kinematic_bad_input(walk):
    heel = _opensim_frame(walk.heel, 0.0)
    with pytest.raises(ValidationError, match="too short"):
        KinematicEventDetector().run(walk.time_s[:100], heel[:100], heel[:100], "left",
                                        path="motion.mot")
    with pytest.raises(ValidationError, match="do not match"):
        KinematicEventDetector().run(walk.time_s, heel[:-1], heel, "left")
    flat = np.zeros_like(heel)
    flat[:, 0] = np.linspace(0, 0.01, len(flat))
    with pytest.raises(ValidationError, match="no strides found"):
        KinematicEventDetector().run(walk.time_s, flat, flat, "left", path="motion.mot")
    # standing still: no speed to measure a stance by (and no division by a zero limit)
    still = np.zeros_like(heel)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValidationError, match="no strides found: the foot points do not move"):
            KinematicEventDetector().run(walk.time_s, still, still, "left", path="motion.mot")
