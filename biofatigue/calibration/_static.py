"""Static (standing still) window at the start of a recording."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from biofatigue.errors import ValidationError

_HOW = "give one with --calibration-window T0:T1 (seconds, standing still in the model's default pose)"


def detect_static_window(time_s: np.ndarray, angular_rate_rad_s: np.ndarray, *,
                         threshold_rad_s: float, min_duration_s: float, max_duration_s: float,
                         search_s: float, smoothing_s: float, margin_s: float) -> tuple[float, float]:
    """First still window: every sensor's smoothed angular rate below ``threshold_rad_s``.

    Parameters
    ----------
    time_s
        (T,) sample times.
    angular_rate_rad_s
        (T, S, 3) angular rates (gyroscope, or differentiated orientations).

    Returns
    -------
    (t0, t1)
        The window in s: the first still run that starts within ``search_s`` of the start and
        lasts ``min_duration_s`` or more, shortened by ``margin_s`` at its end (the start of
        motion) and limited to ``max_duration_s``.

    Raises
    ------
    ValidationError
        No such window; the message says how to give one.
    """
    time_s = np.asarray(time_s, dtype=float)
    if len(time_s) < 2:
        raise ValidationError("too few samples to find a static window", expected=">= 2", actual=len(time_s))
    fs = 1.0 / float(np.median(np.diff(time_s)))
    w = np.asarray(angular_rate_rad_s, dtype=float)
    k = max(1, int(round(smoothing_s * fs)))
    finite = np.isfinite(w).all(axis=-1)
    # smooth the rate vector, then take its size: the size of a noisy vector never averages to
    # zero (rates differentiated from orientations carry ~fs x their angle noise), its mean does
    w_smooth = uniform_filter1d(np.where(finite[..., None], w, 0.0), k, axis=0, mode="nearest")
    touched = uniform_filter1d((~finite).astype(float), k, axis=0, mode="nearest") > 0
    smooth = np.where(touched, np.inf, np.linalg.norm(w_smooth, axis=-1)).max(axis=1)
    still = smooth < threshold_rad_s
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        if time_s[a] - time_s[0] > search_s:
            break
        t0, t1 = time_s[a], time_s[b - 1] - margin_s
        if t1 - t0 >= min_duration_s:
            return float(t0), float(min(t1, t0 + max_duration_s))
    raise ValidationError(
        f"no static window found in the first {search_s:g} s (all sensors' angular rate below "
        f"{threshold_rad_s:g} rad/s for {min_duration_s:g} s); {_HOW}",
        column="calibration_window", expected=f"a still period of >= {min_duration_s:g} s",
        actual=f"lowest angular rate {float(np.min(smooth)):.3g} rad/s")


def check_window(time_s: np.ndarray, window_s: tuple[float, float], min_samples: int = 2) -> tuple[float, float]:
    """Validate a user-given calibration window against the data's time range; clip an overlap.

    A window that overlaps the data but reaches beyond it (e.g. ``0:0.8`` on a Physilog export
    whose first sample is at 1/128 s) is clipped to ``[time_s[0], time_s[-1]]``; the caller
    reports the clipped window (compare it with ``window_s``).

    Parameters
    ----------
    time_s
        (T,) increasing sample times of the data (s).
    window_s
        ``(t0, t1)``, the calibration window (s).
    min_samples
        Fewest samples the (clipped) window must hold.

    Returns
    -------
    t0, t1
        The window's bounds as floats (s), clipped to the data.

    Raises
    ------
    ValidationError
        ``t1 <= t0``, a window that does not overlap ``[time_s[0], time_s[-1]]``, or fewer than
        ``min_samples`` samples in it.
    """
    t0, t1 = (float(window_s[0]), float(window_s[1]))
    lo, hi = float(time_s[0]), float(time_s[-1])
    if not (t1 > t0):
        raise ValidationError("calibration window must have T1 > T0", column="calibration_window",
                              expected="T0:T1 with T1 > T0", actual=f"{t0:g}:{t1:g}")
    if t1 < lo - 1e-9 or t0 > hi + 1e-9:
        raise ValidationError("calibration window is outside the data", column="calibration_window",
                              expected=f"a window overlapping [{lo:g}, {hi:g}] s", actual=f"{t0:g}:{t1:g}")
    t0, t1 = max(t0, lo), min(t1, hi)
    n = int(np.count_nonzero((time_s >= t0) & (time_s <= t1)))
    if n < min_samples:
        raise ValidationError("calibration window holds too few samples", column="calibration_window",
                              expected=f">= {min_samples} samples in {t0:g}:{t1:g} s (clipped to the data "
                                       f"[{lo:g}, {hi:g}] s)", actual=n)
    return t0, t1
