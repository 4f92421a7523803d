"""Walking trials of a DUO-GAIT tree (from the dataset index) and the subjects' body data."""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import pandas as pd

from biofatigue.consts import SENSOR_CODES, VISITS, WALK_CONDITIONS
from biofatigue.errors import ValidationError
from biofatigue.datasets import index_dataset, raw_folder, read_subject_info

log = logging.getLogger(__name__)

SUBJECTS_COLUMNS = ("subject", "height_cm", "mass_kg", "sex", "age", "leg_length_cm", "source")


@dataclass(frozen=True)
class Trial:
    """One walking segment: ``interim/OG_<visit>_<condition>/<subject>/<LOC>.csv``.

    Attributes
    ----------
    subject, visit, condition
        ``sub_01``, ``st``/``dt``, ``control``/``fatigue``.
    folder
        The folder holding the sensor files.
    sensors
        Sensor codes whose files are present (dataset order).
    raw_folder
        ``raw/OG_<visit>_raw/<subject>`` when it exists (device quaternions are joined from it).
    n_samples
        Samples of the longest sensor file (frames of the trial).
    problems
        Index problems of its files (unreadable files), empty when clean.
    """

    subject: str
    visit: str
    condition: str
    folder: str
    sensors: tuple[str, ...]
    raw_folder: str | None
    n_samples: int
    problems: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """Trial folder name in a run directory: ``<visit>_<condition>``."""
        return f"{self.visit}_{self.condition}"

    @property
    def key(self) -> str:
        return f"{self.subject}/{self.name}"

    def sensor_file(self, code: str) -> Path:
        return Path(self.folder) / f"{code}.csv"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trial:
        return cls(**{**data, "sensors": tuple(data["sensors"]), "problems": tuple(data["problems"])})


def _check_choice(values, allowed, what: str) -> list[str] | None:
    if not values:
        return None
    values = [v for v in values]
    bad = [v for v in values if v not in allowed]
    if bad:
        raise ValidationError(f"unknown {what}", column=what, expected=f"some of {sorted(allowed)}",
                              actual=bad)
    return values


def discover_trials(root: str | PathLike, *, subjects=None, visits=None,
                    conditions=WALK_CONDITIONS) -> list[Trial]:
    """The walking trials (control and fatigue segments) of a DUO-GAIT tree.

    Parameters
    ----------
    root
        Dataset root (``raw/`` and ``interim/``).
    subjects, visits
        Restrict to these (``None``: all found). Unknown names are an error naming what exists.
    conditions
        Walking conditions (default control and fatigue).

    Returns
    -------
    list of Trial
        Sorted by subject, visit, condition.
    """
    index = index_dataset(root)
    walk = index[index["condition"].isin(list(conditions))]
    if walk.empty:
        raise ValidationError("no walking segments in this dataset", path=root,
                              expected="interim/OG_{st,dt}_{control,fatigue}/<sub>/<LOC>.csv",
                              actual=f"{len(index)} sensor files, none of them cut walking segments")
    found_subjects = sorted(walk["subject"].unique())
    subjects = _check_choice(subjects, found_subjects, "subjects")
    visits = _check_choice(visits, VISITS, "visits")
    if subjects:
        walk = walk[walk["subject"].isin(subjects)]
    if visits:
        walk = walk[walk["visit"].isin(visits)]
    if walk.empty:
        raise ValidationError("no walking segments match the selection", path=root,
                              expected=f"subjects {found_subjects}", actual=f"{subjects} {visits}")
    order = {c: i for i, c in enumerate(SENSOR_CODES)}
    trials = []
    for (sub, visit, cond), g in walk.groupby(["subject", "visit", "condition"], sort=True):
        folder = Path(g["path"].iloc[0]).parent
        raw = raw_folder(root, visit, sub)
        # an unreadable file (e.g. 0 bytes) counts as missing: the trial goes on without that
        # sensor, as far as it can, and says why (a missing sacrum still stops its IK)
        sensors = tuple(sorted(g.loc[g["problem"] == "", "sensor"], key=order.get))
        problems = tuple(p for p in g["problem"] if p)
        trials.append(Trial(subject=sub, visit=visit, condition=cond, folder=str(folder),
                            sensors=sensors, raw_folder=str(raw) if raw.is_dir() else None,
                            n_samples=int(g["n_samples"].max()), problems=problems))
    return trials


def subject_table(root: str | PathLike, subjects: list[str]) -> pd.DataFrame:
    """Height and mass (and sex, age, leg length) of ``subjects`` from ``raw/subject_info.csv``.

    Subjects absent from the file (or no file) get NaN and ``source`` saying so; their model
    is then not scaled.

    Parameters
    ----------
    root
        Dataset root (the folder holding ``raw/``).
    subjects
        Subject ids.

    Returns
    -------
    DataFrame
        One row per subject: ``subject, height_cm, mass_kg, sex, age, leg_length_cm, source``.
    """
    path = Path(root) / "raw" / "subject_info.csv"
    info = read_subject_info(path, require_physiology=False) if path.is_file() else None
    rows = []
    for sub in subjects:
        row = {"subject": sub, "height_cm": math.nan, "mass_kg": math.nan, "sex": "", "age": math.nan,
               "leg_length_cm": math.nan, "source": "not in subject_info.csv" if info is not None
               else "no raw/subject_info.csv"}
        if info is not None and sub in info.index:
            r = info.loc[sub]
            row.update(height_cm=float(r["height(cm)"]), mass_kg=float(r["weight(kg)"]),
                       sex=str(r["sex"]) if pd.notna(r["sex"]) else "", age=float(r["age"]),
                       leg_length_cm=float(r["leg_length(cm)"]), source=str(path))
        rows.append(row)
    return pd.DataFrame(rows, columns=list(SUBJECTS_COLUMNS))
