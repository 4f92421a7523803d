"""The per-stride table (DUO-GAIT's ``*_core_params.csv`` columns) and its CSV output.

Definitions (times in s, lengths in m; ``k`` indexes the initial contacts of one foot):

- a stride runs from IC[k] to IC[k+1] of the same foot; ``timestamps`` = ``ic_times`` = time of IC[k],
  ``ic_samples`` its (nearest) sample; ``fo_times``/``fo_samples`` the foot-off inside the stride
  (both the IMU and the kinematic detector give event times between samples);
- ``stride_times`` = t(IC[k+1]) - t(IC[k]); ``stance_times`` = t(FO) - t(IC[k]);
  ``swing_times`` = t(IC[k+1]) - t(FO); ``stance_ratios`` = stance / stride;
- ``stride_lengths`` = horizontal distance between the tracked foot point at IC[k] and at IC[k+1];
- clearances: height of the tracked point during the swing (FO to IC[k+1]) above its stance level
  (the straight line between its median height in the stance before and in the stance after);
  ``clearances_max`` = the highest point of the swing; ``clearances_min`` = the lowest point
  after the first local maximum of the swing and before the height's final descent to the next
  contact (the minimum between the swing's first and last local maxima, "minimum foot
  clearance"); NaN when the swing height has a single maximum;
- ``turning_step``: |heading(stance after IC[k+1]) - heading(stance after IC[k])| exceeds the
  detector's turning threshold (heading of the foot, or of the sacrum where given);
- ``is_outlier``: :func:`biofatigue.core.strides.flag_outliers` (turns and their neighbours, NaNs
  in the time/length/max-clearance columns, stride length < 0.2 m, stride time > 2 s, stance
  ratio < 0.5, |z| > 3);
- the tracked point is the sensor for the IMU detector; for the kinematic detector the heel point
  (calcaneus origin) horizontally and the lower of the heel and toe points vertically;
- the in-memory table also has ``next_ic_samples`` (the stride's closing IC), which the CSV
  leaves out.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from biofatigue.core.strides import STRIDE_TABLE_COLUMNS, flag_outliers
from biofatigue.errors import ValidationError

_PEAK_PROMINENCE_M = 0.002


def _clearances(height_m: np.ndarray) -> tuple[float, float]:
    """(min, max) clearance of one swing's relative height curve (see module docstring)."""
    if len(height_m) < 3 or not np.all(np.isfinite(height_m)):
        return float("nan"), float("nan")
    c_max = float(np.max(height_m))
    peaks, _ = find_peaks(height_m, prominence=_PEAK_PROMINENCE_M)
    if len(peaks) < 2:
        return float("nan"), c_max
    seg = height_m[peaks[0]:peaks[-1] + 1]
    return float(np.min(seg)), c_max


def stride_table(foot: str, time_s: np.ndarray, ic_samples: np.ndarray, fo_samples: np.ndarray,
                 position_m: np.ndarray, heading_rad: np.ndarray, contact: np.ndarray,
                 turning_threshold_rad: float, max_stride_time_s: float, *,
                 event_times_s: tuple[np.ndarray, np.ndarray] | None = None) -> pd.DataFrame:
    """Build the stride table of one foot from its events and tracked-point trajectory.

    Parameters
    ----------
    foot
        ``"left"`` or ``"right"``.
    time_s
        (T,) sample times.
    ic_samples, fo_samples
        Ascending event samples; each stride uses the first FO strictly between its two ICs.
    position_m
        (T, 3) tracked point, world frame with z up (x, y horizontal).
    heading_rad
        (T,) heading used for turn detection (unwrapped).
    contact
        (T,) bool stance mask (used for the stance height level and stance heading).
    turning_threshold_rad
        Heading change per stride above which the stride is a turning step.
    max_stride_time_s
        Longer IC-to-IC intervals are pauses, not strides (left out).
    event_times_s
        Optional ``(ic_times, fo_times)`` aligned with ``ic_samples``/``fo_samples``: the events'
        times between samples (a detector that locates them more finely than the sampling); the
        time columns use them, the sample columns stay the nearest samples. None: the samples'
        times.
    """
    ic = np.asarray(ic_samples, dtype=int)
    fo = np.asarray(fo_samples, dtype=int)
    if event_times_s is None:
        ic_t, fo_t = time_s[ic], time_s[fo]
    else:
        ic_t, fo_t = (np.asarray(x, dtype=float) for x in event_times_s)
        if ic_t.shape != ic.shape or fo_t.shape != fo.shape:
            raise ValidationError("event times do not match the events",
                                  expected=f"{ic.shape}, {fo.shape}",
                                  actual=f"{ic_t.shape}, {fo_t.shape}")
    rows = []
    for k in range(len(ic) - 1):
        a, b = ic[k], ic[k + 1]
        j = np.flatnonzero((fo > a) & (fo < b))
        if len(j) == 0 or ic_t[k + 1] - ic_t[k] > max_stride_time_s:
            continue
        f = int(fo[j[0]])
        t_ic, t_fo, t_next = ic_t[k], fo_t[j[0]], ic_t[k + 1]
        # stance level of the tracked point in the stance before (a..f) and after (b..next FO)
        next_fo = fo[fo > b]
        stop_after = int(next_fo[0]) if len(next_fo) else len(time_s)
        before = np.arange(a, f)[contact[a:f]]
        after = np.arange(b, stop_after)[contact[b:stop_after]]
        before = before if len(before) else np.arange(a, f)
        after = after if len(after) else np.array([b])
        z0, z1 = np.median(position_m[before, 2]), np.median(position_m[after, 2])
        t0, t1 = time_s[before].mean(), time_s[after].mean()
        seg = np.arange(f, b + 1)
        level = z0 + (z1 - z0) * (time_s[seg] - t0) / max(t1 - t0, 1e-9)
        c_min, c_max = _clearances(position_m[seg, 2] - level)
        d = position_m[b, :2] - position_m[a, :2]
        turn = abs(float(np.median(heading_rad[after]) - np.median(heading_rad[before])))
        stride_t = t_next - t_ic
        stance_t = t_fo - t_ic
        rows.append({
            "foot": foot, "stride_index": len(rows), "timestamps": t_ic,
            "stride_lengths": float(np.hypot(d[0], d[1])),
            "clearances_min": c_min, "clearances_max": c_max,
            "stride_times": stride_t, "swing_times": t_next - t_fo,
            "stance_times": stance_t, "stance_ratios": stance_t / stride_t,
            "fo_times": t_fo, "ic_times": t_ic, "fo_samples": f, "ic_samples": int(a),
            "is_outlier": False, "turning_step": bool(turn > turning_threshold_rad),
            "next_ic_samples": int(b),
        })
    table = pd.DataFrame(rows, columns=list(STRIDE_TABLE_COLUMNS) + ["next_ic_samples"])
    table = table.astype({"stride_index": int, "fo_samples": int, "ic_samples": int,
                          "is_outlier": bool, "turning_step": bool, "next_ic_samples": int})
    return flag_outliers(table)
