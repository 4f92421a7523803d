"""Fatigue Tempo: exact round trip, 300 frames per stance, tempo transfer, profiles."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biofatigue.errors import ValidationError
from biofatigue.tempo import TempoMap, TempoProfile, decode, encode, encoded_length, grid_positions

PAPER_STANCES = (76, 30, 61, 25, 71, 30)


def _layout(stance_lengths, gap_lengths):
    stances, pos = [], gap_lengths[0]
    for n, g in zip(stance_lengths, gap_lengths[1:]):
        stances.append((pos, pos + n))
        pos += n + g
    return stances, pos


@st.composite
def recordings(draw):
    n = draw(st.integers(1, 6))
    stance = draw(st.lists(st.integers(10, 400), min_size=n, max_size=n))
    gaps = draw(st.lists(st.integers(0, 250), min_size=n + 1, max_size=n + 1))
    cols = draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**31 - 1))
    method = draw(st.sampled_from(["cubic", "linear"]))
    return stance, gaps, cols, seed, method


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recordings())
def test_round_trip_exact_and_300_frames_per_stance(rec):
    stance, gaps, cols, seed, method = rec
    stances, total = _layout(stance, gaps)
    x = np.random.default_rng(seed).normal(scale=30.0, size=(total, cols)).cumsum(axis=0)
    enc, tm = encode(x, stances, method=method)
    assert enc.shape == (encoded_length(len(stance)), cols)
    for i, sl in enumerate(tm.encoded_stance_slices()):
        seg = enc[sl]
        assert seg.shape[0] == 300
        a, b = stances[i]
        # every original that owns a slot sits verbatim at its integer grid position
        if b - a <= 300:
            np.testing.assert_array_equal(seg[grid_positions(b - a, 300)], x[a:b])
    back = decode(enc, tm, method=method)
    assert back.shape == x.shape
    assert np.max(np.abs(back - x)) <= 1e-9


def test_paper_example_six_stances_to_6x300():
    stances, total = _layout(PAPER_STANCES, (20, 45, 40, 50, 38, 44, 15))
    t = np.arange(total) / 128.0
    df = pd.DataFrame({"hip_flexion_r": 30 * np.sin(2 * np.pi * t), "pelvis_tx": t * 1.2},
                      index=pd.Index(t, name="time"))
    enc, tm = encode(df, stances)
    assert list(enc.columns) == ["hip_flexion_r", "pelvis_tx"]
    assert [len(enc.iloc[s]) for s in tm.encoded_stance_slices()] == [300] * 6
    assert tm.stance_frames == PAPER_STANCES
    back = decode(enc, tm)
    np.testing.assert_allclose(back.to_numpy(), df.to_numpy(), rtol=0, atol=1e-12)
    assert tm.sampling_rate_hz == pytest.approx(128.0)
    np.testing.assert_allclose(back.index.to_numpy(), t, atol=1e-9)


def test_new_frames_follow_the_signal():
    """New frames interpolate the underlying motion (a smooth sine, cubic: close to truth)."""
    stances, total = _layout((40,), (30, 30))
    t = np.arange(total, dtype=float)
    x = np.sin(2 * np.pi * t / 60.0)[:, None]
    enc, tm = encode(x, stances)
    sl = tm.encoded_stance_slices()[0]
    # original time of each grid frame: piecewise linear through the knots (p_k, k), (300, 40)
    tau = 30 + np.interp(np.arange(300), np.append(grid_positions(40, 300), 300), np.arange(41))
    np.testing.assert_allclose(enc[sl, 0], np.sin(2 * np.pi * tau / 60.0), atol=2e-4)


def test_angles_do_not_wrap_through_zero():
    a = np.concatenate([np.linspace(170, 179, 10), np.linspace(-179, -170, 10)])
    df = pd.DataFrame({"pelvis_rotation": a})
    enc, tm = encode(df, [(0, 20)], frames_per_swing=5, method="linear")
    stance = enc["pelvis_rotation"].to_numpy()[5:305]
    assert np.all(np.abs(stance) >= 169.99)  # never passes through 0
    np.testing.assert_array_equal(decode(enc, tm, method="linear")["pelvis_rotation"], a)


def test_long_stance_overflow_exact_only_for_its_own_encoding():
    stances, total = _layout((400, 60), (10, 30, 5))
    t = np.arange(total)[:, None] / 100.0
    x = np.hstack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.3 * t)])
    enc, tm = encode(x, stances)
    assert len(tm.overflow[1]) == 100  # 400 originals, 300 slots
    assert np.max(np.abs(decode(enc, tm) - x)) <= 1e-9
    # modified normalised data (e.g. a network's output): nothing stale is copied back
    shifted = decode(enc + 5.0, tm)
    np.testing.assert_allclose(shifted, x + 5.0, atol=1e-3)  # interpolated, not copied
    assert not np.any(np.isclose(shifted[10:410], x[10:410], atol=1.0, rtol=0))
    # the map survives JSON
    tm2 = TempoMap.from_dict(json.loads(json.dumps(tm.to_dict())))
    assert np.max(np.abs(decode(enc, tm2) - x)) <= 1e-9


def test_tempo_transfer_cycles_target_durations():
    src_stances, total = _layout((70, 70, 70, 70, 70), (10, 40, 40, 40, 40, 12))
    x = np.random.default_rng(2).normal(size=(total, 3)).cumsum(axis=0)
    enc, tm = encode(x, src_stances)
    tgt_stances, tgt_total = _layout((30, 80), (5, 45, 9))
    _, other = encode(np.zeros((tgt_total, 3)), tgt_stances)
    out = decode(enc, other)
    # 5 encoded stances; target has 2 -> durations cycled: 30, 80, 30, 80, 30; swings 45 each
    assert len(out) == 5 + (30 + 80 + 30 + 80 + 30) + 4 * 45 + 9
    # same number of stances: durations applied one to one, frames picked from the grid
    _, same_n = encode(np.zeros((total + 100, 3)), _layout((50, 90, 60, 30, 100), (3,) * 6)[0])
    out2 = decode(enc, same_n)
    assert len(out2) == same_n.original_length - (total + 100 - same_n.original_length) * 0
    # stance 0 with 50 frames reads grid positions round(k*300/50) of encoded stance 0
    sl = tm.encoded_stance_slices()[0]
    np.testing.assert_array_equal(out2[3:53], enc[sl][grid_positions(50, 300)])


def test_profile_from_strides_summary_save_load_apply(tmp_path):
    ic = np.array([100, 230, 362, 490, 620, 750])
    fo = ic + np.array([76, 80, 78, 74, 300, 79])
    strides = pd.DataFrame({"stride_index": range(6), "ic_samples": ic, "fo_samples": fo,
                            "is_outlier": [False, False, False, False, True, False],
                            "turning_step": [False] * 6})
    csv = tmp_path / "strides.csv"
    strides.to_csv(csv, index=False)
    prof = TempoProfile.from_strides(csv)
    assert prof.stance_frames == (76, 80, 78, 74, 79)
    assert prof.swing_frames == (130 - 76, 132 - 80, 128 - 78)
    s = prof.summary()
    st_s = np.array([76, 80, 78, 74, 79]) / 128.0
    assert s["stance_time_mean_s"] == pytest.approx(st_s.mean())
    assert s["stance_time_cv"] == pytest.approx(st_s.std() / st_s.mean())
    prof.save(tmp_path / "p.json")
    assert TempoProfile.load(tmp_path / "p.json") == prof
    stances, total = _layout((60, 60, 60), (8, 50, 50, 8))
    x = np.random.default_rng(3).normal(size=(total, 2))
    enc, tm = encode(x, stances)
    new_map = prof.tempo_map(like=tm)
    assert new_map.stance_frames == (76, 80, 78) and new_map.gap_frames == (8, 54, 52, 8)
    out = prof.apply(enc, like=tm)
    assert len(out) == new_map.original_length


@pytest.mark.parametrize("stances, what", [
    ([(10, 50), (40, 80)], "overlaps"), ([(10, 5)], "empty"), ([(0, 500)], "outside"), ([], "no stances"),
])
def test_invalid_stances_raise(stances, what):
    with pytest.raises(ValidationError, match=what):
        encode(np.zeros((100, 2)), stances)


def test_decode_rejects_wrong_layout():
    enc, tm = encode(np.zeros((100, 1)), [(10, 50)])
    with pytest.raises(ValidationError, match="expected"):
        decode(enc[:-1], tm)


def test_strides_without_event_columns_raise(tmp_path):
    with pytest.raises(ValidationError, match="ic_samples"):
        TempoProfile.from_strides(pd.DataFrame({"stride_times": [1.0]}))


def test_round_trip_on_real_ik_motion(reference_gait_path):
    """A real marker-based IK gait cycle (OpenSim example, 60 Hz, degrees): exact round trip."""
    from biofatigue.io import read_table

    table = read_table(reference_gait_path)
    q = table.data
    n = len(q)
    # one stance of ~60 % of the cycle, and a second shorter one, inside the recording
    stances = [(2, 2 + int(0.55 * n)), (int(0.62 * n), n - 3)]
    enc, tm = encode(q, stances)
    assert list(enc.columns) == list(q.columns)
    assert [len(enc.iloc[s]) for s in tm.encoded_stance_slices()] == [300, 300]
    back = decode(enc, tm)
    assert np.max(np.abs(back.to_numpy() - q.to_numpy())) <= 1e-9
    np.testing.assert_allclose(back.index.to_numpy(), q.index.to_numpy(), atol=1e-6)
    # new frames stay within the motion's range (smooth 60 Hz angles: no spline overshoot to speak of)
    span = q.max() - q.min()
    assert ((enc.max() - q.max()) <= 0.02 * span + 1e-9).all()
    assert ((q.min() - enc.min()) <= 0.02 * span + 1e-9).all()


@pytest.mark.parametrize("n", [4, 5, 17, 400])
def test_cubic_frames_are_scipys_not_a_knot_spline(n):
    """New frames are scipy's not-a-knot CubicSpline over the sample index, to the bit (the
    module computes it for unit-spaced knots itself); originals are copied, angle columns with a
    wrap are unwrapped before and wrapped after."""
    from scipy.interpolate import CubicSpline

    from biofatigue.tempo._grid import _Interpolant

    rng = np.random.default_rng(n)
    x = np.column_stack([np.cumsum(rng.normal(size=n)) * 3.0,
                         (np.linspace(150.0, 230.0, n) + 180.0) % 360.0 - 180.0,  # passes +-180
                         rng.normal(size=n) * 1e-3])
    tau = np.concatenate([rng.uniform(0.0, n - 1.0, 200), np.arange(n, dtype=float), [0.0, n - 1.0]])
    got = _Interpolant(x, "cubic", [1])(tau)
    y = x.copy()
    y[:, 1] = np.unwrap(x[:, 1], period=360.0)
    ref = CubicSpline(np.arange(n, dtype=float), y, axis=0, bc_type="not-a-knot")(tau)
    ref[:, 1] = (ref[:, 1] + 180.0) % 360.0 - 180.0
    exact = tau == np.round(tau)
    ref[exact] = x[tau[exact].astype(int)]
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)  # to the bit on x86-64
