"""What a pipeline step gets and gives: the trial context, the outcome, the registry entry.

Apart from the step registry (``_steps.py``) so that a step written in its own module (the IK
step) imports these without importing the registry that lists it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biofatigue.consts import SENSOR_OPENSENSE_LABEL
from biofatigue.datasets import read_sensor_file
from biofatigue.pipeline._trials import Trial


@dataclass
class TrialContext:
    """What a step knows about the trial it runs on."""

    trial: Trial
    out_dir: Path
    height_cm: float | None = None
    mass_kg: float | None = None
    base_model: str | None = None
    progress: Callable[[str, int], None] = lambda stage, frames: None

    def path(self, name: str) -> Path:
        return self.out_dir / name


@dataclass
class StepOutcome:
    """What a step did: frames processed, counts for the summary, notes, warnings.

    ``warnings`` make the trial incomplete (e.g. a foot sensor missing: one foot only);
    ``notes`` are informative only.
    """

    frames: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Step:
    """A registry entry: ``stage`` slot, parameter class, prerequisite stages, files."""

    name: str
    stage: str
    params: type
    needs: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: Callable[[TrialContext, Any], dict[str, Path]]
    run: Callable[[TrialContext, Any], StepOutcome]
    context: Callable[[TrialContext], dict[str, Any]] = lambda ctx: {}
    summary: str = ""


def label_to_code() -> dict[str, str]:
    return {label: code for code, label in SENSOR_OPENSENSE_LABEL.items()}


def fused_labels(table) -> list[str]:
    """Labels of an orientation table whose orientations were fused from gyroscope and
    accelerometer (``orientation_source_<label>`` in its metadata) rather than read as the
    device's own quaternions; a table without that metadata (an OpenSense file) has none."""
    return [lab for lab in table.labels
            if table.metadata.get(f"orientation_source_{lab}", "raw") != "raw"]


def sensor_signals(ctx: TrialContext, labels: list[str], time_s, trial: Trial | None = None):
    """(T, S, 3) gyroscope and accelerometer of the labelled sensors at the orientation table's
    times ``time_s`` (the sensors may start or stop a few samples apart: the table covers their
    common span), or (None, None) when a sensor is missing or does not cover those times.
    ``trial``: another segment's files (default the context's trial)."""
    trial = trial or ctx.trial
    codes = label_to_code()
    if not all(lab in codes and codes[lab] in trial.sensors for lab in labels):
        return None, None
    time_s = np.asarray(time_s, dtype=float)
    gyr, acc = [], []
    for lab in labels:
        rec = read_sensor_file(trial.sensor_file(codes[lab]), codes[lab])
        t = rec.time_s
        rows = np.clip(np.searchsorted(t, time_s - 0.25 / rec.sampling_rate_hz), 0, len(t) - 1)
        if np.max(np.abs(t[rows] - time_s)) > 0.25 / rec.sampling_rate_hz:
            return None, None
        gyr.append(rec.gyr_rad_s[rows])
        acc.append(rec.acc_m_s2[rows])
    return np.stack(gyr, axis=1), np.stack(acc, axis=1)
