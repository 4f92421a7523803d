"""Fatigue Tempo: stance-normalised time domain that keeps every original frame.

Layout of the encoded (normalised) sequence
-------------------------------------------
A recording with N stances ``[start_i, stop_i)`` is cut into 2N + 1 segments::

    lead | stance_0 | swing_0 | stance_1 | ... | swing_{N-2} | stance_{N-1} | tail

Every stance becomes exactly ``frames_per_stance`` (300) frames. Every non-stance segment (the
frames before the first stance, each swing between consecutive stances, the frames after the last
stance) becomes exactly ``frames_per_swing`` (default 200, a typical 60/40 stance/swing ratio of a
300-frame stance) frames with the same algorithm. The encoded length is therefore always
``(N + 1) * frames_per_swing + N * frames_per_stance``, so the layout of an encoded sequence is
known from its length alone and :func:`decode` can render it with *any* tempo map (tempo transfer).
Stances given as contiguous strides (no frames between them) give empty swing segments; an empty
segment is encoded as ``frames_per_swing`` copies of the next original frame and decodes to nothing.

Keeping the originals
---------------------
A segment of ``n`` original frames on a grid of ``m`` frames: for ``n <= m`` original ``k`` sits at
grid position ``p_k = round(k * m / n)`` (half up; distinct and < m for n <= m). Grid position ``m``
is the next segment's first frame, so the time scale is uniform across the whole segment including
its last interval. New frames are interpolated between the originals in original time
(``tau(j)`` is piecewise linear through the knots ``(p_k, k)`` and ``(m, n)``).

For ``n > m`` (e.g. a 400-frame stance), 300 originals cannot have distinct integer slots. Slot
``j`` then holds original ``k_j = round(j * n / m)`` verbatim (a uniform subsample: the grid is still
an exact time normalisation) and the other ``n - m`` originals are stored in the tempo map
(``TempoMap.overflow``) together with a sha256 of the encoded array. :func:`decode` puts them back
only when it is given exactly that encoded array (same fingerprint), so the round trip stays exact;
for any other encoded data (e.g. a network's output in the normalised domain, or tempo transfer)
those frames are interpolated from the grid, never copied from the stale original.

Interpolation
-------------
``method="cubic"`` (default): a C2 cubic spline (``scipy.interpolate.CubicSpline``, not-a-knot;
its values computed here for the unit-spaced knots, see ``_Interpolant``)
through the original samples over original sample index, because the normalised motion feeds inverse
dynamics, which uses second derivatives; joint angles at 100-128 Hz are smooth enough that the
spline's overshoot between samples is negligible. ``method="linear"`` is available (no overshoot,
C0 only). Original frames are always copied verbatim, never evaluated through the spline.

Angles are treated as plain continuous values (OpenSim IK writes continuous coordinates). Columns
named like rotational model coordinates (or listed in ``angle_columns``) are additionally unwrapped
(period 360 deg) before interpolation and new frames are wrapped back to [-180, 180) only if that
column contained a wrap, so a +179 -> -179 step is interpolated through 180, never through 0.
Unwrapping only acts on jumps > 180, so continuous degrees and radians pass unchanged.

Decoding and tempo transfer
---------------------------
``decode(encoded, tempo_map)`` renders each encoded segment with the map's original lengths. With
the map returned by :func:`encode` for that data, the original frames come back exactly. With
another map (another subject or condition), stance ``i`` of the encoded motion gets the target's
stance ``i mod N_target`` duration and swing ``i`` the target's swing ``i mod (N_target - 1)``
duration: the target durations are **cycled** when the target has fewer stances and **truncated**
when it has more, so the whole encoded motion is always rendered. Lead and tail take the target's
lead and tail lengths (use :meth:`TempoMap.with_durations` to keep the source's lead/tail).
For ``n_t <= m`` target frame ``k`` is read at the integer grid position ``p_k`` (frame extraction,
no interpolation); for ``n_t > m`` slot frames are read verbatim and the others interpolated.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any
import json

import numpy as np
import pandas as pd
from scipy.interpolate import interp1d
from scipy.linalg import solve_banded

from biofatigue.consts import ALL_COORDINATES, FRAMES_PER_STANCE, TRANSLATIONAL_COORDINATES
from biofatigue.errors import ValidationError
from biofatigue.provenance import write_json_atomic

__all__ = [
    "TempoConfig", "TempoMap", "encode", "decode", "grid_positions", "encoded_length",
]

_ROTATIONAL = frozenset(ALL_COORDINATES) - frozenset(TRANSLATIONAL_COORDINATES)
_ANGLE_PERIOD_DEG = 360.0


@dataclass(frozen=True)
class TempoConfig:
    """Defaults of the Fatigue Tempo module (one place).

    Attributes
    ----------
    frames_per_stance
        Grid size of every stance (the paper's 300).
    frames_per_swing
        Grid size of every non-stance segment (lead, swings, tail).
    method
        ``"cubic"`` (C2 spline, default) or ``"linear"`` interpolation of new frames.
    """

    frames_per_stance: int = FRAMES_PER_STANCE
    frames_per_swing: int = 200
    method: str = "cubic"


DEFAULTS = TempoConfig()


# ------------------------------------------------------------------------------------------
# grid arithmetic
def _round_half_up_ratio(num: np.ndarray, den: int) -> np.ndarray:
    """``round(num / den)`` with halves rounded up, in exact integer arithmetic."""
    return (2 * num + den) // (2 * den)


def grid_positions(n_frames: int, grid_frames: int) -> np.ndarray:
    """Grid slot of each original frame of a segment (``n <= m``) or original of each slot (``n > m``).

    Parameters
    ----------
    n_frames
        Number of original frames ``n`` in the segment.
    grid_frames
        Grid size ``m`` (300 for a stance).

    Returns
    -------
    numpy.ndarray of int
        For ``n <= m``: ``(n,)`` grid positions ``round(k m / n)`` of originals ``k = 0..n-1``
        (strictly increasing, ``< m``). For ``n > m``: ``(m,)`` original indices
        ``round(j n / m)`` kept in slots ``j = 0..m-1``.

    Examples
    --------
    >>> grid_positions(4, 8).tolist()
    [0, 2, 4, 6]
    """
    if n_frames <= grid_frames:
        return _round_half_up_ratio(np.arange(n_frames, dtype=np.int64) * grid_frames, n_frames)
    return _round_half_up_ratio(np.arange(grid_frames, dtype=np.int64) * n_frames, grid_frames)


def _knots(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(grid coordinate, original offset) knots of a segment, including the end knot (m, n)."""
    if n <= m:
        grid = np.append(grid_positions(n, m), m).astype(float)
        orig = np.arange(n + 1, dtype=float)
    else:
        grid = np.arange(m + 1, dtype=float)
        orig = np.append(grid_positions(n, m), n).astype(float)
    return grid, orig


def encoded_length(n_stances: int, frames_per_stance: int = DEFAULTS.frames_per_stance,
                   frames_per_swing: int = DEFAULTS.frames_per_swing) -> int:
    """Length of the encoded sequence of ``n_stances`` stances.

    Parameters
    ----------
    n_stances
        Number of stances.
    frames_per_stance
        Frames of each encoded stance.
    frames_per_swing
        Frames of each non-stance segment (before the first stance, between stances, after the last).

    Returns
    -------
    int
        ``(n_stances + 1) * frames_per_swing + n_stances * frames_per_stance``.
    """
    return (n_stances + 1) * frames_per_swing + n_stances * frames_per_stance


# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TempoMap:
    """Timing of a recording: what :func:`decode` needs to render the normalised domain.

    Attributes
    ----------
    stance_frames
        Original length (frames) of each stance, in order.
    gap_frames
        Original length of the ``N + 1`` non-stance segments: lead, the ``N - 1`` swings, tail.
    frames_per_stance, frames_per_swing
        Grid sizes used in the encoded domain.
    sampling_rate_hz
        Sampling rate of the original frames, if known (decoded DataFrames get a time index).
    time_start_s
        Time of the first original frame (decoded time index starts there).
    overflow
        ``{segment index: (k, C) values}`` of originals without a grid slot (segments longer than
        their grid); segment index ``2 i + 1`` is stance ``i``, ``2 i`` the gap before it.
    source_sha256
        Fingerprint of the encoded array ``overflow`` belongs to.
    """

    stance_frames: tuple[int, ...]
    gap_frames: tuple[int, ...]
    frames_per_stance: int = DEFAULTS.frames_per_stance
    frames_per_swing: int = DEFAULTS.frames_per_swing
    sampling_rate_hz: float | None = None
    time_start_s: float = 0.0
    overflow: dict[int, np.ndarray] = field(default_factory=dict, repr=False, compare=False)
    source_sha256: str | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stance_frames", tuple(int(x) for x in self.stance_frames))
        object.__setattr__(self, "gap_frames", tuple(int(x) for x in self.gap_frames))
        n = len(self.stance_frames)
        if n < 1:
            raise ValidationError("a tempo map needs at least one stance", expected=">= 1 stance",
                                  actual=0)
        if len(self.gap_frames) != n + 1:
            raise ValidationError("gap_frames must hold lead, N - 1 swings and tail",
                                  expected=n + 1, actual=len(self.gap_frames))
        if min(self.stance_frames) < 1:
            raise ValidationError("every stance needs at least one frame", expected=">= 1",
                                  actual=min(self.stance_frames))
        if min(self.gap_frames) < 0:
            raise ValidationError("segment lengths cannot be negative", expected=">= 0",
                                  actual=min(self.gap_frames))
        for name in ("frames_per_stance", "frames_per_swing"):
            if int(getattr(self, name)) < 1:
                raise ValidationError(f"{name} must be positive", expected=">= 1",
                                      actual=getattr(self, name))

    # -- derived -------------------------------------------------------------------------
    @property
    def n_stances(self) -> int:
        return len(self.stance_frames)

    @property
    def swing_frames(self) -> tuple[int, ...]:
        """Original lengths of the swings between consecutive stances."""
        return self.gap_frames[1:-1]

    @property
    def segment_frames(self) -> tuple[int, ...]:
        """Original lengths of all 2N + 1 segments (lead, stance, swing, ..., stance, tail)."""
        out = []
        for i, s in enumerate(self.stance_frames):
            out += [self.gap_frames[i], s]
        return tuple(out + [self.gap_frames[-1]])

    def segment_grid(self, index: int) -> int:
        return self.frames_per_stance if index % 2 else self.frames_per_swing

    @property
    def original_length(self) -> int:
        return int(sum(self.segment_frames))

    @property
    def encoded_length(self) -> int:
        return encoded_length(self.n_stances, self.frames_per_stance, self.frames_per_swing)

    def stances(self) -> list[tuple[int, int]]:
        """Half-open ``(start, stop)`` sample pairs of the stances in original frames."""
        out, pos = [], 0
        for i, n in enumerate(self.segment_frames):
            if i % 2:
                out.append((pos, pos + n))
            pos += n
        return out

    def encoded_stance_slices(self) -> list[slice]:
        """Where each stance's ``frames_per_stance`` frames are in the encoded sequence."""
        g, s = self.frames_per_swing, self.frames_per_stance
        return [slice(g + i * (s + g), g + i * (s + g) + s) for i in range(self.n_stances)]

    def positions(self, stance: int) -> np.ndarray:
        """Grid positions (within the stance) of stance ``stance``'s originals that own a slot."""
        n = self.stance_frames[stance]
        m = self.frames_per_stance
        return grid_positions(n, m) if n <= m else np.arange(m)

    def with_durations(self, stance_frames: Sequence[int], swing_frames: Sequence[int] | None = None,
                       *, n_stances: int | None = None) -> TempoMap:
        """This map's lead/tail and stance count with other stance/swing durations (cycled).

        Parameters
        ----------
        stance_frames
            Target stance durations (frames), cycled or truncated to ``n_stances``.
        swing_frames
            Target swing durations; cycled; ``None`` keeps this map's swings (cycled).
        n_stances
            Number of stances of the result (default: this map's).
        """
        n = self.n_stances if n_stances is None else int(n_stances)
        st = _cycle(stance_frames, n, "stance_frames")
        sw_src = self.swing_frames if swing_frames is None else tuple(swing_frames)
        sw = _cycle(sw_src, n - 1, "swing_frames") if n > 1 else ()
        return TempoMap(st, (self.gap_frames[0], *sw, self.gap_frames[-1]),
                        self.frames_per_stance, self.frames_per_swing, self.sampling_rate_hz,
                        self.time_start_s)

    # -- persistence ---------------------------------------------------------------------
    def to_dict(self, include_overflow: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": "biofatigue.tempo_map", "version": 1,
            "frames_per_stance": self.frames_per_stance, "frames_per_swing": self.frames_per_swing,
            "sampling_rate_hz": self.sampling_rate_hz, "time_start_s": self.time_start_s,
            "stance_frames": list(self.stance_frames), "gap_frames": list(self.gap_frames),
            "stance_grid_positions": [self.positions(i).tolist() for i in range(self.n_stances)],
        }
        if include_overflow and self.overflow:
            out["source_sha256"] = self.source_sha256
            out["overflow"] = {str(k): v.tolist() for k, v in self.overflow.items()}
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], path: str | None = None) -> TempoMap:
        if d.get("kind") != "biofatigue.tempo_map":
            raise ValidationError("not a tempo map", path=path, expected="kind biofatigue.tempo_map",
                                  actual=d.get("kind"))
        overflow = {int(k): np.asarray(v, dtype=float) for k, v in d.get("overflow", {}).items()}
        return cls(tuple(d["stance_frames"]), tuple(d["gap_frames"]), int(d["frames_per_stance"]),
                   int(d["frames_per_swing"]), d.get("sampling_rate_hz"),
                   float(d.get("time_start_s", 0.0)), overflow, d.get("source_sha256"))

    def save(self, path) -> None:
        """Write as JSON, atomically."""
        write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path) -> TempoMap:
        try:
            with open(path, encoding="utf-8") as fh:
                d = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValidationError(f"cannot read tempo map: {exc}", path=path,
                                  expected="a tempo map JSON from 'tempo encode'") from None
        if not isinstance(d, dict):
            raise ValidationError("not a tempo map", path=path, expected="a JSON object",
                                  actual=type(d).__name__)
        return cls.from_dict(d, path=str(path))


def _cycle(values: Sequence[int], n: int, name: str) -> tuple[int, ...]:
    values = tuple(int(v) for v in values)
    if n <= 0:
        return ()
    if not values:
        raise ValidationError(f"no {name} to apply", expected=f">= 1 value for {n} segments",
                              actual=0)
    return tuple(values[i % len(values)] for i in range(n))


# ------------------------------------------------------------------------------------------
# data helpers
def _as_array(data: pd.DataFrame | np.ndarray, what: str) -> tuple[np.ndarray, list | None]:
    if isinstance(data, pd.DataFrame):
        columns = list(data.columns)
        arr = data.to_numpy(dtype=float, copy=True)
    else:
        columns = None
        arr = np.array(data, dtype=float, copy=True)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValidationError(f"{what} must be (T, C)", expected="2 dimensions", actual=arr.ndim)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValidationError(f"{what} contains NaN/inf", line=int(bad[0]),
                              column=None if columns is None else str(columns[bad[1]]),
                              expected="finite values", actual=arr[bad[0], bad[1]])
    return arr, columns


def _angle_indices(columns: list | None, angle_columns) -> list[int]:
    if angle_columns is not None:
        if columns is None:
            return [int(i) for i in angle_columns]
        return [columns.index(c) if not isinstance(c, int) else c for c in angle_columns]
    if columns is None:
        return []
    return [i for i, c in enumerate(columns) if str(c) in _ROTATIONAL]


class _Interpolant:
    """Values of a (T, C) sequence at fractional sample index; unwraps angle columns.

    The cubic spline is scipy's not-a-knot ``CubicSpline`` over the sample index, computed here
    for the unit-spaced knots this module uses: the same tridiagonal system (``solve_banded``)
    and the same coefficient and evaluation arithmetic, without the steps that multiply or
    divide by the knot spacing 1 (exact), and evaluated only where a value is new (between
    samples), so the values are scipy's to the bit (tested) at a fraction of its cost on a
    whole trial.
    """

    def __init__(self, x: np.ndarray, method: str, angle_idx: list[int]) -> None:
        self.x = x
        self.wrapped = []
        y = x
        if angle_idx:
            # all angle columns in one call: np.unwrap works column by column (same values)
            idx = list(angle_idx)
            u = np.unwrap(x[:, idx], period=_ANGLE_PERIOD_DEG, axis=0)
            self.wrapped = [i for i, changed in zip(idx, np.any(u != x[:, idx], axis=0)) if changed]
            y = x.copy()
            y[:, idx] = u
        self.y = y
        if method not in ("cubic", "linear"):
            raise ValidationError("unknown interpolation method", expected="'cubic' or 'linear'",
                                  actual=method)
        self._slopes = None
        if method == "cubic" and len(x) >= 4:
            self._slopes = _not_a_knot_slopes(y)
        elif len(x) >= 2:
            self._f = interp1d(np.arange(len(x), dtype=float), y, axis=0, assume_sorted=True)
        else:
            self._f = lambda tau: np.repeat(y[:1], len(np.atleast_1d(tau)), axis=0)

    def _cubic(self, tau: np.ndarray) -> np.ndarray:
        """(len(tau), C) spline values at non-integer ``tau`` in (0, T - 1): scipy's ``PPoly``
        arithmetic (``c3 + c2 s + c1 s^2 + c0 s^3`` summed in that order, ``s`` the offset in
        the interval)."""
        i = tau.astype(np.int64)
        s = (tau - i)[:, None]
        y0, d0, d1 = self.y[i], self._slopes[i], self._slopes[i + 1]
        dy = self.y[i + 1] - y0
        t = d0 + d1 - 2 * dy
        s2 = s * s
        return (((0.0 + y0) + d0 * s) + ((dy - d0) - t) * s2) + t * (s2 * s)

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, len(self.x) - 1.0)
        # integer positions: copy the sample itself, not its spline evaluation
        exact = tau == np.round(tau)
        new = ~exact
        if self._slopes is None:
            out = np.asarray(self._f(tau), dtype=float).reshape(len(tau), self.x.shape[1])
        else:
            out = np.empty((len(tau), self.x.shape[1]))
            rows = np.flatnonzero(new)
            # in blocks of ~1 MB a temporary: they stay in cache (elementwise, same values)
            block = max(256, (1 << 17) // max(1, self.x.shape[1]))
            for b in range(0, len(rows), block):
                r = rows[b:b + block]
                out[r] = self._cubic(tau[r])
        if self.wrapped:
            w = self.wrapped
            out[np.ix_(new, w)] = (out[np.ix_(new, w)] + 180.0) % 360.0 - 180.0
        if exact.any():
            out[exact] = self.x[tau[exact].astype(np.int64)]
        return out


def _not_a_knot_slopes(y: np.ndarray) -> np.ndarray:
    """(T, C) first derivatives of scipy's not-a-knot ``CubicSpline`` through ``y`` at the knots
    0, 1, ..., T - 1 (T >= 4): its tridiagonal system with the knot spacing 1."""
    n = len(y)
    slope = np.diff(y, axis=0)
    a = np.zeros((3, n))
    a[1, 1:-1] = 4.0  # 2 (dx[i-1] + dx[i])
    a[0, 2:] = 1.0
    a[-1, :-2] = 1.0
    b = np.empty_like(y)
    b[1:-1] = 3 * (slope[:-1] + slope[1:])
    # not-a-knot ends: (x[2] - x[0]) = 2
    a[1, 0], a[0, 1] = 1.0, 2.0
    b[0] = (5.0 * slope[0] + slope[1]) / 2.0
    a[1, -1], a[-1, -2] = 1.0, 2.0
    b[-1] = (slope[-2] + 5.0 * slope[-1]) / 2.0
    return solve_banded((1, 1), a, b, overwrite_ab=True, overwrite_b=True, check_finite=False)


def _fingerprint(arr: np.ndarray) -> str:
    a = np.ascontiguousarray(arr, dtype=np.float64)
    h = hashlib.sha256(repr(a.shape).encode())
    h.update(a)  # the array's bytes in place (no copy)
    return h.hexdigest()


def _validate_stances(stances, n_total: int) -> list[tuple[int, int]]:
    out = []
    prev = 0
    for i, pair in enumerate(stances):
        try:
            a, b = (int(pair[0]), int(pair[1]))
        except (TypeError, ValueError, IndexError) as exc:
            raise ValidationError("a stance must be a (start, stop) pair of sample indices",
                                  column=f"stances[{i}]", expected="(int, int)", actual=pair) from exc
        if not (0 <= a < b <= n_total):
            raise ValidationError(f"stance {i} is empty or outside the data", column=f"stances[{i}]",
                                  expected=f"0 <= start < stop <= {n_total}", actual=(a, b))
        if a < prev:
            raise ValidationError(f"stance {i} overlaps or precedes the previous one (pass one "
                                  "foot's stances, sorted)", column=f"stances[{i}]",
                                  expected=f"start >= {prev}", actual=a)
        out.append((a, b))
        prev = b
    if not out:
        raise ValidationError("no stances given", expected=">= 1 (start, stop) pair", actual=0)
    return out


def _infer_rate(data) -> float | None:
    if isinstance(data, pd.DataFrame) and len(data) > 1 and pd.api.types.is_numeric_dtype(data.index):
        dt = np.diff(np.asarray(data.index, dtype=float))
        # uniform within 1 % of a step: files print times to a few decimals (OpenSim's IK
        # writes 1/128 s steps as 0.00781 / 0.00782), which is not a change of rate
        if np.all(dt > 0) and np.ptp(dt) <= 0.01 * np.median(dt):
            return float(len(dt) / (data.index[-1] - data.index[0]))  # the mean step
    return None


# ------------------------------------------------------------------------------------------
def encode(data: pd.DataFrame | np.ndarray, stances: Sequence[tuple[int, int]],
           frames_per_stance: int = DEFAULTS.frames_per_stance, *,
           frames_per_swing: int = DEFAULTS.frames_per_swing, method: str = DEFAULTS.method,
           angle_columns: Sequence | None = None):
    """Map every stance to ``frames_per_stance`` frames keeping every original frame.

    Parameters
    ----------
    data
        ``(T, C)`` array or DataFrame (time first). DataFrame columns are kept.
    stances
        Half-open ``(start, stop)`` sample pairs, sorted, not overlapping (one foot's stances,
        e.g. ``[IC, FO)`` of a ``strides.csv``).
    frames_per_stance
        Grid size of each stance (300).
    frames_per_swing
        Grid size of each non-stance segment (lead, swings, tail).
    method
        ``"cubic"`` or ``"linear"`` (see the module docstring).
    angle_columns
        Columns (names or indices) to unwrap before interpolation; default: columns named like a
        rotational model coordinate.

    Returns
    -------
    encoded : same type as ``data``
        ``(encoded_length(N), C)``; a DataFrame gets a ``frame`` RangeIndex.
    tempo_map : TempoMap
        Original segment lengths (and overflow frames of segments longer than their grid).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(size=(400, 2))
    >>> stances = [(10, 86), (120, 150), (180, 241), (270, 295), (310, 381), (385, 400)]
    >>> enc, tm = encode(x, stances)
    >>> [enc[s].shape[0] for s in tm.encoded_stance_slices()]
    [300, 300, 300, 300, 300, 300]
    """
    x, columns = _as_array(data, "data")
    st = _validate_stances(stances, len(x))
    m_st, m_sw = int(frames_per_stance), int(frames_per_swing)
    if m_st < 1 or m_sw < 1:
        raise ValidationError("grid sizes must be positive", expected=">= 1",
                              actual=(m_st, m_sw))
    gaps = [st[0][0]] + [st[i + 1][0] - st[i][1] for i in range(len(st) - 1)] + [len(x) - st[-1][1]]
    rate = _infer_rate(data)
    t0 = float(data.index[0]) if rate else 0.0
    tm = TempoMap(tuple(b - a for a, b in st), tuple(gaps), m_st, m_sw, rate, t0)
    f = _Interpolant(x, method, _angle_indices(columns, angle_columns))

    taus, overflow_idx = [], {}
    start = 0
    for seg, n in enumerate(tm.segment_frames):
        m = tm.segment_grid(seg)
        if n == 0:
            taus.append(np.full(m, float(start)))
        else:
            grid, orig = _knots(n, m)
            taus.append(start + np.interp(np.arange(m, dtype=float), grid, orig))
            if n > m:
                kept = np.zeros(n, dtype=bool)
                kept[grid_positions(n, m)] = True
                overflow_idx[seg] = start + np.flatnonzero(~kept)
        start += n
    tau = np.concatenate(taus)
    encoded = f(tau)
    overflow = {seg: x[idx].copy() for seg, idx in overflow_idx.items()}
    if overflow:
        tm = replace(tm, overflow=overflow, source_sha256=_fingerprint(encoded))
    if columns is not None:
        out = pd.DataFrame(encoded, columns=data.columns)
        out.index.name = "frame"
        return out, tm
    return encoded, tm


def encode_stance_sets(data: pd.DataFrame | np.ndarray, stance_sets: Sequence[Sequence[tuple[int, int]]],
                       frames_per_stance: int = DEFAULTS.frames_per_stance, *, method: str = DEFAULTS.method,
                       angle_columns: Sequence | None = None) -> list[np.ndarray]:
    """The stances of :func:`encode` alone: for each set of stances, ``(N, frames_per_stance, C)``.

    The values are those of ``encode(data, stances)`` at its stance slices (the same spline
    through the whole sequence, evaluated only where a stance's grid needs it); several sets
    (both feet of one trial) share that spline.

    Parameters
    ----------
    data
        ``(T, C)`` array or DataFrame (time first).
    stance_sets
        Lists of half-open ``(start, stop)`` sample pairs, each sorted and not overlapping.
    frames_per_stance, method, angle_columns
        As in :func:`encode`.

    Returns
    -------
    list of numpy.ndarray
        One ``(len(stances), frames_per_stance, C)`` array per set.
    """
    x, columns = _as_array(data, "data")
    m = int(frames_per_stance)
    if m < 1:
        raise ValidationError("grid sizes must be positive", expected=">= 1", actual=m)
    sets = [_validate_stances(stances, len(x)) for stances in stance_sets]
    f = _Interpolant(x, method, _angle_indices(columns, angle_columns))
    grid = np.arange(m, dtype=float)
    out = []
    for st in sets:
        tau = np.concatenate([a + np.interp(grid, *_knots(b - a, m)) for a, b in st])
        out.append(f(tau).reshape(len(st), m, x.shape[1]))
    return out


def decode(encoded: pd.DataFrame | np.ndarray, tempo_map: TempoMap, *,
           method: str = DEFAULTS.method, angle_columns: Sequence | None = None):
    """Frames of an encoded sequence at the durations of ``tempo_map`` (frame extraction).

    Parameters
    ----------
    encoded
        ``(encoded_length(N), C)`` array or DataFrame from :func:`encode` (or any sequence in the
        normalised domain with that layout, e.g. a network's output).
    tempo_map
        The map returned by :func:`encode` (exact round trip) or another recording's / a
        :class:`~biofatigue.tempo.TempoProfile`'s map (tempo transfer; durations cycled or
        truncated to the encoded number of stances, see the module docstring).
    method, angle_columns
        Interpolation for frames that fall between grid positions (only segments longer than
        their grid); as in :func:`encode`.

    Returns
    -------
    same type as ``encoded``
        The decoded frames; a DataFrame gets a ``time`` index when the map knows its sampling rate.
    """
    y, columns = _as_array(encoded, "encoded")
    m_st, m_sw = tempo_map.frames_per_stance, tempo_map.frames_per_swing
    rest = len(y) - m_sw
    if rest < 0 or rest % (m_st + m_sw) or rest // (m_st + m_sw) < 1:
        raise ValidationError("encoded length does not fit the tempo map's grid sizes",
                              expected=f"(N + 1) * {m_sw} + N * {m_st} frames", actual=len(y))
    n_enc = rest // (m_st + m_sw)
    own = tempo_map.n_stances == n_enc
    if own:
        target = tempo_map
    else:
        target = TempoMap(
            _cycle(tempo_map.stance_frames, n_enc, "stance_frames"),
            (tempo_map.gap_frames[0],
             *(_cycle(tempo_map.swing_frames, n_enc - 1, "swing_frames") if n_enc > 1 else ()),
             tempo_map.gap_frames[-1]),
            m_st, m_sw, tempo_map.sampling_rate_hz, tempo_map.time_start_s)
    use_overflow = bool(own and tempo_map.overflow and tempo_map.source_sha256 == _fingerprint(y))

    coords, offset = [], 0
    for seg, n in enumerate(target.segment_frames):
        m = target.segment_grid(seg)
        if n > 0:
            if n <= m:
                coords.append(offset + grid_positions(n, m).astype(float))
            else:
                grid, orig = _knots(n, m)
                coords.append(offset + np.interp(np.arange(n, dtype=float), orig, grid))
        offset += m
    coord = np.concatenate(coords) if coords else np.zeros(0)
    if np.all(coord == np.round(coord)):
        out = y[coord.astype(np.int64)]
    else:
        out = _Interpolant(y, method, _angle_indices(columns, angle_columns))(coord)
    if use_overflow:
        start = 0
        for seg, n in enumerate(target.segment_frames):
            if seg in tempo_map.overflow:
                m = target.segment_grid(seg)
                kept = np.zeros(n, dtype=bool)
                kept[grid_positions(n, m)] = True
                out[start + np.flatnonzero(~kept)] = tempo_map.overflow[seg]
            start += n
    if columns is not None:
        df = pd.DataFrame(out, columns=encoded.columns)
        if target.sampling_rate_hz:
            df.index = pd.Index(target.time_start_s + np.arange(len(df)) / target.sampling_rate_hz,
                                name="time")
        else:
            df.index.name = "frame"
        return df
    return out
