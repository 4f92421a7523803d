"""Training data for the learned stages, assembled from a preprocessing run directory.

Layout read (written by ``biofatigue preprocess``)::

    RUN_DIR/<subject>/<visit>_<condition>/ik.mot       IK coordinates (degrees, model names)
    RUN_DIR/<subject>/<visit>_<condition>/id.sto       ID generalized forces (<coord>_moment)
    RUN_DIR/<subject>/<visit>_<condition>/id_accelerations.sto
                                                       accelerations ID used (optional, below)
    RUN_DIR/<subject>/<visit>_<condition>/strides.csv  per-stride table (DUO-GAIT column names)

A stance is the half-open sample interval [ic_samples, fo_samples) of one stride row. Which
foot's stances are used is :attr:`DataConfig.foot`: rows are taken from ``strides_<foot>.csv``
when such per-foot files exist, else from ``strides.csv`` filtered by its ``foot`` column; a
``strides.csv`` without a ``foot`` column is taken as it is (all rows, foot recorded as "all").
Strides flagged ``is_outlier`` or ``turning_step`` are excluded. Every stance is brought to
``frames_per_stance`` frames by the Fatigue Tempo module (original frames kept).

With :attr:`DataConfig.canonical_heading` (default) each encoded stance is made
heading-canonical (:func:`biofatigue.learn._heading.canonical_heading`): its pelvis orientation is turned
about the vertical so that the pelvis faces +x on average, its pelvis translation starts at the
origin of the horizontal plane, and the pelvis generalized forces are turned with it. Walking
"out" and "back" along a course then give the same kind of sequence. The heading removed is
kept in ``StanceSet.index["heading_deg"]``.

``StanceSet.a`` holds the accelerations that inverse dynamics used, read from
``id_accelerations.sto`` (``consts.ACCELERATION_COLUMNS``): the pelvis's linear ones
(``pelvis_t*_acceleration``, m/s^2, in the stance's heading-canonical frame; with IMU IK they
come from the sacrum accelerometer, because the IK leaves the pelvis translations at rest), the
pelvis's angular acceleration in its own frame (rad/s^2, from its Euler-angle accelerations and
the rates of ik.mot's filtered angles), then those of the joints other than the pelvis
rotations (``hip_flexion_r_acceleration``, ..., rad/s^2). A run without that file (ID from
other tools) gets the second derivatives of ik.mot's coordinates, filtered as the ID stage
filters them.
"""

from __future__ import annotations

import dataclasses

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from biofatigue import consts, tempo
from biofatigue.core.layout import ID_ACCELERATIONS_FILE, ID_FILE, IK_FILE, STRIDES_FILE, SUBJECTS_FILE, foot_strides_file
from biofatigue.errors import ValidationError
from biofatigue.io import read_csv_strict, read_table
from biofatigue.learn._config import DataConfig
from biofatigue.learn._heading import canonical_heading, pelvis_angular_acceleration, turn_ground_vectors
from biofatigue.learn._mirror import mirror
from biofatigue.provenance import atomic_path, write_json_atomic, write_run_record
from biofatigue.tempo import foot_rows, stances_on_motion
from biofatigue.dynamics import smooth_derivatives

log = logging.getLogger(__name__)

Q_COLUMNS: tuple[str, ...] = tuple(consts.DEFAULT_MOTION_COORDINATES)
T_COLUMNS: tuple[str, ...] = tuple(consts.DEFAULT_TORQUE_COLUMNS)
A_COLUMNS: tuple[str, ...] = tuple(consts.ACCELERATION_COLUMNS)
DURATION_COLUMN = "stance_duration_s"


@dataclass
class StanceSet:
    """Tempo-normalised stances, one row of ``index`` per stance.

    Attributes
    ----------
    q
        (N, F, len(Q_COLUMNS)) joint angles in degrees and pelvis translations in m.
    t
        (N, F, len(T_COLUMNS)) generalized forces (N m, or N for translations).
    index
        One row per stance: ``subject, visit, condition, foot, trial, stance_in_trial,
        progress, ic_sample, n_frames, stance_duration_s, heading_deg, mirrored, mass_kg,
        height_m``.
        ``mirrored``: a left-foot stance stored as its mirror image (``DataConfig.mirror_left``).
        ``progress`` is the
        stance's position in its trial's ordered stance list, in [0, 1]; ``heading_deg`` the
        heading removed from the stance (NaN when heading canonicalisation is off);
        ``mass_kg``, ``height_m`` the subject's body mass and height from
        ``RUN_DIR/subjects.csv`` (NaN when unknown).
        ``t`` is always in N m (N); per-kg scaling is the models' business.
    a
        (N, F, len(A_COLUMNS)) accelerations (module doc): the pelvis's linear ones in m/s^2,
        its angular ones in its own frame, then the joints', in rad/s^2; or None.
    """

    q: np.ndarray
    t: np.ndarray
    index: pd.DataFrame
    q_columns: tuple[str, ...] = Q_COLUMNS
    t_columns: tuple[str, ...] = T_COLUMNS
    skipped: list[str] = field(default_factory=list)
    a: np.ndarray | None = None
    a_columns: tuple[str, ...] = A_COLUMNS

    def __len__(self) -> int:
        return len(self.index)

    def subset(self, mask_or_idx) -> StanceSet:
        idx = np.flatnonzero(mask_or_idx) if np.asarray(mask_or_idx).dtype == bool else np.asarray(mask_or_idx)
        return StanceSet(self.q[idx], self.t[idx], self.index.iloc[idx].reset_index(drop=True),
                         self.q_columns, self.t_columns, list(self.skipped),
                         None if self.a is None else self.a[idx], self.a_columns)

    def features(self, columns) -> np.ndarray:
        """(N, F, len(columns)) channels by name, from ``q``, ``a``, ``t`` or the stance duration.

        This is how a model's ``input_columns`` are assembled from a stance set.
        """
        sources = [(self.q_columns, self.q), (self.t_columns, self.t)]
        if self.a is not None:
            sources.append((self.a_columns, self.a))
        out = []
        for c in columns:
            if c == DURATION_COLUMN:
                out.append(self.duration()[:, :, 0])
                continue
            for names, values in sources:
                if c in names:
                    out.append(values[:, :, list(names).index(c)])
                    break
            else:
                raise ValidationError("channel not in the stance set", column=c,
                                      expected=list(self.q_columns) + list(self.t_columns)
                                      + (list(self.a_columns) if self.a is not None else []) + [DURATION_COLUMN],
                                      actual=c)
        return np.stack(out, axis=2).astype(np.float32)

    @property
    def subjects(self) -> list[str]:
        return sorted(self.index["subject"].unique())

    def _size(self, column: str, noun: str, unit: str, switch: str, what: str) -> np.ndarray:
        values = self.index[column].to_numpy(np.float64) if column in self.index else np.full(len(self), np.nan)
        bad = ~(np.isfinite(values) & (values > 0))
        if bad.any():
            missing = sorted(self.index.loc[bad, "subject"].unique())
            raise ValidationError(f"{what} needs every subject's body {noun}", path="RUN_DIR/subjects.csv",
                                  column=column, expected=f"a positive {noun} ({unit}) per subject",
                                  actual=f"none for {', '.join(missing)} (or set [data] {switch} = false)")
        return values

    def body_mass_kg(self, what: str = "torques per kg") -> np.ndarray:
        """(N,) body mass of each stance's subject; ValidationError naming the subjects without one."""
        return self._size("mass_kg", "mass", "kg", "torques_per_kg", what)

    def body_height_m(self, what: str = "torques per kg and m") -> np.ndarray:
        """(N,) body height of each stance's subject; ValidationError naming the subjects without one."""
        return self._size("height_m", "height", "m", "torques_per_height", what)

    def torque_scale(self, per_kg: bool, per_height: bool, what: str) -> np.ndarray:
        """(N,) what the surrogates divide torques by: mass (kg), times height (m), or 1."""
        scale = self.body_mass_kg(what) if per_kg else np.ones(len(self))
        return scale * self.body_height_m(what) if per_kg and per_height else scale

    def duration(self) -> np.ndarray:
        """(N, F, 1) stance duration channel in s."""
        d = self.index[DURATION_COLUMN].to_numpy(np.float32)
        return np.broadcast_to(d[:, None, None], (len(d), self.q.shape[1], 1)).copy()


# ------------------------------------------------------------------------------------------
# Reading one trial

def _stride_tables(trial_dir: Path, foot: str) -> list[tuple[str, Path, pd.DataFrame]]:
    """(foot, file, table) for the stride tables of the requested foot/feet.

    A trial with per-foot files (``strides_right.csv``, ``strides_left.csv``; either suffices)
    is read from those only, whichever foot is asked for, so a foot's stances do not depend on
    which other feet are requested; otherwise ``strides.csv``, split by its ``foot`` column.
    """
    feet = ("right", "left") if foot == "both" else (foot,)
    if any((trial_dir / foot_strides_file(f)).is_file() for f in ("right", "left")):
        per_foot = [(f, trial_dir / foot_strides_file(f)) for f in feet]
        return [(f, p, read_csv_strict(p, what="stride table")) for f, p in per_foot if p.is_file()]
    path = trial_dir / STRIDES_FILE
    table = read_csv_strict(path, what="stride table")
    if "foot" not in table.columns:
        return [("all", path, table)]
    return [(f, path, foot_rows(table, f, path)) for f in feet]


def _columns(data: pd.DataFrame, columns: tuple[str, ...], path: Path) -> np.ndarray:
    missing = [c for c in columns if c not in data.columns]
    if missing:
        raise ValidationError("required columns missing", path=path, column=missing[0],
                              expected=f"all of {list(columns)}", actual=f"{len(missing)} missing: {missing}")
    values = data.loc[:, list(columns)].to_numpy(np.float64)
    if not np.isfinite(values).all():
        bad = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise ValidationError("non-finite value", path=path, line=None,
                              column=columns[int(np.flatnonzero(~np.isfinite(values[bad]))[0])],
                              expected="finite numbers", actual=f"NaN/inf at time {data.index[bad]}")
    return values


def read_accelerations(trial_dir: Path | None, time_s: np.ndarray, q: np.ndarray, *,
                       source: Path | None = None) -> np.ndarray:
    """(T, len(A_COLUMNS)) generalized accelerations on the IK frames (m/s^2, rad/s^2).

    From ``trial_dir/id_accelerations.sto`` when the run has it (what the ID stage used);
    otherwise (or with ``trial_dir`` None: a motion outside a run) the second derivatives of
    ``q`` (degrees, m), filtered with the ID stage's defaults. ``source``: the motion's file,
    for messages (default ``trial_dir/ik.mot``).
    """
    coords = tuple(c[: -len(consts.ACCELERATION_SUFFIX)] for c in A_COLUMNS if c not in
                   consts.PELVIS_ANGULAR_ACCELERATION_COLUMNS)
    rot_cols = tuple(consts.PELVIS_ROTATIONS)
    # the pelvis's angles and rates as the ID stage filters them (its accelerations below)
    source = source if source is not None else (trial_dir / IK_FILE if trial_dir is not None else None)
    ang, rates, ang_acc = smooth_derivatives(time_s, np.deg2rad(q[:, [Q_COLUMNS.index(c) for c in rot_cols]]),
                                             source=source)
    path = trial_dir / ID_ACCELERATIONS_FILE if trial_dir is not None else None
    if path is None or not path.is_file():
        values = q[:, [Q_COLUMNS.index(c) for c in coords]].astype(np.float64)
        rot = [i for i, c in enumerate(coords) if c not in consts.NOT_CONVERTED_TO_DEGREES]
        values[:, rot] = np.deg2rad(values[:, rot])
        acc = smooth_derivatives(time_s, values, source=source)[2]
    else:
        table = read_table(path)
        own_time = table.data.index.to_numpy(np.float64)
        acc = _on_ik_frames(_columns(table.data, coords, path), own_time, time_s, path, "accelerations")
        ang_acc = _on_ik_frames(_columns(table.data, rot_cols, path), own_time, time_s, path, "accelerations")
    angular = pelvis_angular_acceleration(ang, rates, ang_acc)
    return np.hstack([acc[:, :3], angular, acc[:, 3:]])


def _on_ik_frames(values: np.ndarray, own_time: np.ndarray, time_s: np.ndarray, path: Path,
                  what: str) -> np.ndarray:
    """``values`` sampled at ``own_time``, interpolated onto the IK frames ``time_s`` if needed."""
    if len(own_time) == len(time_s) and np.max(np.abs(own_time - time_s)) <= 1e-6:
        return values
    if own_time[0] > time_s[0] + 1e-6 or own_time[-1] < time_s[-1] - 1e-6:
        raise ValidationError(f"{what} do not cover the IK time range", path=path,
                              expected=f"[{time_s[0]:.4f}, {time_s[-1]:.4f}] s",
                              actual=f"[{own_time[0]:.4f}, {own_time[-1]:.4f}] s")
    return np.column_stack([np.interp(time_s, own_time, values[:, j]) for j in range(values.shape[1])])


def read_trial(trial_dir: Path, *, torques: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q (T, 18) in degrees/m, T (T, 15) aligned to the IK frames (zeros without ``torques``),
    and the IK time (T,) in s."""
    ik_path, id_path = trial_dir / IK_FILE, trial_dir / ID_FILE
    ik = read_table(ik_path)
    q = _columns(ik.data, Q_COLUMNS, ik_path)
    if not getattr(ik, "in_degrees", True):
        rot = [i for i, c in enumerate(Q_COLUMNS) if c not in consts.NOT_CONVERTED_TO_DEGREES]
        q[:, rot] = np.rad2deg(q[:, rot])
    time_s = ik.data.index.to_numpy(np.float64)
    if not torques:
        return q, np.zeros((len(time_s), len(T_COLUMNS))), time_s
    idt = read_table(id_path)
    tau = _columns(idt.data, T_COLUMNS, id_path)
    # ID on another time grid: interpolated onto the IK frames where it covers them
    tau = _on_ik_frames(tau, idt.data.index.to_numpy(np.float64), time_s, id_path, "inverse dynamics results")
    return q, tau, time_s


def encode_stances(values: pd.DataFrame, stances: list[tuple[int, int]],
                   frames_per_stance: int) -> np.ndarray:
    """Tempo-encode each stance of ``values`` (T, C) to (n_stances, frames_per_stance, C).

    The stance slices of the Fatigue Tempo encoding of the whole trial
    (:func:`biofatigue.tempo.encode_stance_sets`). Column names let it unwrap rotational
    coordinates.
    """
    out = tempo.encode_stance_sets(values, [stances], frames_per_stance)[0]
    expected = (len(stances), frames_per_stance, values.shape[1])
    if out.shape != expected:
        raise ValidationError("Fatigue Tempo encode returned an unexpected shape",
                              expected=expected, actual=out.shape)
    return out


def stances_in_model_form(q: np.ndarray, tau: np.ndarray | None, acc: np.ndarray | None,
                          stances: list[tuple[int, int]], cfg: DataConfig, *, mirrored: bool
                          ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray]:
    """One trial's stances as the learned stages see them: Tempo-encoded, heading-canonical
    (``cfg.canonical_heading``) and, with ``mirrored``, as their mirror image (right-foot form).

    Parameters
    ----------
    q, tau, acc
        (T, C) coordinates (``Q_COLUMNS``, degrees / m), generalized forces (``T_COLUMNS``) and
        accelerations (``A_COLUMNS``) on the trial's frames; ``tau``/``acc`` may be None.
    stances
        [start, stop) frames of the stances.
    cfg
        ``frames_per_stance`` and ``canonical_heading``.
    mirrored
        Store the stances as their mirror images (left stances in right-foot form).

    Returns
    -------
    q, tau, acc, heading_deg
        (N, F, C) arrays (None where the input was None) and the heading removed per stance
        (NaN when heading canonicalisation is off).
    """
    parts = [(Q_COLUMNS, q)] + [(cols, v) for cols, v in ((T_COLUMNS, tau), (A_COLUMNS, acc)) if v is not None]
    frame = pd.DataFrame(np.hstack([v for _, v in parts]), columns=[c for cols, _ in parts for c in cols])
    enc = encode_stances(frame, stances, cfg.frames_per_stance)
    split, start = {}, 0
    for cols, _ in parts:
        split[cols] = enc[:, :, start:start + len(cols)]
        start += len(cols)
    eq, et, ea = split[Q_COLUMNS], split.get(T_COLUMNS), split.get(A_COLUMNS)
    headings = np.full(len(stances), np.nan)
    if cfg.canonical_heading:
        for k in range(len(enc)):
            eq[k], t_k, h = canonical_heading(eq[k], Q_COLUMNS, None if et is None else et[k], T_COLUMNS)
            if et is not None:
                et[k] = t_k
            if ea is not None:  # the pelvis's linear ones
                ea[k, :, :3] = turn_ground_vectors(ea[k, :, :3], h)
            headings[k] = np.rad2deg(h)
    if mirrored:  # a left stance as its mirror image, a right-foot stance
        eq = mirror(eq, Q_COLUMNS)
        et = None if et is None else mirror(et, T_COLUMNS)
        ea = None if ea is None else mirror(ea, A_COLUMNS)
    return eq, et, ea, headings


def _trial_dirs(run_dir: Path) -> list[tuple[str, str, str, Path]]:
    out = []
    for sub_dir in sorted(p for p in run_dir.iterdir() if p.is_dir() and p.name != "models"):
        for trial in sorted(p for p in sub_dir.iterdir() if p.is_dir()):
            visit, _, condition = trial.name.partition("_")
            if visit in consts.VISITS and condition in consts.WALK_CONDITIONS:
                out.append((sub_dir.name, visit, condition, trial))
    return out


def subject_sizes(run_dir: Path) -> dict[str, tuple[float, float]]:
    """(mass kg, height m) per subject from ``RUN_DIR/subjects.csv`` (``subject, height_cm,
    mass_kg``; a missing height is NaN); {} if the file is absent."""
    path = run_dir / SUBJECTS_FILE
    if not path.is_file():
        return {}
    table = read_csv_strict(path, what="subject table")
    for col in ("subject", "mass_kg"):
        if col not in table.columns:
            raise ValidationError("subject table lacks a column", path=path, column=col,
                                  expected="subject, height_cm, mass_kg", actual=list(table.columns))
    mass = pd.to_numeric(table["mass_kg"], errors="coerce")
    height = (pd.to_numeric(table["height_cm"], errors="coerce") / 100.0 if "height_cm" in table.columns
              else pd.Series(np.nan, index=table.index))
    return {str(s): (float(m), float(h)) for s, m, h in zip(table["subject"], mass, height)}


def load_run(run_dir: str | Path, cfg: DataConfig | None = None, *,
             accelerations: bool | None = None, torques: bool = True,
             subjects: Iterable[str] | None = None) -> StanceSet:
    """Assemble every usable stance of a run directory.

    Trials that lack ``ik.mot``, ``id.sto`` or a stride table are skipped (listed in
    ``StanceSet.skipped`` and logged); malformed files raise :class:`ValidationError`.
    ``accelerations``: fill ``StanceSet.a`` (default ``cfg.acceleration_input``); without it,
    ``a`` is None and ik.mot need not be uniformly sampled.

    Parameters
    ----------
    run_dir
        A preprocessing run directory (``<subject>/<visit>_<condition>/{ik.mot,id.sto,strides.csv}``).
    cfg
        Data settings (feet, frames per stance, heading, mirroring); None: the defaults.
    accelerations
        Fill ``StanceSet.a``; None: ``cfg.acceleration_input``.
    torques
        Read ``id.sto``; False: ``StanceSet.t`` is zeros and trials need no ``id.sto`` (for
        what needs the joint angles only).
    subjects
        Only these subjects' trials (a label or labels); None: every subject's.

    Returns
    -------
    StanceSet

    Raises
    ------
    ValidationError
        A missing run directory, no usable stance in it, or a malformed file.
    """
    cfg = cfg or DataConfig()
    with_acc = cfg.acceleration_input if accelerations is None else bool(accelerations)
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValidationError("run directory not found", path=run_dir)
    qs, ts, accs, rows, skipped = [], [], [], [], []
    sizes = subject_sizes(run_dir)
    wanted = None if subjects is None else ({subjects} if isinstance(subjects, str) else set(subjects))
    for subject, visit, condition, trial_dir in _trial_dirs(run_dir):
        if wanted is not None and subject not in wanted:
            continue
        needed = [trial_dir / IK_FILE] + ([trial_dir / ID_FILE] if torques else [])
        has_strides = (trial_dir / STRIDES_FILE).is_file() or any(
            (trial_dir / foot_strides_file(f)).is_file() for f in ("right", "left"))
        if not all(p.is_file() for p in needed) or not has_strides:
            missing = [p.name for p in needed if not p.is_file()] + ([] if has_strides else [STRIDES_FILE])
            skipped.append(f"{trial_dir}: missing {', '.join(missing)}")
            log.warning("skipping %s: missing %s", trial_dir, ", ".join(missing))
            continue
        q, tau, time_s = read_trial(trial_dir, torques=torques)
        acc = read_accelerations(trial_dir, time_s, q) if with_acc else np.zeros((len(time_s), 0))
        rate_hz = 1.0 / float(np.median(np.diff(time_s)))
        for foot, path, table in _stride_tables(trial_dir, cfg.foot):
            stances, n_excluded = stances_on_motion(table, time_s, cfg.min_stance_frames, path=path)
            if not stances:
                continue
            mirrored = cfg.foot == "both" and cfg.mirror_left and foot == "left"
            eq, et, ea, headings = stances_in_model_form(q, tau, acc if with_acc else None, stances, cfg,
                                                         mirrored=mirrored)
            ea = ea if with_acc else np.zeros(eq.shape[:2] + (0,))
            qs.append(eq)
            ts.append(et)
            accs.append(ea)
            n = len(stances)
            for k, (start, stop) in enumerate(stances):
                rows.append({
                    "subject": subject, "visit": visit, "condition": condition, "foot": foot,
                    "trial": f"{subject}/{trial_dir.name}", "stance_in_trial": k,
                    "progress": k / (n - 1) if n > 1 else 0.0, "ic_sample": start,
                    "n_frames": stop - start, DURATION_COLUMN: (stop - start) / rate_hz,
                    "heading_deg": float(headings[k]), "mirrored": mirrored,
                    "mass_kg": sizes.get(subject, (np.nan, np.nan))[0],
                    "height_m": sizes.get(subject, (np.nan, np.nan))[1],
                })
            log.info("%s (%s foot): %d stances, %d strides excluded", trial_dir, foot, n, n_excluded)
    if not rows:
        raise ValidationError("no usable stances in run directory", path=run_dir,
                              expected="<subject>/<visit>_<condition>/{ik.mot,id.sto,strides.csv}",
                              actual="; ".join(skipped) or "no trial folders")
    return StanceSet(np.concatenate(qs).astype(np.float32), np.concatenate(ts).astype(np.float32),
                     pd.DataFrame(rows), skipped=skipped,
                     a=np.concatenate(accs).astype(np.float32) if with_acc else None)


def stances_of_foot(stances: StanceSet, loaded_as: DataConfig, cfg: DataConfig) -> StanceSet | None:
    """The stances ``load_run(run_dir, cfg, accelerations=False)`` gives, taken from a set loaded
    with ``loaded_as`` (same run directory), or None when they cannot be.

    ``train`` reads the run directory once: the conditional models' foot is a subset of the
    surrogates' feet. Not derivable when the two configurations differ in anything but the foot,
    or when ``cfg`` wants left stances unmirrored from a set that holds them mirrored.
    """
    if dataclasses.replace(loaded_as, foot=cfg.foot) != cfg:
        return None
    if loaded_as.foot == cfg.foot:
        keep = np.ones(len(stances), dtype=bool)
    elif loaded_as.foot == "both" and cfg.foot in ("right", "left"):
        if cfg.foot == "left" and loaded_as.mirror_left:
            return None
        keep = stances.index["foot"].isin((cfg.foot, "all")).to_numpy()
    else:
        return None
    if not keep.any():  # let load_run say that there are no usable stances
        return None
    out = stances.subset(keep)
    out.a = None
    return out


# ------------------------------------------------------------------------------------------
# Splits

def split_subjects(subjects: list[str], test_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """Seeded subject split: (train, test). At least one test subject when there are >= 2."""
    subjects = sorted(subjects)
    n_test = int(round(test_fraction * len(subjects)))
    if test_fraction > 0 and len(subjects) >= 2:
        n_test = min(max(n_test, 1), len(subjects) - 1)
    perm = np.random.default_rng(seed).permutation(len(subjects))
    test = sorted(subjects[i] for i in perm[:n_test])
    return [s for s in subjects if s not in test], test


def _holdout(groups: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Mask of ``fraction`` of each group's items (at least one in groups of >= 3)."""
    mask = np.zeros(len(groups), dtype=bool)
    if fraction <= 0:
        return mask
    for g in sorted(set(groups.tolist())):
        idx = np.flatnonzero(groups == g)
        n = int(round(fraction * len(idx)))
        if len(idx) >= 3:
            n = max(n, 1)
        n = min(n, len(idx) - 1)
        if n > 0:
            mask[rng.permutation(idx)[:n]] = True
    return mask


@dataclass(frozen=True)
class Split:
    """Boolean masks over a set of samples; ``train``, ``val``, ``test`` are disjoint."""

    train: np.ndarray
    val: np.ndarray
    test: np.ndarray
    train_subjects: tuple[str, ...] = ()
    test_subjects: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"n_train": int(self.train.sum()), "n_val": int(self.val.sum()),
                "n_test": int(self.test.sum()), "train_subjects": list(self.train_subjects),
                "test_subjects": list(self.test_subjects)}


def surrogate_split(stances: StanceSet, cfg: DataConfig, seed: int) -> Split:
    """Held-out subjects for test; held-out stances of the training subjects for validation.

    Parameters
    ----------
    stances
        The stances to split.
    cfg
        ``test_subject_fraction``, ``val_fraction`` and ``max_train_subjects``.
    seed
        Random seed of the split.

    Returns
    -------
    Split
        Disjoint train/validation/test masks over the stances, and the train and test subjects.
    """
    subjects = stances.index["subject"].to_numpy()
    train_s, test_s = split_subjects(sorted(set(subjects)), cfg.test_subject_fraction, seed)
    test = np.isin(subjects, test_s)
    val = _holdout(np.where(test, "", subjects), cfg.val_fraction, np.random.default_rng(seed + 1)) & ~test
    train = ~test & ~val
    if cfg.max_train_subjects:
        # a subset of the training subjects (learning curves); the splits are drawn as for all
        # subjects first, so the test subjects and each kept subject's stances do not change
        train_s = sorted(train_s)[:cfg.max_train_subjects]
        kept = np.isin(subjects, train_s)
        train, val = train & kept, val & kept
    return Split(train, val, test, tuple(train_s), tuple(test_s))


def stance_split(groups: np.ndarray, cfg: DataConfig, seed: int) -> Split:
    """Held-out samples within every group (subject): test first, then validation.

    Parameters
    ----------
    groups
        (N,) the group (subject) of each sample.
    cfg
        ``test_stance_fraction`` and ``val_fraction``, per group.
    seed
        Random seed (the draws use ``seed + 2`` and ``seed + 3``).

    Returns
    -------
    Split
        Disjoint masks; ``train_subjects`` and ``test_subjects`` are both every group, sorted.
    """
    groups = np.asarray(groups)
    test = _holdout(groups, cfg.test_stance_fraction, np.random.default_rng(seed + 2))
    rest = np.where(test, "\0", groups.astype(str))
    val = _holdout(rest, cfg.val_fraction, np.random.default_rng(seed + 3)) & ~test
    subjects = tuple(sorted(set(groups.tolist())))
    return Split(~test & ~val, val, test, subjects, subjects)


# ------------------------------------------------------------------------------------------
# Normalisation

@dataclass(frozen=True)
class Normalizer:
    """Per-channel z-score, fitted on the training split only."""

    columns: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, columns: tuple[str, ...] | list[str]) -> Normalizer:
        flat = np.asarray(x, np.float64).reshape(-1, x.shape[-1])
        std = flat.std(axis=0)
        std = np.where(std > 1e-8, std, 1.0)  # constant channels pass through unscaled
        return cls(tuple(columns), flat.mean(axis=0), std)

    def transform(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mean) / self.std).astype(np.float32)

    def inverse(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float64) * self.std + self.mean).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {"columns": list(self.columns), "mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any], path: Path | None = None) -> Normalizer:
        try:
            n = cls(tuple(d["columns"]), np.asarray(d["mean"], float), np.asarray(d["std"], float))
        except (KeyError, TypeError) as exc:
            raise ValidationError(f"malformed normalization entry ({exc})", path=path) from None
        if not (len(n.columns) == n.mean.shape[0] == n.std.shape[0]):
            raise ValidationError("normalization sizes disagree", path=path,
                                  expected=len(n.columns), actual=(n.mean.shape, n.std.shape))
        return n


# ------------------------------------------------------------------------------------------
# CVAE pairs

@dataclass(frozen=True)
class Pairs:
    """Indices into a StanceSet: non-fatigued stance ``nf[i]`` with fatigued stance ``f[i]``."""

    nf: np.ndarray
    f: np.ndarray
    label: np.ndarray  # index into ``subjects``
    subjects: tuple[str, ...]


def cvae_pairs(stances: StanceSet) -> Pairs:
    """Pair control and fatigue stances of the same subject, visit and foot by progress.

    Rule (deterministic, no randomness): within one (subject, visit, foot), the control and the
    fatigue stances are ordered by time; with n = max(n_control, n_fatigue) pairs, pair k takes the
    stances nearest to normalised progress k / (n - 1) in each list, so every stance is used and
    the start of the session is paired with the start of the other session.

    Parameters
    ----------
    stances
        Stances of control and fatigue trials.

    Returns
    -------
    Pairs
        Indices of the paired control (``nf``) and fatigue (``f``) stances, with subject labels.

    Raises
    ------
    ValidationError
        No (subject, visit, foot) has both control and fatigue stances.
    """
    idx = stances.index
    subjects = tuple(stances.subjects)
    label_of = {s: i for i, s in enumerate(subjects)}
    nf, f, lab = [], [], []
    for (subject, visit, foot), group in idx.groupby(["subject", "visit", "foot"], sort=True):
        order = group.sort_values(["trial", "ic_sample"])
        c = order.index[order["condition"] == "control"].to_numpy()
        g = order.index[order["condition"] == "fatigue"].to_numpy()
        if len(c) == 0 or len(g) == 0:
            continue
        n = max(len(c), len(g))
        p = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)
        nf.append(c[np.rint(p * (len(c) - 1)).astype(int)])
        f.append(g[np.rint(p * (len(g) - 1)).astype(int)])
        lab.append(np.full(n, label_of[subject]))
    if not nf:
        raise ValidationError("no subject has both control and fatigue stances",
                              expected="<subject>/<visit>_control and <visit>_fatigue trials",
                              actual=sorted(set(idx["condition"])))
    return Pairs(np.concatenate(nf), np.concatenate(f), np.concatenate(lab), subjects)


def evaluation_stances(stances: StanceSet, cfg: DataConfig, seed: int) -> np.ndarray:
    """Indices of the stances that no model trains on when ``cfg.evaluation_holdout`` is set.

    They are the stances of the CVAE's held-out (test) pairs that no training or validation
    pair uses (a control stance can be paired twice when the sessions differ in length).

    Parameters
    ----------
    stances
        The conditional models' stances (``load_run`` with ``cfg``).
    cfg, seed
        The training's data settings and seed (the CVAE's split).

    Returns
    -------
    ndarray of int
        Sorted indices into ``stances`` (empty when the holdout is off or there are no pairs).
    """
    if not cfg.evaluation_holdout:
        return np.zeros(0, dtype=int)
    try:
        pairs, split = cvae_split(stances, cfg, seed)
    except ValidationError:
        return np.zeros(0, dtype=int)
    held = np.unique(np.concatenate([pairs.nf[split.test], pairs.f[split.test]]))
    used = np.unique(np.concatenate([pairs.nf[~split.test], pairs.f[~split.test]]))
    return np.setdiff1d(held, used)


def overlapping(stances: StanceSet, others: StanceSet, rows: np.ndarray) -> np.ndarray:
    """Mask over ``stances``: those in the same trial as ``others.index[rows]`` that share a frame
    with one of them (whatever their foot)."""
    mask = np.zeros(len(stances), dtype=bool)
    if not len(rows):
        return mask
    idx, oth = stances.index, others.index.iloc[rows]
    start = idx["ic_sample"].to_numpy()
    stop = start + idx["n_frames"].to_numpy()
    trial = idx["trial"].to_numpy()
    for t, a, n in zip(oth["trial"], oth["ic_sample"], oth["n_frames"]):
        mask |= (trial == t) & (start < a + n) & (stop > a)
    return mask


def cvae_split(stances: StanceSet, cfg: DataConfig, seed: int) -> tuple[Pairs, Split]:
    """The CVAE's pairs (:func:`cvae_pairs`) and their split, held-out pairs in every subject.

    Parameters
    ----------
    stances
        Stances of control and fatigue trials.
    cfg
        ``test_stance_fraction`` and ``val_fraction`` of the split.
    seed
        Random seed of the split.

    Returns
    -------
    pairs, split
        The :class:`Pairs` and a :class:`Split` of them (masks over the pairs).

    Raises
    ------
    ValidationError
        As :func:`cvae_pairs`.
    """
    pairs = cvae_pairs(stances)
    return pairs, stance_split(np.asarray(pairs.subjects)[pairs.label], cfg, seed)


# ------------------------------------------------------------------------------------------
# Fatigue profile F^S

def fatigue_profile(stances: StanceSet) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per subject and joint, ratio of fatigued to non-fatigued torque magnitude.

    ``F^S(phase, j) = mean_f |T_f(phase, j)| / mean_nf |T_nf(phase, j)|`` over the subject's
    stances (both visits), on the normalised stance. Returns (summary, curves): the summary ratio
    per joint is sum over the cycle of mean |T_f| over sum of mean |T_nf|; the curves hold the ratio
    at 0, 1, ..., 100 % of stance (NaN where the non-fatigued magnitude is below 1 % of its peak).

    Parameters
    ----------
    stances
        Stances of control and fatigue trials.

    Returns
    -------
    summary, curves
        DataFrames: ``subject, coordinate, torque_column, ratio, n_control, n_fatigue`` per subject
        and torque column; ``subject, coordinate, stance_percent, ratio`` per percent of stance.

    Raises
    ------
    ValidationError
        No subject has both control and fatigue stances.
    """
    idx = stances.index
    summary, curves = [], []
    n_frames = stances.t.shape[1]
    phase = np.linspace(0.0, 100.0, n_frames)
    pct = np.arange(101.0)
    for subject in stances.subjects:
        c = (idx["subject"] == subject).to_numpy() & (idx["condition"] == "control").to_numpy()
        g = (idx["subject"] == subject).to_numpy() & (idx["condition"] == "fatigue").to_numpy()
        if not c.any() or not g.any():
            continue
        m_nf = np.abs(stances.t[c]).mean(axis=0).astype(np.float64)
        m_f = np.abs(stances.t[g]).mean(axis=0).astype(np.float64)
        for j, col in enumerate(stances.t_columns):
            coord = consts.coordinate_of_force(col)
            denom = m_nf[:, j].sum()
            summary.append({"subject": subject, "coordinate": coord, "torque_column": col,
                            "ratio": float(m_f[:, j].sum() / denom) if denom > 0 else float("nan"),
                            "n_control": int(c.sum()), "n_fatigue": int(g.sum())})
            floor = 0.01 * m_nf[:, j].max()
            ratio = np.where(m_nf[:, j] > floor, m_f[:, j] / np.maximum(m_nf[:, j], 1e-300), np.nan)
            curves.append(pd.DataFrame({"subject": subject, "coordinate": coord,
                                        "stance_percent": pct,
                                        "ratio": np.interp(pct, phase, ratio)}))
    if not summary:
        raise ValidationError("fatigue profile needs control and fatigue stances of one subject")
    return pd.DataFrame(summary), pd.concat(curves, ignore_index=True)


def save_fatigue_profile(folder: str | Path, stances: StanceSet) -> dict[str, Path]:
    """Write ``fatigue_profile.csv``, ``fatigue_profile_curves.csv`` and ``fatigue_profile.png``.

    Parameters
    ----------
    folder
        An existing folder to write the files into.
    stances
        Stances of control and fatigue trials (:func:`fatigue_profile`).

    Returns
    -------
    dict
        ``{"summary": path, "curves": path, "figure": path}``.

    Raises
    ------
    ValidationError
        As :func:`fatigue_profile`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    summary, curves = fatigue_profile(stances)
    out = {"summary": folder / "fatigue_profile.csv", "curves": folder / "fatigue_profile_curves.csv",
           "figure": folder / "fatigue_profile.png"}
    with atomic_path(out["summary"]) as tmp:
        summary.to_csv(tmp, index=False, float_format="%.6g")
    with atomic_path(out["curves"]) as tmp:
        curves.to_csv(tmp, index=False, float_format="%.6g")
    table = summary.pivot(index="subject", columns="coordinate", values="ratio")
    table = table[[consts.coordinate_of_force(c) for c in stances.t_columns if
                   consts.coordinate_of_force(c) in table.columns]]
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * table.shape[1], 1.2 + 0.35 * table.shape[0]))
    dev = np.nanmax(np.abs(table.to_numpy() - 1.0)) if np.isfinite(table.to_numpy()).any() else 0.1
    dev = max(float(dev), 0.05)
    im = ax.imshow(table.to_numpy(), cmap="RdBu_r", vmin=1 - dev, vmax=1 + dev, aspect="auto")
    ax.set_xticks(range(table.shape[1]), table.columns, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(table.shape[0]), table.index, fontsize=8)
    ax.set_title("Fatigue profile F^S: fatigued / non-fatigued |torque| over stance", fontsize=9)
    fig.colorbar(im, ax=ax, label="ratio")
    fig.tight_layout()
    with atomic_path(out["figure"]) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    write_run_record(folder, {"what": "fatigue profile F^S per subject and joint",
                              "n_stances": len(stances), "subjects": stances.subjects,
                              "feet": sorted(set(stances.index["foot"]))},
                     seed=None, name="fatigue_profile.run.json")
    return out


def write_data_summary(path: str | Path, stances: StanceSet, splits: dict[str, Split],
                       surrogate_stances: StanceSet | None = None) -> Path:
    """The stances and splits a training used, as JSON (for provenance).

    ``surrogate_stances``: the surrogates' own stance set when they use other feet
    (``DataConfig.surrogate_foot``).
    """
    def counts(st: StanceSet) -> dict[str, Any]:
        idx = st.index
        return {"n_stances": len(st),
                "per_subject_condition": {f"{s}/{c}": int(n) for (s, c), n in
                                          idx.groupby(["subject", "condition"]).size().items()},
                "feet": sorted(set(idx["foot"])), "mirrored_stances": int(idx["mirrored"].sum())}

    sur = surrogate_stances if surrogate_stances is not None else stances
    return write_json_atomic(path, {
        **counts(stances),
        "surrogate_stances": counts(sur),
        "skipped_trials": stances.skipped,
        "splits": {k: v.to_dict() for k, v in splits.items()},
        "q_columns": list(stances.q_columns), "t_columns": list(stances.t_columns),
        "a_columns": list(sur.a_columns) if sur.a is not None else [],
    })


def read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError("file missing", path=path) from None
    except json.JSONDecodeError as exc:
        raise ValidationError(f"not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
