"""Base class of the gait-event detectors (one stage kind, alternative algorithms)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from biofatigue.core.stage import Stage
from biofatigue.core.strides import FEET, STRIDE_TABLE_COLUMNS  # noqa: F401  (re-exported)


class BaseEventDetector(Stage):
    """Gait-event detector (the stage protocol of :mod:`biofatigue.core.stage`): ``run(...)`` returns ``self``.

    Results (set by ``run``; one foot per call)
    -------------------------------------------
    foot_
        ``"left"`` or ``"right"``.
    sampling_rate_hz_
        Sampling rate of the input.
    time_s_
        (T,) sample times of the input.
    ic_samples_, fo_samples_
        Initial contacts and foot-offs (sample indices into the input, int arrays, ascending).
    contact_
        (T,) bool: True in stance (from each IC to the following FO).
    trajectory_
        DataFrame indexed like the input: ``pos_x_m, pos_y_m`` (horizontal), ``pos_z_m`` (up),
        ``heading_rad`` of the tracked foot point (see the detector for which point).
    strides_
        One row per stride (IC to the next IC of the same foot) with ``STRIDE_TABLE_COLUMNS``
        (see :func:`biofatigue.events.stride_table` for the definitions).
    """

    foot_: str
    sampling_rate_hz_: float
    time_s_: np.ndarray
    ic_samples_: np.ndarray
    fo_samples_: np.ndarray
    contact_: np.ndarray
    trajectory_: pd.DataFrame
    strides_: pd.DataFrame

    def run(self, *args, **kwargs) -> BaseEventDetector:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def events_(self) -> pd.DataFrame:
        """All events in time order: ``foot, event ('IC'/'FO'), sample, time_s``."""
        rows = [("IC", int(s)) for s in self.ic_samples_] + [("FO", int(s)) for s in self.fo_samples_]
        rows.sort(key=lambda r: r[1])
        return pd.DataFrame({
            "foot": self.foot_,
            "event": [r[0] for r in rows],
            "sample": np.array([r[1] for r in rows], dtype=int),
            "time_s": np.array([self.time_s_[r[1]] for r in rows], dtype=float),
        })
