"""The non-fatigued motion a synthesis starts from: a run trial or any OpenSim ``.mot``.

Inference needs only the non-fatigued joint angles and the subject's size. Whatever else the
surrogates take is derived from the motion:

- **stances**: a run trial's stride tables (the IMU events the run detected); for a ``.mot``,
  the kinematic detector on the model's heel and toe points (OpenSim forward kinematics), or,
  for a motion whose root does not travel (IMU IK, e.g. OpenSense's, walks on the spot), the
  feet's positions relative to the pelvis (:class:`biofatigue.events.RelativeEventDetector`);
- **accelerations**: a run trial's ``id_accelerations.sto`` (what its inverse dynamics used);
  for a ``.mot``, the second derivatives of the motion, filtered as the ID stage filters them
  (exact for a motion whose pelvis translations are real, e.g. marker-based IK).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from biofatigue import consts
from biofatigue.core.layout import (
    ID_ACCELERATIONS_FILE,
    IK_FILE,
    IK_MODEL_FILE,
    MODEL_FILE,
    STRIDES_FILE,
    foot_strides_file,
)
from biofatigue.errors import ValidationError
from biofatigue.io import read_table
from biofatigue.dynamics import angle_unit
from biofatigue.learn import read_accelerations, subject_sizes
from biofatigue.events import KinematicEventConfig, detect_strides_from_motion, detect_strides_relative
from biofatigue.events import root_at_rest as events_root_at_rest
from biofatigue.tempo import foot_rows, stances_on_motion
from biofatigue.model import estimate_height_m, load_model

log = logging.getLogger(__name__)

#: The models' coordinates Q (degrees, pelvis translations in m).
Q_COLUMNS: tuple[str, ...] = tuple(consts.DEFAULT_MOTION_COORDINATES)
FEET: tuple[str, ...] = ("right", "left")


@dataclass
class SourceMotion:
    """A non-fatigued motion with what the learned stages need besides its angles.

    Attributes
    ----------
    motion
        Every column of the source, index time (s); rotational coordinates in degrees.
    path
        The motion file.
    model_path
        The subject's ``.osim`` (given, from the run, or None when it is to be built).
    mass_kg, height_m
        The subject's body mass and height.
    strides
        Per foot (``right``, ``left``): the stride table (DUO-GAIT columns) on this motion's frames.
    accelerations
        (T, len(consts.ACCELERATION_COLUMNS)) generalized accelerations the surrogate ID takes.
    notes
        What was derived and how (written to the run record).
    file_in_degrees
        The unit of the file's angles (header or ``--in-degrees``); the output keeps it.
    """

    motion: pd.DataFrame
    path: Path
    model_path: Path | None
    mass_kg: float
    height_m: float
    strides: dict[str, pd.DataFrame]
    accelerations: np.ndarray
    label: str = ""
    notes: list[str] = field(default_factory=list)
    #: whether the source file's angles are in degrees (the output is written in the same unit)
    file_in_degrees: bool = True

    @property
    def time_s(self) -> np.ndarray:
        return self.motion.index.to_numpy(np.float64)

    @property
    def sampling_rate_hz(self) -> float:
        return 1.0 / float(np.median(np.diff(self.time_s)))

    def q(self) -> np.ndarray:
        """(T, len(Q_COLUMNS)) the models' coordinates."""
        return self.motion.loc[:, list(Q_COLUMNS)].to_numpy(np.float64)

    def stances(self, foot: str, *, valid_only: bool = True) -> list[tuple[int, int]]:
        """[IC, FO) frame pairs of one foot; ``valid_only``: flagged/turning strides left out."""
        table = self.strides.get(foot)
        if table is None or table.empty:
            return []
        if not valid_only:
            table = table.drop(columns=[c for c in ("is_outlier", "turning_step") if c in table.columns])
        stances, _ = stances_on_motion(table, self.time_s, 5, path=f"{self.path} ({foot} foot strides)")
        return stances


def _read_motion(path: Path, in_degrees: bool | None) -> tuple[pd.DataFrame, bool]:
    """The motion in degrees (rotations) and m, and whether the file itself is in degrees."""
    table = read_table(path)
    flag = angle_unit(table.in_degrees, in_degrees, path)  # the header's flag or the user's, never a guess
    data = table.data.copy()
    missing = [c for c in Q_COLUMNS if c not in data.columns]
    if missing:
        raise ValidationError("the motion lacks coordinates the models work on", path=path,
                              column=missing[0], expected=f"all of {list(Q_COLUMNS)}",
                              actual=f"{len(missing)} missing: {missing}")
    values = data.to_numpy(np.float64)
    if not np.isfinite(values).all():
        r, c = np.argwhere(~np.isfinite(values))[0]
        raise ValidationError("non-finite value in the motion", path=path, column=str(data.columns[c]),
                              expected="finite numbers", actual=f"NaN/inf at time {data.index[r]:.4f} s")
    time_s = data.index.to_numpy(np.float64)
    if len(time_s) < 3 or np.any(np.diff(time_s) <= 0):
        raise ValidationError("the motion needs >= 3 frames with increasing time", path=path,
                              column="time", expected="strictly increasing time", actual=time_s[:4].tolist())
    dt = np.diff(time_s)
    if np.max(np.abs(dt - np.median(dt))) > 0.01 * np.median(dt):
        raise ValidationError("the motion is not uniformly sampled", path=path, column="time",
                              expected=f"steps of {np.median(dt):.6g} s", actual=f"{dt.min():.6g}..{dt.max():.6g} s")
    if not flag:  # radians -> degrees for the rotational coordinates
        rot = [c for c in data.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
        data[rot] = np.rad2deg(data[rot].to_numpy())
    return data, flag


def _accelerations_from_motion(motion: pd.DataFrame, path: Path) -> np.ndarray:
    """The surrogate ID's acceleration channels, differentiated from the motion (degrees, m)."""
    return read_accelerations(None, motion.index.to_numpy(np.float64),
                              motion.loc[:, list(Q_COLUMNS)].to_numpy(np.float64), source=path)


def check_model_coordinates(model: Any, columns, path: Path | None) -> None:
    """Every coordinate column of the motion must be a coordinate of the model."""
    names = {model.getCoordinateSet().get(i).getName() for i in range(model.getCoordinateSet().getSize())}
    unknown = [c for c in columns if c not in names]
    if unknown:
        raise ValidationError("the model lacks coordinates of the motion", path=path, column=unknown[0],
                              expected="a model with every coordinate of the motion",
                              actual=f"{len(unknown)} missing: {unknown[:6]}")


def root_at_rest(motion: pd.DataFrame) -> bool:
    """Whether the motion's root does not travel (IMU IK cannot observe the pelvis
    translations: an OpenSense IK result walks on the spot; so does a treadmill walk):
    :func:`biofatigue.events.root_at_rest` on ``pelvis_tx``, ``pelvis_tz``."""
    return events_root_at_rest(motion.index.to_numpy(np.float64),
                               motion[["pelvis_tx", "pelvis_tz"]].to_numpy(np.float64))


def kinematic_strides(model: Any, motion: pd.DataFrame, path: Path) -> tuple[dict[str, pd.DataFrame], str]:
    """Per-foot stride tables of a motion from its kinematics, and which detector found them.

    A motion whose root travels: the kinematic detector on the FK heel and toe points (a foot
    is in stance while it is still). One whose root is at rest: the feet relative to the pelvis
    (Zeni et al. 2008; the stance foot slides back under the pelvis there, never still).
    """
    rad = motion.copy()
    rot = [c for c in rad.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
    rad[rot] = np.deg2rad(rad[rot].to_numpy())
    at_rest = root_at_rest(motion)
    what = ("the feet's positions relative to the pelvis (Zeni et al. 2008: the motion's root does not travel)"
            if at_rest else "the kinematic detector on the model's heel and toe points")
    try:
        if at_rest:
            table = detect_strides_relative(model, rad, path=str(path))
        else:
            # the speed criterion alone: the chain's stances, and the frames the foot-skate fix
            # pins, are the phases in which the foot is still; a foot that still slides within
            # the contact height of the ground would be pinned while it moves (the report keeps
            # the default, the physical contact)
            table = detect_strides_from_motion(model, rad, KinematicEventConfig(contact_height_m=None),
                                               path=str(path))
    except ValidationError as exc:
        raise ValidationError(f"no stance detected in the motion ({what}: {exc.reason})", path=path,
                              column="strides", expected="walking with complete [IC, FO) stances of both feet",
                              actual=exc.actual) from None
    return {foot: table[table["foot"] == foot].reset_index(drop=True) for foot in FEET}, what


def _run_trial_strides(trial: Path) -> dict[str, pd.DataFrame]:
    out = {}
    for foot in FEET:
        per_foot = trial / foot_strides_file(foot)
        if per_foot.is_file():
            out[foot] = pd.read_csv(per_foot)
    if out:
        return out
    path = trial / STRIDES_FILE
    if not path.is_file():
        raise ValidationError("the trial has no stride table", path=path,
                              expected="strides.csv or strides_<foot>.csv from biofatigue events")
    table = pd.read_csv(path)
    if "foot" not in table.columns:
        raise ValidationError("stride table without a foot column", path=path, column="foot",
                              expected="right/left rows", actual=list(table.columns))
    return {foot: foot_rows(table, foot, path) for foot in FEET}


def load_source(source: str | Path, *, run_dir: str | Path | None = None, model: str | Path | None = None,
                mass_kg: float | None = None, height_cm: float | None = None,
                in_degrees: bool | None = None) -> SourceMotion:
    """Read a non-fatigued motion: ``RUN_DIR/<subject>/<visit>_<condition>`` or a ``.mot``.

    Parameters
    ----------
    source
        A trial folder of a run (absolute, or relative to ``run_dir``: ``sub_01/st_control``) or
        an OpenSim ``.mot`` with the model's coordinate names.
    run_dir
        The run directory (for a trial: its ``subjects.csv``).
    model
        The subject's ``.osim``; for a ``.mot`` its mass and height are read from it unless given.
    mass_kg, height_cm
        The subject's size (override what the run or the model says).
    in_degrees
        For a ``.mot`` whose header lacks ``inDegrees``: whether its angles are in degrees.

    Returns
    -------
    SourceMotion

    Raises
    ------
    ValidationError
        A missing file, a motion without the models' coordinates, a model lacking the motion's
        coordinates, no body size, or no detectable stance.
    """
    run_dir = Path(run_dir) if run_dir is not None else None
    src = Path(source)
    if not src.exists() and run_dir is not None and (run_dir / src).exists():
        src = run_dir / src
    if not src.exists():
        raise ValidationError("source motion not found", path=src,
                              expected="a run trial folder (sub_01/st_control) or a .mot file")
    notes: list[str] = []
    if src.is_dir():
        ik = src / IK_FILE
        if not ik.is_file():
            raise ValidationError("the trial folder has no ik.mot", path=ik, expected="a run trial folder")
        motion, file_in_degrees = _read_motion(ik, in_degrees)
        strides = _run_trial_strides(src)
        notes.append("stances from the trial's stride tables (its IMU events)")
        subject = src.parent.name
        rd = run_dir if run_dir is not None else src.parent.parent
        m_run, h_run = subject_sizes(rd).get(subject, (float("nan"), float("nan")))
        mass = float(mass_kg) if mass_kg is not None else m_run
        height = float(height_cm) / 100.0 if height_cm is not None else h_run
        # the model the IK solved on (its freed coordinates unlocked), else the calibrated one
        found = [src / f for f in (IK_MODEL_FILE, MODEL_FILE) if (src / f).is_file()]
        model_path = Path(model) if model is not None else (found[0] if found else None)

        acc = read_accelerations(src, motion.index.to_numpy(np.float64),
                                 motion.loc[:, list(Q_COLUMNS)].to_numpy(np.float64))
        notes.append(f"accelerations from {ID_ACCELERATIONS_FILE}" if (src / ID_ACCELERATIONS_FILE).is_file()
                     else "accelerations differentiated from ik.mot (no id_accelerations.sto)")
        label = f"{subject}/{src.name}"
        path = ik
    else:
        if src.suffix.lower() != ".mot":
            raise ValidationError("the source must be a run trial folder or a .mot file", path=src,
                                  expected=".mot", actual=src.suffix or "no suffix")
        path = src
        motion, file_in_degrees = _read_motion(src, in_degrees)
        model_path = Path(model) if model is not None else None
        mass = float(mass_kg) if mass_kg is not None else float("nan")
        height = float(height_cm) / 100.0 if height_cm is not None else float("nan")
        strides = {}
        acc = _accelerations_from_motion(motion, src)
        notes.append("accelerations differentiated from the motion (ID's 6 Hz low-pass)")
        label = src.stem
    for name, value, unit, lo, hi in (("mass_kg", mass, "kg", 20.0, 300.0), ("height_cm", height * 100, "cm", 100.0, 250.0)):
        if np.isfinite(value) and not lo <= value <= hi:
            raise ValidationError(f"implausible body {name.split('_')[0]}", column=name,
                                  expected=f"{lo:g}..{hi:g} {unit}", actual=value)
    return SourceMotion(motion, path, model_path, mass, height, strides, acc, label, notes, file_in_degrees)


def source_model(src: SourceMotion) -> tuple[Any, Path | None]:
    """The opensim.Model of the source: its own ``.osim`` or the project's model at its size.

    Fills the source's mass and height from the model where they are unknown; detects the
    stances kinematically when the source has none.
    """
    if src.model_path is not None:
        if not src.model_path.is_file():
            raise ValidationError("model file not found", path=src.model_path, expected="an .osim file")
        model = load_model(src.model_path, imu_frames=False)
        model.initSystem()
        if not np.isfinite(src.mass_kg):
            src.mass_kg = float(model.getTotalMass(model.initSystem()))
            src.notes.append(f"body mass {src.mass_kg:.1f} kg from the model")
        if not np.isfinite(src.height_m):
            src.height_m = float(estimate_height_m(model))
            src.notes.append(f"body height {src.height_m:.3f} m estimated from the model's segments")
    else:
        if not (np.isfinite(src.mass_kg) and np.isfinite(src.height_m)):
            raise ValidationError("the subject's size is unknown", path=src.path, column="--mass-kg/--height-cm",
                                  expected="--mass-kg and --height-cm, or --model M.osim",
                                  actual=f"mass {src.mass_kg}, height {src.height_m}")
        model = load_model(None, height_cm=src.height_m * 100.0, mass_kg=src.mass_kg, imu_frames=False)
        model.initSystem()
    check_model_coordinates(model, [c for c in src.motion.columns], src.path)
    if not src.strides:
        src.strides, what = kinematic_strides(model, src.motion, src.path)
        src.notes.append(f"stances from {what}")
    if not any(src.stances(f) for f in FEET):
        found = {f: len(src.stances(f, valid_only=False)) for f in FEET}
        raise ValidationError("no stance detected in the motion", path=src.path, column="strides",
                              expected="walking with at least one complete straight [IC, FO) stance "
                                       "(turning and flagged strides are left out, as in training)",
                              actual=f"no valid stance of either foot ({found['left']} left, {found['right']} "
                                     "right stances in all, every one turning or flagged)")
    return model, src.model_path
