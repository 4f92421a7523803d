"""Base class of the inverse-dynamics stage kind."""

from __future__ import annotations

from typing import Any

import pandas as pd

from biofatigue.core.stage import Stage


class BaseInverseDynamics(Stage):
    """Joint moments and residual forces from a motion.

    Subclasses follow the stage protocol (:mod:`biofatigue.core.stage`): configured in
    ``__init__`` (parameters only stored there), they compute in :meth:`run`, which returns
    ``self``; results are attributes ending in ``_``:

    ``forces_``
        Time-indexed DataFrame, one column per model coordinate named as OpenSim's ID tool
        names them (``<coordinate>_moment`` in N m, ``<coordinate>_force`` in N).
    ``header_``
        Free text for the output file's header (what was assumed, e.g. no external loads).
    ``metadata_``
        ``key=value`` entries for the output file's header.
    """

    forces_: pd.DataFrame
    header_: str
    metadata_: dict[str, str]

    def run(self, motion: Any, model: Any = None) -> BaseInverseDynamics:  # pragma: no cover - interface
        """Compute ``forces_`` of ``motion`` with ``model`` (the model is data, as the motion is)."""
        raise NotImplementedError
