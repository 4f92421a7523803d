"""The normative gait cycle: Fourier series per coordinate (``data/normative_gait.json``)."""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_DATA = Path(__file__).with_name("data") / "normative_gait.json"


@dataclass(frozen=True)
class NormativeGait:
    """Fourier coefficients of one normative gait cycle (degrees).

    Leg coordinates are functions of their own leg's phase (0 = initial contact); pelvis and
    lumbar coordinates of the right leg's phase.
    """

    stride_time_s: float
    foot_off_phase: float
    left_ic_phase: float
    a0: dict[str, float]
    a: dict[str, np.ndarray]
    b: dict[str, np.ndarray]
    source: str

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(self.a0)

    def evaluate(self, name: str, phase, derivative: int = 0) -> np.ndarray:
        """Value (degrees) of coordinate ``name`` at gait ``phase`` (cycles), without its mean.

        ``derivative`` = 1 gives d/dphase (deg per cycle).
        """
        phase = np.asarray(phase, dtype=float)
        k = np.arange(1, self.a[name].size + 1)
        arg = 2 * np.pi * phase[..., None] * k
        if derivative == 0:
            return np.cos(arg) @ self.a[name] + np.sin(arg) @ self.b[name]
        w = 2 * np.pi * k
        return (-np.sin(arg) * w) @ self.a[name] + (np.cos(arg) * w) @ self.b[name]

    def mean(self, name: str) -> float:
        return self.a0[name]


@functools.lru_cache(maxsize=2)
def load_normative_gait(path: str | None = None) -> NormativeGait:
    """Read the shipped normative gait cycle (or ``path``)."""
    data = json.loads(Path(path or _DATA).read_text(encoding="utf-8"))
    curves = data["curves"]
    return NormativeGait(
        stride_time_s=float(data["stride_time_s"]),
        foot_off_phase=float(data["foot_off_phase"]),
        left_ic_phase=float(data["left_ic_phase"]),
        a0={k: float(v["a0"]) for k, v in curves.items()},
        a={k: np.asarray(v["a"], dtype=float) for k, v in curves.items()},
        b={k: np.asarray(v["b"], dtype=float) for k, v in curves.items()},
        source=data["source"],
    )
