"""The stage protocol: how every biofatigue stage is written (and how a new one is).

A stage is one step of the house's middle floor (orientation, calibration, IK, events, ID, gait
parameters). Each is a class that follows the protocol of gaitmap/tpcp:

1. **Configure in the constructor.** ``__init__`` takes the stage's configuration (its
   ``*Config`` dataclass, which a pipeline TOML section fills through
   :func:`biofatigue.core.config.build_params`) and only stores it; it reads no data and does no
   work, so a configured stage can be built, printed and reused.
2. **One action method, ``run(...)``.** It takes the data (recordings, tables, the OpenSim model
   the data belongs to), does the work and returns ``self``, so
   ``Stage(config).run(data).result_`` reads as one line.
3. **Results in attributes ending in ``_``** (``strides_``, ``forces_``, ``model_``), set by
   ``run`` only; writing them to files is a separate method (``write``) or function.
4. **Stateless transformations are plain functions** (``biofatigue.core``, ``smooth_derivatives``,
   ``flag_outliers``): no class where there is nothing to configure.

Each stage kind has a base class (``BaseEventDetector``, ``BaseInverseDynamics``,
``OrientationEstimator``) that documents its results; they and the stages without alternatives
derive from :class:`Stage`. A new stage is written against that base: subclass it, take the
config in ``__init__``, implement ``run``.

``run`` is a stage's only public action method: there are no other names for it
(``tests/test_architecture.py`` checks that no stage defines ``calibrate``, ``detect``,
``compute``, ``calculate`` or ``estimate``). Data a stage works on, the OpenSim model included, is
an argument of ``run``, not of the constructor.
"""

from __future__ import annotations

from typing import Any


class Stage:
    """Base of every stage: configured in the constructor, ``run(...)`` returns ``self``.

    See the module documentation for the protocol.
    """

    def run(self, *args: Any, **kwargs: Any) -> Stage:  # pragma: no cover - interface
        """Do the stage's work on the data given; set the ``*_`` results; return ``self``."""
        raise NotImplementedError
