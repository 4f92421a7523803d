"""Gait parameters aggregated per subject and condition (DUO-GAIT's ``aggregate_params``).

Per stride: ``cadence`` = 120 / stride_time (steps/min: two steps per stride) and ``speed`` =
stride_length / stride_time (m/s). Per group (the ``group_by`` columns present in the table, e.g.
subject and condition), over the strides that are not outliers, both feet pooled:

- ``<param>_avg`` = mean;
- ``<param>_CV`` = std / mean (population std, ddof 0; a ratio, not %);
- ``<param>_SI`` = |mean_R - mean_L| / (0.5 (mean_L + mean_R)) from the per-foot means (NaN
  unless both feet have strides);

for every parameter of :data:`biofatigue.consts.AGGREGATED_PARAMETERS`. ``n_strides``,
``n_strides_left``/``n_strides_right``, ``n_outliers`` and ``n_turning_steps`` count strides.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from biofatigue.consts import AGGREGATED_PARAMETERS
from biofatigue.core.stage import Stage
from biofatigue.errors import ValidationError
from biofatigue.core.strides import OutlierConfig, flag_outliers


def add_derived(strides: pd.DataFrame) -> pd.DataFrame:
    """Copy of a stride table with ``cadence`` (steps/min) and ``speed`` (m/s) per stride.

    Parameters
    ----------
    strides
        Stride table with ``stride_times`` (s) and ``stride_lengths`` (m).

    Returns
    -------
    DataFrame
        The copy, with the ``cadence`` and ``speed`` columns added.
    """
    t = strides.copy()
    t["cadence"] = 120.0 / t["stride_times"]
    t["speed"] = t["stride_lengths"] / t["stride_times"]
    return t


def _cv(v: np.ndarray) -> float:
    if len(v) == 0:
        return float("nan")
    m = v.mean()
    return float(v.std(ddof=0) / m) if m != 0 else float("nan")


def aggregate_group(strides: pd.DataFrame) -> dict[str, float]:
    """Aggregates of one group's strides (outliers already removed), see module docstring.

    Parameters
    ----------
    strides
        The group's strides: the ``AGGREGATED_PARAMETERS`` columns and, optionally, ``foot``
        (``left``/``right``).

    Returns
    -------
    dict
        ``<p>_avg``, ``<p>_CV`` and ``<p>_SI`` for every parameter ``p`` (NaN where not computable).
    """
    row: dict[str, float] = {}
    feet = strides["foot"] if "foot" in strides.columns else pd.Series("both", index=strides.index)
    for p in AGGREGATED_PARAMETERS:
        v = strides[p].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        row[f"{p}_avg"] = float(v.mean()) if len(v) else float("nan")
        row[f"{p}_CV"] = _cv(v)
        means = {}
        for side in ("left", "right"):
            s = strides.loc[feet == side, p].to_numpy(dtype=float)
            s = s[np.isfinite(s)]
            means[side] = float(s.mean()) if len(s) else float("nan")
        den = 0.5 * (means["left"] + means["right"])
        row[f"{p}_SI"] = (abs(means["right"] - means["left"]) / den
                          if np.isfinite(den) and den != 0 else float("nan"))
    return row


@dataclass(frozen=True)
class GaitParametersConfig:
    """Settings of :class:`GaitParameters`.

    Attributes
    ----------
    group_by
        Columns that identify a group, used where present (others ignored).
    outliers
        Outlier rules.
    reflag_outliers
        Recompute ``is_outlier`` (True) or trust the table's column (False).
    """

    group_by: tuple[str, ...] = ("subject", "visit", "condition")
    outliers: OutlierConfig = field(default_factory=OutlierConfig)
    reflag_outliers: bool = True


class GaitParameters(Stage):
    """Aggregate a stride table per subject and condition.

    ``run(strides)`` sets ``per_stride_`` (input + ``cadence``, ``speed``, ``is_outlier``)
    and ``aggregates_`` (one row per group: group columns, counts, ``<param>_avg/_CV/_SI``).
    """

    def __init__(self, config: GaitParametersConfig | None = None) -> None:
        self.config = config or GaitParametersConfig()


    def run(self, strides: pd.DataFrame) -> GaitParameters:
        """Aggregate ``strides`` (the events stage's table, several groups allowed)."""
        need = ("stride_lengths", "stride_times", "stance_ratios", "turning_step")
        missing = [c for c in need if c not in strides.columns]
        if missing:
            raise ValidationError("stride table lacks columns", column=missing[0],
                                  expected=list(need), actual=list(strides.columns))
        t = flag_outliers(strides, self.config.outliers) if self.config.reflag_outliers else strides.copy()
        t = add_derived(t)
        keys = [c for c in self.config.group_by if c in t.columns]
        rows = []
        groups = t.groupby(keys, sort=True) if keys else [((), t)]
        for key, g in groups:
            key = key if isinstance(key, tuple) else (key,)
            good = g[~g["is_outlier"].astype(bool)]
            row = dict(zip(keys, key))
            row["n_strides"] = int(len(good))
            for side in ("left", "right"):
                row[f"n_strides_{side}"] = int((good["foot"] == side).sum()) if "foot" in good else 0
            row["n_outliers"] = int(g["is_outlier"].astype(bool).sum())
            row["n_turning_steps"] = int(g["turning_step"].astype(bool).sum())
            row.update(aggregate_group(good))
            rows.append(row)
        self.per_stride_ = t
        self.aggregates_ = pd.DataFrame(rows)
        return self
