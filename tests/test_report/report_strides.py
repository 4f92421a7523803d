"""A stride table at 128 Hz for the report tests (two subjects, two conditions)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def strides() -> pd.DataFrame:
    rng = np.random.default_rng(5)
    parts = []
    for sub in ("s1", "s2"):
        for cond, st in (("control", 1.05), ("fatigue", 1.1)):
            for foot in ("left", "right"):
                n = 20
                stride = np.round((st + rng.normal(0, 0.01, n)) * 128) / 128
                ic = 1.0 + np.r_[0, np.cumsum(stride)[:-1]]
                stance = np.round(0.61 * stride * 128) / 128
                parts.append(pd.DataFrame({
                    "subject": sub, "visit": "st", "condition": cond, "foot": foot,
                    "stride_index": np.arange(n), "timestamps": ic,
                    "stride_lengths": 1.3 + rng.normal(0, 0.02, n), "clearances_min": 0.02,
                    "clearances_max": 0.11 + rng.normal(0, 0.003, n), "stride_times": stride,
                    "swing_times": stride - stance, "stance_times": stance, "stance_ratios": stance / stride,
                    "fo_times": ic + stance, "ic_times": ic, "fo_samples": np.rint((ic + stance) * 128).astype(int),
                    "ic_samples": np.rint(ic * 128).astype(int), "is_outlier": False, "turning_step": False}))
    return pd.concat(parts, ignore_index=True)
