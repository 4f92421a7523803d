"""Synthesis's whole-array steps against the per-stance and per-column functions they replace:
the same values, bit for bit (no trained run needed)."""

from __future__ import annotations

import numpy as np
import pytest

from biofatigue import consts
from biofatigue.fatiguefusion import FatigueFusion, Q_COLUMNS, StanceBatch, SynthesisConfig
from biofatigue.fatiguefusion import _assemble as asm
from biofatigue.learn import canonical_heading, mirror, pelvis_angles, pelvis_rotation_matrix, rotation_about_vertical
from biofatigue.tempo import grid_positions

ROT = [Q_COLUMNS.index(c) for c in consts.PELVIS_ROTATIONS]
TR = [Q_COLUMNS.index(c) for c in consts.PELVIS_TRANSLATIONS]


def _stances(seed: int, n: int = 7, g: int = 300) -> StanceBatch:
    """Walking-like stances: smooth coordinates, pelvis rotation around the stance's heading
    (some near +-180 deg, where unwrapping matters), forward translation, both feet."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, g)
    q = np.empty((n, g, len(Q_COLUMNS)))
    for k in range(n):
        for j in range(len(Q_COLUMNS)):
            q[k, :, j] = rng.normal() * 20.0 * np.sin(2 * np.pi * (s + rng.uniform())) + rng.normal() * 5.0
        q[k, :, ROT[2]] = rng.choice([0.0, 178.0, -178.0, 90.0]) + 8.0 * np.sin(2 * np.pi * s)
        q[k, :, TR[0]] = 1.2 * s + rng.normal()
        q[k, :, TR[1]] = 0.93 + 0.02 * np.sin(4 * np.pi * s)
        q[k, :, TR[2]] = 0.1 * s + rng.normal()
    foot = ["right" if k % 2 else "left" for k in range(n)]
    heading = rng.uniform(-np.pi, np.pi, n)
    spans = [(100 * k, 100 * k + 80) for k in range(n)]
    return StanceBatch(q, np.zeros_like(q), foot, spans, heading, np.full(n, 0.6))


# the whole-array steps give the per-stance code's numbers to the bit on x86-64; compared
# to 1e-12 so that another platform's floating-point order does not fail them


def _change_per_stance(batch, chain, cfg):
    ref = chain["q_nf_hat"] if cfg.mode == "residual" else batch.q
    delta_c = chain["q_f"] - ref
    out = np.empty_like(delta_c)
    for k in range(len(delta_c)):
        q0, q1 = batch.q[k], batch.q[k] + delta_c[k]
        if batch.mirrored[k]:
            q0, q1 = mirror(q0, Q_COLUMNS), mirror(q1, Q_COLUMNS)
        d = q1 - q0
        turn = rotation_about_vertical(batch.heading_rad[k])
        a0 = pelvis_angles(turn @ pelvis_rotation_matrix(np.deg2rad(q0[:, ROT])))
        a1 = pelvis_angles(turn @ pelvis_rotation_matrix(np.deg2rad(q1[:, ROT])))
        d[:, ROT] = (np.rad2deg(a1 - a0) + 180.0) % 360.0 - 180.0
        d[:, TR] = 0.0
        out[k] = d
    return out


def _output_per_stance(batch, delta):
    out = np.empty_like(delta)
    for k in range(len(delta)):
        q0 = mirror(batch.q[k], Q_COLUMNS) if batch.mirrored[k] else batch.q[k]
        q_abs, _, _ = canonical_heading(q0, Q_COLUMNS, heading_rad=-batch.heading_rad[k])
        q_new, _, _ = canonical_heading(q_abs + delta[k], Q_COLUMNS, heading_rad=batch.heading_rad[k])
        out[k] = mirror(q_new, Q_COLUMNS) if batch.mirrored[k] else q_new
    return out


@pytest.mark.parametrize("mode", ["residual", "paper"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stance_change_and_output_equal_the_per_stance_turns(seed, mode):
    ff = object.__new__(FatigueFusion)  # the two steps use no model
    batch = _stances(seed)
    rng = np.random.default_rng(100 + seed)
    chain = {"q_f": batch.q + rng.normal(size=batch.q.shape), "q_nf_hat": batch.q + 0.1 * rng.normal(size=batch.q.shape)}
    cfg = SynthesisConfig(profiles=(("sub_02", 1.0),), mode=mode)
    delta = ff.stance_change(batch, chain, cfg)
    np.testing.assert_allclose(delta, _change_per_stance(batch, chain, cfg), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ff.stance_output(batch, delta), _output_per_stance(batch, delta), rtol=1e-12, atol=1e-12)


def test_interp_columns_is_numpy_interp_per_column():
    rng = np.random.default_rng(0)
    for case in range(300):
        n, c = int(rng.integers(1, 30)), int(rng.integers(1, 4))
        if case % 2:  # integer knots and frames, as the stance grids
            xp = np.sort(rng.choice(np.arange(400), n, replace=False)).astype(float)
            x = rng.integers(-5, 405, 80).astype(float)
        else:
            xp = np.cumsum(rng.uniform(1e-3, 1.0, n))
            x = np.concatenate([rng.uniform(xp[0] - 1.0, xp[-1] + 1.0, 80), xp])
        fp = rng.normal(size=(n, c)) * 10.0 ** rng.integers(-3, 4)
        ref = np.column_stack([np.interp(x, xp, fp[:, j]) for j in range(c)])
        np.testing.assert_allclose(asm.interp_columns(x, xp, fp), ref, rtol=1e-12, atol=1e-12)


def test_stance_grids_and_gap_filling_are_numpy_interp():
    rng = np.random.default_rng(1)
    for n in (1, 2, 80, 299, 300, 301, 450):
        v = rng.normal(size=(n, 3))
        pos = grid_positions(n, 300) if n <= 300 else np.arange(n) * 300 / n
        ref = np.column_stack([np.interp(np.arange(300), pos, v[:, j]) for j in range(3)])
        np.testing.assert_allclose(asm.to_stance_grid(v, 300), ref, rtol=1e-12, atol=1e-12)
    g = rng.normal(size=(300, 2))
    ref = np.column_stack([np.interp(np.arange(450) * 300 / 450, np.arange(300), g[:, j]) for j in range(2)])
    np.testing.assert_allclose(asm.at_stance_frames(g, 450), ref, rtol=1e-12, atol=1e-12)
    values = rng.normal(size=(200, 3))
    values[[0, 1, 50, 51, 52, 120, 199]] = np.nan
    covered = np.isfinite(values).all(axis=1)
    idx, frames = np.flatnonzero(covered), np.arange(200)
    ref = values.copy()
    for j in range(3):
        ref[~covered, j] = np.interp(frames[~covered], idx, values[idx, j])
    np.testing.assert_allclose(asm.fill_gaps(values, 100.0, fade_s=None), ref, rtol=1e-12, atol=1e-12)
