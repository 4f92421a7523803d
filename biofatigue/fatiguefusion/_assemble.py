"""From per-stance results to whole motions, and the post-processing of a synthesized motion.

The learned stages work on stances (300-frame Fatigue Tempo grid). A whole motion is assembled
from the stances of both feet: each stance's values are taken at its own original frames and
blended with a window that is 1 over the stance and tapers off over its first and last
``taper_frac`` (so overlapping stances of the two feet, in double support, hand over smoothly);
frames no valid stance covers (a turn, a flagged stride) are interpolated linearly between their
neighbours, and the change fades out over ``fade_s`` before the first and after the last stance.

Post-processing (the spec's): Savitzky-Golay smoothing of the synthesized change, coordinates
held in the model's ranges, the root path aligned to the source's and the feet in contact kept
from sliding (foot-skate measured before and after).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.signal import savgol_filter

from biofatigue import consts
from biofatigue.tempo import grid_positions
from biofatigue.model import frame_kinematics

#: Heel and toe frames of each foot: the slower one is the foot's pivot on the ground.
FOOT_FRAMES: dict[str, tuple[str, str]] = {"right": ("calcn_r", "toes_r"), "left": ("calcn_l", "toes_l")}


def interp_columns(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """(len(x), C) :func:`numpy.interp` of every column of ``fp`` (len(xp), C) at finite ``x``.

    One pass for all columns with numpy's own arithmetic (``slope (x - xp[j]) + fp[j]`` between
    knots, ``slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])``; a knot's value on it, the end
    values beyond the ends), so the values are ``np.interp``'s, column by column (tested).

    Parameters
    ----------
    x
        Where to interpolate (finite).
    xp
        Increasing knots.
    fp
        Values at the knots, one column per series.

    Returns
    -------
    numpy.ndarray
        The interpolated values.
    """
    x = np.asarray(x, dtype=np.float64)
    xp = np.asarray(xp, dtype=np.float64)
    fp = np.asarray(fp, dtype=np.float64)
    j = np.searchsorted(xp, x, side="right") - 1
    jc = np.clip(j, 0, len(xp) - 1)
    out = fp[jc]
    between = (j >= 0) & (j < len(xp) - 1) & (xp[jc] != x)
    if between.any():
        k = j[between]
        slope = (fp[k + 1] - fp[k]) / (xp[k + 1] - xp[k])[:, None]
        out[between] = slope * (x[between] - xp[k])[:, None] + fp[k]
    return out


def at_stance_frames(values: np.ndarray, n_frames: int) -> np.ndarray:
    """(n_frames, C) values of one encoded stance (G, C) at its ``n_frames`` original frames."""
    g = values.shape[0]
    if n_frames <= g:
        return values[grid_positions(n_frames, g)]
    pos = np.arange(n_frames) * g / n_frames  # longer than the grid: read between the slots
    return interp_columns(pos, np.arange(g), values)


def to_stance_grid(values: np.ndarray, grid_frames: int) -> np.ndarray:
    """(grid_frames, C) of values (n, C) on one stance's original frames (linear in between)."""
    n = values.shape[0]
    pos = grid_positions(n, grid_frames) if n <= grid_frames else np.arange(n) * grid_frames / n
    return interp_columns(np.arange(grid_frames), pos, values)


def taper(n_frames: int, frac: float) -> np.ndarray:
    """(n,) window: 1 in the middle, sin^2 ramps over ``frac`` of the stance at both ends (> 0)."""
    w = np.ones(n_frames)
    k = max(1, int(round(frac * n_frames)))
    ramp = np.sin(0.5 * np.pi * (np.arange(k) + 0.5) / k) ** 2
    w[:k] = np.minimum(w[:k], ramp)
    w[n_frames - k:] = np.minimum(w[n_frames - k:], ramp[::-1])
    return w


def blend(n_total: int, stances: list[tuple[int, int]], values: list[np.ndarray], taper_frac: float
          ) -> tuple[np.ndarray, np.ndarray]:
    """Window-weighted mean of per-stance values on the motion's frames.

    Returns ``(values (T, C) with NaN where no stance covers, weight (T,))``.
    """
    c = values[0].shape[1]
    acc = np.zeros((n_total, c))
    weight = np.zeros(n_total)
    windows: dict[int, np.ndarray] = {}  # stances of one length share their window
    for (start, stop), v in zip(stances, values):
        n = stop - start
        w = windows.get(n)
        if w is None:
            w = windows[n] = taper(n, taper_frac)
        acc[start:stop] += w[:, None] * v
        weight[start:stop] += w
    out = np.full((n_total, c), np.nan)
    covered = weight > 0
    out[covered] = acc[covered] / weight[covered, None]
    return out, weight


def fill_gaps(values: np.ndarray, rate_hz: float, *, fade_s: float | None) -> np.ndarray:
    """Interpolate NaN rows between covered ones; before/after the covered span fade to 0
    over ``fade_s`` (``None``: hold the edge value)."""
    out = values.copy()
    covered = np.isfinite(out).all(axis=1)
    idx = np.flatnonzero(covered)
    if idx.size == 0:
        return np.zeros_like(out)
    frames = np.arange(len(out))
    if not covered.all():
        out[~covered] = interp_columns(frames[~covered], idx, out[idx])
    if fade_s is not None:
        n_fade = max(1, int(round(fade_s * rate_hz)))
        first, last = idx[0], idx[-1]
        before = frames < first
        after = frames > last
        # cosine fade from the edge value to 0 over n_fade frames, 0 beyond
        d = (first - frames[before]) / n_fade
        out[before] *= (0.5 * (1 + np.cos(np.pi * np.clip(d, 0, 1))))[:, None]
        d = (frames[after] - last) / n_fade
        out[after] *= (0.5 * (1 + np.cos(np.pi * np.clip(d, 0, 1))))[:, None]
    return out


def savgol(values: np.ndarray, rate_hz: float, window_s: float, polyorder: int) -> np.ndarray:
    """Savitzky-Golay smoothing along time (window in s, made odd and > polyorder)."""
    n = int(round(window_s * rate_hz)) | 1
    n = max(n, polyorder + 2 + (polyorder % 2 == 0))
    if n % 2 == 0:
        n += 1
    if len(values) < n:
        return values
    return savgol_filter(values, n, polyorder, axis=0, mode="interp")


def coordinate_ranges_deg(model: Any, columns) -> dict[str, tuple[float, float]]:
    """``{coordinate: (min, max)}`` of the model's coordinates, rotations in degrees."""
    cs = model.getCoordinateSet()
    out = {}
    for i in range(cs.getSize()):
        c = cs.get(i)
        name = c.getName()
        if name not in columns:
            continue
        lo, hi = c.getRangeMin(), c.getRangeMax()
        if name not in consts.NOT_CONVERTED_TO_DEGREES:
            lo, hi = np.rad2deg(lo), np.rad2deg(hi)
        out[name] = (float(lo), float(hi))
    return out


def locked_coordinates(model: Any, columns) -> list[str]:
    """The coordinates among ``columns`` that ``model`` locks (``locked="true"`` in its ``.osim``)."""
    cs = model.getCoordinateSet()
    locked = {cs.get(i).getName() for i in range(cs.getSize()) if cs.get(i).getDefaultLocked()}
    return [c for c in columns if c in locked]


def clamp_to_ranges(motion: pd.DataFrame, ranges: dict[str, tuple[float, float]]) -> dict[str, int]:
    """Hold every coordinate inside its range (in place); frames clamped per coordinate."""
    clamped = {}
    for name, (lo, hi) in ranges.items():
        v = motion[name].to_numpy()
        n = int(np.sum((v < lo) | (v > hi)))
        if n:
            motion[name] = np.clip(v, lo, hi)
            clamped[name] = n
    return clamped


def largest_step(motion: pd.DataFrame, columns) -> dict[str, float]:
    """Largest frame-to-frame change of each column."""
    d = np.abs(np.diff(motion.loc[:, list(columns)].to_numpy(np.float64), axis=0))
    return {c: float(v) for c, v in zip(columns, d.max(axis=0))}


@dataclass
class FootSkate:
    """Horizontal speed of the planted foot point over the contact frames of both feet.

    Attributes
    ----------
    ratio
        Share of contact frames whose planted point moves faster than ``threshold_m_s``.
    mean_speed_m_s
        Mean horizontal speed of the planted point over the contact frames.
    threshold_m_s
        Speed above which a planted foot counts as sliding.
    n_contact_frames
        Contact frames of both feet together.
    """

    ratio: float
    mean_speed_m_s: float
    threshold_m_s: float
    n_contact_frames: int

    def to_dict(self) -> dict[str, float]:
        return {"ratio": self.ratio, "mean_speed_m_s": self.mean_speed_m_s,
                "threshold_m_s": self.threshold_m_s, "n_contact_frames": self.n_contact_frames}


def foot_points(model: Any, motion_deg: pd.DataFrame) -> dict[str, np.ndarray]:
    """Ground positions (T, 3) of the heel and toe frames of both feet (OpenSim FK)."""
    names = {c.getName() for c in (model.getCoordinateSet().get(i)
                                   for i in range(model.getCoordinateSet().getSize()))}
    rad = motion_deg.loc[:, [c for c in motion_deg.columns if c in names and c not in consts.COUPLED_COORDINATES]].copy()
    rot = [c for c in rad.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
    rad[rot] = np.deg2rad(rad[rot].to_numpy())
    frames = [f for pair in FOOT_FRAMES.values() for f in pair]
    fk = frame_kinematics(model, rad, frames, velocities=False, accelerations=False)
    return {f: fk[f].position_m for f in frames}


def planted_velocity(points: dict[str, np.ndarray], rate_hz: float) -> dict[str, np.ndarray]:
    """Per foot: (T, 2) horizontal (x, z) velocity of its pivot, the slower of heel and toe.

    A foot rolling over its heel, then its forefoot, pivots about the point on the ground; of
    the two points the pivot is the one that moves less (a sliding foot moves at both)."""
    out = {}
    for foot, (heel, toe) in FOOT_FRAMES.items():
        vh = np.gradient(points[heel][:, [0, 2]], axis=0) * rate_hz
        vt = np.gradient(points[toe][:, [0, 2]], axis=0) * rate_hz
        heel_slower = np.linalg.norm(vh, axis=1) <= np.linalg.norm(vt, axis=1)
        out[foot] = np.where(heel_slower[:, None], vh, vt)
    return out


def skate(velocity: dict[str, np.ndarray], weight: dict[str, np.ndarray], threshold_m_s: float,
          shift_velocity: np.ndarray | None = None) -> FootSkate:
    """Foot skate over the frames where a foot fully bears (contact weight 1: its stance less
    the roll-over at heel strike and push-off); ``shift_velocity`` (T, 2) is added to every
    point (a root translation moves every body point alike)."""
    speeds = []
    for foot, v in velocity.items():
        vv = v if shift_velocity is None else v + shift_velocity
        speeds.append(np.linalg.norm(vv[weight[foot] >= 1.0 - 1e-9], axis=1))
    s = np.concatenate(speeds) if speeds else np.zeros(0)
    if s.size == 0:
        return FootSkate(float("nan"), float("nan"), threshold_m_s, 0)
    return FootSkate(float(np.mean(s > threshold_m_s)), float(s.mean()), threshold_m_s, int(s.size))


def skate_correction(velocity: dict[str, np.ndarray], weight: dict[str, np.ndarray]) -> np.ndarray:
    """(T, 2) horizontal root velocity that keeps the feet in contact still: minus their pivots'
    velocities, weighted by contact (the foot in mid-stance dominates in double support); 0
    where no foot is in contact."""
    n = next(iter(velocity.values())).shape[0]
    total = np.zeros((n, 2))
    wsum = np.zeros(n)
    for foot, v in velocity.items():
        w = weight[foot]
        total -= w[:, None] * v
        wsum += w
    return np.where(wsum[:, None] > 0, total / np.maximum(wsum, 1e-12)[:, None], 0.0)


def contact_weight(n_frames: int, stances: list[tuple[int, int]], roll_frac: float) -> np.ndarray:
    """(T,) contact weight of one foot: 1 over each stance less ``roll_frac`` at both ends
    (heel strike and push-off roll-over), sin^2 ramps there, 0 in swing."""
    w = np.zeros(n_frames)
    for a, b in stances:
        a2, b2 = max(a, 0), min(b, n_frames)
        if b2 > a2:
            w[a2:b2] = np.maximum(w[a2:b2], taper(b - a, roll_frac)[a2 - a:b2 - a])
    return w
