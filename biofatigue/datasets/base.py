"""Base class of the orientation stage: something that turns a sensor recording into quaternions."""

from __future__ import annotations

from typing import Any

import numpy as np

from biofatigue.core.stage import Stage


class OrientationEstimator(Stage):
    """One sensor's orientation over time.

    Subclasses follow the stage protocol (:mod:`biofatigue.core.stage`): configured in the
    constructor, they compute in :meth:`run`, which returns ``self`` with

    - ``orientations_``: (T, 4) w-first unit quaternions, sensor frame to a z-up Earth frame
      (heading arbitrary), one per sample of the recording;
    - ``provenance_``: dict saying where the orientation came from (``source`` = ``'raw'`` for the
      device's own estimate, ``'ahrs'`` for a gyroscope+accelerometer filter) and how.
    """

    orientations_: np.ndarray
    provenance_: dict[str, Any]

    def run(self, recording) -> OrientationEstimator:  # pragma: no cover - interface
        raise NotImplementedError
