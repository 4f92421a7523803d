"""Inverse kinematics from orientations: OpenSim InverseKinematicsSolver + OrientationsReference."""

from __future__ import annotations

import logging
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from biofatigue._opensim import opensim
from biofatigue._threads import one_math_thread
from biofatigue.core.imu import check_sensor_signals
from biofatigue.model import BatchKinematics, frame_in_base, offset_frames, load_model, prepare_for_overground
from biofatigue.core.stage import Stage
from biofatigue.core.rotations import angular_velocity_from_quaternions, to_quaternion
from biofatigue.consts import THIGH_LABELS
from biofatigue.errors import ValidationError
from biofatigue.ik._thighless import (
    HeadingShiftedMeasurement,
    fit_knee_angle,
    heading_rotation,
    knee_geometry,
    relative_heading,
    thigh_orientation,
)
from biofatigue.ik._vectorised import VectorisedIK
from biofatigue.progress import progress
from biofatigue.provenance import write_json_atomic
from biofatigue.io import to_degrees, write_table

log = logging.getLogger(__name__)

THIGHLESS_MODES = ("auto", "on", "off")
ENGINES = ("opensim", "vectorised")


@dataclass
class IKConfig:
    """Settings of :class:`InverseKinematics` (every default in one place).

    Attributes
    ----------
    engine
        ``vectorised`` (default): the problem OpenSim's ``InverseKinematicsSolver`` solves,
        for all frames at once with numpy (within 0.07 deg RMS of OpenSim on every observed
        coordinate in the tests; 78-91x the OpenSim stage on a 92-s walk, 64x on a 34-s walk,
        on a shared 2-core machine); ``opensim``: OpenSim's
        solver frame by frame. The vectorised engine (:mod:`biofatigue.ik._vectorised`,
        joints read from the model; a model with a joint it cannot evaluate falls back to
        OpenSim for the trial, logged and in the report as ``engine_fallback``).
    accuracy
        OpenSim solver accuracy (1e-4 is what OpenSense uses; 1e-6 is ~2x slower).
    constraint_weight
        Weight of the model's constraints (the patella couplers): 100 is a penalty that keeps
        ``knee_*_beta`` within 0.001 deg of the knee and solves ~2-3x faster than ``inf`` (hard
        constraints, what OpenSense uses); set ``math.inf`` for models whose constraints must
        hold exactly.
    sensor_weights
        Per-label orientation weights; labels not listed get ``default_weight``.
    time_range_s
        ``(t0, t1)`` to solve; ``None`` = the whole table (OpenSim's own default would be
        [-inf, 2 s]: pitfall 1).
    lock_unobserved
        Lock coordinates on no sensor's path to ground (arms, mtp) at their defaults (pitfall 5).
    lock_translations
        Lock translational coordinates (orientations do not observe them) at their defaults.
    unlock
        Coordinates the model locks that IK should free anyway (``--unlock COORD,...``). By
        default a model's locked coordinates stay locked: the model says what is locked (the
        official OpenSense model locks ``subtalar_angle_*``, ``mtp_angle_*`` and the lumbar
        joint, and OpenSim's own IK keeps them locked). A name the model does not have is an
        error; freeing a coordinate no sensor observes has no effect (it is locked as unobserved
        when ``lock_unobserved``).
    unlock_observed
        Free every coordinate the model locks but a sensor observes (e.g. the subtalar with a
        foot sensor); off by default (it overrides the user's model).
    required_labels
        Labels that must be present (table and model frame).
    exclude_labels
        Labels never used: the head sensor (it sits on the torso next to the sternum sensor and
        IMUPlacer cannot calibrate it, having no ``head`` body) and the wrist sensors (one hand
        orientation leaves the 7-coordinate arm chain underdetermined). Set ``()`` to use them.
    thighless
        ``auto``: relative-acceleration knee fit when no thigh sensor is present and
        accelerations are given; ``on``: always (error without accelerations); ``off``: plain
        orientation-only IK.
    thighless_weight
        Orientation weight of the virtual ``femur_*_imu`` sensors.
    thighless_accel_sigma_m_s2, thighless_qdd_sigma_rad_s2, thighless_anchor_sigma_deg
        Fit weights: acceleration residual, prior on the knee's angular acceleration, knee held
        at its default on the static window.
    max_orientation_error_deg
        Frames whose worst sensor orientation error exceeds this are reported (values kept).
    overground
        Widen ``pelvis_rotation`` for turns (``biofatigue.model.prepare_for_overground``).
    """

    engine: str = "vectorised"
    accuracy: float = 1e-4
    constraint_weight: float = 100.0
    sensor_weights: dict[str, float] = field(default_factory=dict)
    default_weight: float = 1.0
    time_range_s: tuple[float, float] | None = None
    lock_unobserved: bool = True
    lock_translations: bool = True
    unlock: tuple[str, ...] = ()
    unlock_observed: bool = False
    required_labels: tuple[str, ...] = ("pelvis_imu",)
    exclude_labels: tuple[str, ...] = ("head_imu", "hand_r_imu", "hand_l_imu")
    thighless: str = "auto"
    thighless_weight: float = 0.5
    thighless_accel_sigma_m_s2: float = 0.5
    thighless_qdd_sigma_rad_s2: float = 150.0
    thighless_anchor_sigma_deg: float = 1.0
    thighless_heading_search_deg: float = 15.0
    thighless_heading_search_s: float = 20.0
    thighless_heading_min_deg: float = 2.0
    max_orientation_error_deg: float = 30.0
    overground: bool = True

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ValidationError("unknown IK engine", column="engine", expected=" | ".join(ENGINES),
                                  actual=self.engine)
        if self.thighless not in THIGHLESS_MODES:
            raise ValidationError("unknown thigh-less mode", column="thighless",
                                  expected=" | ".join(THIGHLESS_MODES), actual=self.thighless)
        if not (self.accuracy > 0):
            raise ValidationError("accuracy must be positive", column="accuracy", expected="> 0",
                                  actual=self.accuracy)
        if isinstance(self.unlock, str):
            self.unlock = tuple(c.strip() for c in self.unlock.split(",") if c.strip())
        self.unlock = tuple(str(c) for c in self.unlock)


def _path_coordinates(model: Any, body: str) -> list[str]:
    """Coordinates of the joints between ``body`` and ground."""
    joints = model.getJointSet()
    child_of = {}
    for i in range(joints.getSize()):
        j = joints.get(i)
        child_of[j.getChildFrame().findBaseFrame().getName()] = j
    out, seen = [], set()
    while body in child_of and body not in seen:
        seen.add(body)
        j = child_of[body]
        out += [j.get_coordinates(k).getName() for k in range(j.numCoordinates())]
        body = j.getParentFrame().findBaseFrame().getName()
    return out


def _dependent_coordinates(model: Any) -> set[str]:
    osim = opensim()
    cons = model.getConstraintSet()
    out = set()
    for i in range(cons.getSize()):
        cc = osim.CoordinateCouplerConstraint.safeDownCast(cons.get(i))
        if cc is not None and cc.get_isEnforced():
            out.add(cc.getDependentCoordinateName())
    return out


def _quaternion_table(time_s: np.ndarray, labels: list[str], quats: np.ndarray):
    osim = opensim()
    table = osim.TimeSeriesTableQuaternion()
    names = osim.StdVectorString()
    for lab in labels:
        names.append(lab)
    table.setColumnLabels(names)
    for k, t in enumerate(time_s):
        row = osim.RowVectorQuaternion(len(labels))
        for i in range(len(labels)):
            e = row.updElt(0, i)
            for c in range(4):
                e.set(c, float(quats[k, i, c]))
        table.appendRow(float(t), row)
    if len(time_s) > 1:
        table.addTableMetaDataString("DataRate", repr(float(1.0 / np.median(np.diff(time_s)))))
    table.addTableMetaDataString("DataType", "Quaternion")
    return table


#: Step tolerance of the knee fits inside the heading search (the final fit keeps its own
#: 1e-7 rad): the search compares the fits' costs, and a cost is stationary at its fit's optimum,
#: so stopping at a 1e-6 rad step changes a cost by ~1e-9 of itself (measured on a 92-s walk)
#: and the heading found by ~1e-9 deg, far below the search's own 0.2 deg tolerance, at 1-3
#: fewer iterations per fit.
_SEARCH_TOL_RAD = 1e-6


def _search_start(fits: list[tuple[float, np.ndarray]], delta: float) -> np.ndarray | None:
    """Starting knee trajectory for the fit at heading ``delta``: linear in the heading through
    the fits at the two nearest headings already tried (the knee angle varies smoothly with the
    heading), the nearest one's when only one was tried, the fit's default with none."""
    if not fits:
        return None
    near = sorted(fits, key=lambda f: abs(f[0] - delta))
    if len(near) == 1 or near[0][0] == near[1][0]:
        return near[0][1]
    (d0, q0), (d1, q1) = near[0], near[1]
    return q0 + (q1 - q0) * ((delta - d0) / (d1 - d0))


def _orientation_reference(t, quats, labels, used, thigh_cols):
    """``(all_q, ref_q, bad)``: the used sensors' orientations (virtual thighs last), the same
    with non-finite frames set to identity, and those frames (reported and skipped)."""
    all_q = np.concatenate([quats[:, [labels.index(lab) for lab in used]]]
                           + [thigh_cols[s][:, None] for s in thigh_cols], axis=1) \
        if thigh_cols else quats[:, [labels.index(lab) for lab in used]]
    bad = ~np.all(np.isfinite(all_q.reshape(len(t), -1)), axis=1)
    ref_q = all_q.copy()
    ref_q[bad] = np.array([1.0, 0.0, 0.0, 0.0])
    return all_q, ref_q, bad


class InverseKinematics(Stage):
    """Joint angles from calibrated (pre-rotated) sensor orientations.

    Parameters
    ----------
    config
        :class:`IKConfig`.

    Notes
    -----
    Input orientations must already be in OpenSim ground with the heading corrected (the
    output of :class:`biofatigue.calibration.ImuCalibration`): IK applies no rotation itself.
    Without thigh sensors, the knee angle comes from the relative-acceleration fit and the
    implied thigh orientation is tracked as a virtual ``femur_*_imu`` sensor.
    """

    def __init__(self, config: IKConfig | None = None) -> None:
        self.config = config or IKConfig()

    # ------------------------------------------------------------------------------------
    @one_math_thread()
    def run(self, model: Any, orientations: Any, *, gyro_rad_s: np.ndarray | None = None,
            acc_m_s2: np.ndarray | None = None,
            static_window_s: tuple[float, float] | None = None) -> InverseKinematics:
        """Solve IK frame by frame; results in ``coordinates_``, ``failures_``, ``report_``
        (seconds spent per part in ``timings_s_``).

        Parameters
        ----------
        model
            Calibrated OpenSim model (copied) or ``.osim`` path, with ``<body>_imu`` frames.
        orientations
            :class:`biofatigue.io.OrientationTable` in ground (pre-rotated).
        gyro_rad_s, acc_m_s2
            Optional (T, S, 3) sensor-frame signals in the table's label order (thigh-less fit).
        static_window_s
            The calibration window: the knee is held at its default there.
        """
        cfg = self.config
        stage_start = _time.perf_counter()
        # wall-clock seconds of the stage's parts (``stage``, ``solve``, ``thighless`` and its
        # ``thighless_*`` parts summed over legs), for benchmarks; kept out of the report, which
        # describes the result
        self.timings_s_: dict[str, float] = {}
        model = self._prepared_model(model)
        labels = list(orientations.labels)
        t, quats, gyro, acc = self._selected_frames(orientations, gyro_rad_s, acc_m_s2)
        frames, used, excluded, no_frame = self._sensors(model, labels)
        thigh_cols, quats, frames = self._virtual_thighs(model, frames, t, labels, quats, gyro, acc,
                                                         used, static_window_s)
        model_labels = used + [f"femur_{s}_imu" for s in thigh_cols]
        locked, unlocked, model_locked, kept = self._lock_unobserved(model, frames, model_labels)
        all_q, ref_q, bad = _orientation_reference(t, quats, labels, used, thigh_cols)
        weights = {lab: float(cfg.sensor_weights.get(lab, cfg.default_weight)) for lab in used}
        for s in thigh_cols:
            weights[f"femur_{s}_imu"] = float(cfg.sensor_weights.get(f"femur_{s}_imu", cfg.thighless_weight))
        values, max_err, failures, names, engine, fallback, elapsed = self._solve(
            model, frames, model_labels, weights, t, all_q, ref_q, bad)
        self.timings_s_["solve"] = elapsed
        self.model_ = model
        self.coordinates_ = pd.DataFrame(values, index=pd.Index(t, name="time"), columns=names)
        self.max_orientation_error_deg_ = pd.Series(max_err, index=self.coordinates_.index)
        self.failures_ = pd.DataFrame(failures, columns=["frame", "time_s", "kind", "reason"])
        self.locked_coordinates_ = locked
        self.unlocked_coordinates_ = unlocked
        self.model_locked_coordinates_ = model_locked
        self.labels_used_ = model_labels
        self.weights_ = weights
        self.frames_per_s_ = len(t) / elapsed if elapsed > 0 else float("inf")
        self.engine_ = engine
        n_failed = int((self.failures_["kind"] == "failed").sum()) if len(failures) else 0
        if failures:
            log.warning("IK: %d frame(s) failed, %d with large orientation errors (see failures_)",
                        n_failed, len(failures) - n_failed)
        self.report_ = {
            "engine": engine, "engine_requested": cfg.engine, "engine_fallback": fallback,
            "frames": len(t), "time_range_s": [float(t[0]), float(t[-1])],
            "frames_per_s": self.frames_per_s_, "sensors": model_labels, "weights": weights,
            "locked": locked, "unlocked": unlocked, "model_locked": model_locked,
            "model_locked_kept": kept, "unused_labels": no_frame + excluded,
            "thighless": {s: {k: v for k, v in d.items() if k != "knee_rad"} for s, d in self.thighless_.items()},
            "failed_frames": n_failed, "large_error_frames": len(failures) - n_failed,
            # vectorised engine: frames whose solve stopped at the iteration limit (values kept)
            "unconverged_frames": len(self.unconverged_frames_),
            "unconverged_first_frames": self.unconverged_frames_[:100],
            "failures": failures, "config": asdict(cfg),
        }
        self.timings_s_["stage"] = _time.perf_counter() - stage_start
        return self

    # -- the steps of run -----------------------------------------------------------------
    def _prepared_model(self, model):
        """A copy of the model (or the model read from a path), prepared for overground walking."""
        osim = opensim()
        if isinstance(model, (str, Path)):
            model = load_model(model, imu_frames=False)  # ValidationError for unreadable files
        else:
            model = osim.Model(model)  # a copy: the caller's model is not changed
        model.finalizeConnections()
        if self.config.overground:
            prepare_for_overground(model)
        return model

    def _selected_frames(self, orientations, gyro_rad_s, acc_m_s2):
        """``(t, quats, gyro, acc)`` inside the configured time range (all frames without one)."""
        cfg = self.config
        t_all = np.asarray(orientations.time_s, dtype=float)
        labels = list(orientations.labels)
        q_all = np.asarray(orientations.quaternions, dtype=float)
        check_sensor_signals(len(t_all), labels, gyro_rad_s=gyro_rad_s, acc_m_s2=acc_m_s2)
        if cfg.time_range_s is not None:
            t0, t1 = cfg.time_range_s
            if t1 <= t0 or t0 > t_all[-1] + 1e-9 or t1 < t_all[0] - 1e-9:
                raise ValidationError("IK time range is outside the data", column="time_range",
                                      expected=f"within [{t_all[0]:g}, {t_all[-1]:g}] s",
                                      actual=f"{t0:g}:{t1:g}")
            sel = (t_all >= t0 - 1e-9) & (t_all <= t1 + 1e-9)
        else:
            sel = np.ones(len(t_all), bool)
        t = t_all[sel]
        quats = q_all[sel]
        gyro = None if gyro_rad_s is None else np.asarray(gyro_rad_s, float)[sel]
        acc = None if acc_m_s2 is None else np.asarray(acc_m_s2, float)[sel]
        if len(t) < 2:
            raise ValidationError("too few frames to solve", expected=">= 2", actual=len(t))
        return t, quats, gyro, acc

    def _sensors(self, model, labels):
        """``(frames, used, excluded, no_frame)``: the model's sensor frames and which labels IK uses."""
        cfg = self.config
        frames = offset_frames(model)
        missing = [lab for lab in cfg.required_labels if lab not in labels]
        if missing:
            raise ValidationError("a sensor required for IK is missing from the orientation table",
                                  column=missing[0], expected=f"labels including {list(cfg.required_labels)}",
                                  actual=labels)
        no_frame = [lab for lab in labels if lab not in frames]
        missing = [lab for lab in cfg.required_labels if lab in no_frame]
        if missing:
            raise ValidationError("the model has no frame for a required sensor (calibrate first)",
                                  column=missing[0], expected=f"a '{missing[0]}' frame in the model",
                                  actual="missing")
        used = [lab for lab in labels if lab in frames and lab not in cfg.exclude_labels]
        excluded = [lab for lab in labels if lab in cfg.exclude_labels]
        if no_frame:
            log.warning("sensors without a model frame are not used: %s", ", ".join(no_frame))
        return frames, used, excluded, no_frame

    def _virtual_thighs(self, model, frames, t, labels, quats, gyro, acc, used, static_window_s):
        """Thigh-less knee fit: virtual thigh orientations and their ``femur_*_imu`` frames.

        Returns ``(thigh_cols, quats, frames)``: side -> (T, 4) thigh orientation, the
        orientations, and the model's sensor frames (with the virtual ones added).
        """
        osim = opensim()
        cfg = self.config
        have_thigh = any(lab in used for lab in THIGH_LABELS)
        mode = cfg.thighless
        thigh_cols: dict[str, np.ndarray] = {}
        self.thighless_ = {}
        if mode != "off" and not have_thigh:
            sides = [s for s in ("r", "l") if f"tibia_{s}_imu" in used]
            can = acc is not None and "pelvis_imu" in used and sides
            if mode == "on" and not can:
                raise ValidationError("the thigh-less method needs accelerations of the sacrum and "
                                      "shank sensors", column="acc_m_s2",
                                      expected="pelvis_imu and tibia_*_imu accelerations",
                                      actual="missing" if acc is None else f"labels {used}")
            if can:
                tic = _time.perf_counter()
                thigh_cols, quats = self._thighless(model, frames, t, labels, quats, gyro, acc, sides,
                                                    static_window_s)
                self.timings_s_["thighless"] = _time.perf_counter() - tic
            else:
                log.warning("no thigh sensor and no accelerations: orientation-only IK is "
                            "ill-posed at hip and knee (expect a crouch)")
        for side, q_femur in thigh_cols.items():
            name = f"femur_{side}_imu"
            if name not in frames:
                body = model.getBodySet().get(f"femur_{side}" if model.getBodySet().contains(f"femur_{side}")
                                              else self.thighless_[side]["femur_body"])
                fr = osim.PhysicalOffsetFrame(name, body, osim.Transform())
                body.addComponent(fr)
        if thigh_cols:
            model.finalizeConnections()
            frames = offset_frames(model)
        return thigh_cols, quats, frames

    def _lock_unobserved(self, model, frames, model_labels):
        """Lock what no sensor observes (and translations, as configured); free what is asked.

        Returns ``(locked, unlocked, model_locked, kept)`` coordinate names.
        """
        osim = opensim()
        cfg = self.config
        observed = set()
        for lab in model_labels:
            observed.update(_path_coordinates(model, frames[lab].findBaseFrame().getName()))
        deps = _dependent_coordinates(model)
        cset = model.getCoordinateSet()
        all_names = [cset.get(i).getName() for i in range(cset.getSize())]
        unknown = [c for c in cfg.unlock if c not in all_names]
        if unknown:
            raise ValidationError("--unlock names a coordinate the model does not have", column="unlock",
                                  expected="coordinates of the model, e.g. " + ", ".join(
                                      n for n in all_names if cset.get(n).getDefaultLocked())[:200],
                                  actual=", ".join(unknown))
        model_locked = [n for n in all_names if cset.get(n).getDefaultLocked()]
        locked, unlocked = [], []
        for i in range(cset.getSize()):
            c = cset.get(i)
            name = c.getName()
            if name in deps:
                continue
            translational = c.getMotionType() == osim.Coordinate.Translational
            if (cfg.lock_unobserved and name not in observed) or (cfg.lock_translations and translational):
                c.setDefaultLocked(True)
                locked.append(name)
            elif c.getDefaultLocked() and (name in cfg.unlock or (cfg.unlock_observed and name in observed)):
                c.setDefaultLocked(False)
                unlocked.append(name)
            elif c.getDefaultLocked():
                locked.append(name)  # the model's own lock, honoured
        kept = [n for n in model_locked if n not in unlocked]
        if unlocked:
            log.info("IK frees coordinates the model locks: %s", ", ".join(unlocked))
        return locked, unlocked, model_locked, kept

    def _solve(self, model, frames, model_labels, weights, t, all_q, ref_q, bad):
        """The configured engine's solution; the vectorised engine falls back to OpenSim's.

        Returns ``(values, max_err, failures, names, engine, fallback, elapsed_s)``.
        """
        engine, fallback = self.config.engine, None
        self.unconverged_frames_: list[int] = []
        start = _time.perf_counter()
        if engine == "vectorised":
            try:
                values, max_err, failures, names = self._solve_vectorised(
                    model, frames, model_labels, weights, t, all_q, bad)
            except ValidationError as exc:
                fallback = str(exc)
                engine = "opensim"
                log.warning("vectorised IK cannot use this model (%s): OpenSim's solver is used for "
                            "this trial", exc)
        if engine == "opensim":
            start = _time.perf_counter()
            values, max_err, failures, names = self._solve_opensim(
                model, model_labels, weights, t, all_q, ref_q, bad)
        elapsed = _time.perf_counter() - start
        return values, max_err, failures, names, engine, fallback, elapsed

    # ------------------------------------------------------------------------------------
    def _solve_opensim(self, model, model_labels, weights, t, all_q, ref_q, bad):
        """OpenSim's InverseKinematicsSolver, frame by frame (tracking from the previous frame)."""
        osim = opensim()
        cfg = self.config
        cset = model.getCoordinateSet()
        wset = osim.OrientationWeightSet()
        for lab, w in weights.items():
            wset.cloneAndAppend(osim.OrientationWeight(lab, w))
        qtable = _quaternion_table(t, model_labels, ref_q)
        rtable = osim.OpenSenseUtilities.convertQuaternionsToRotations(qtable)
        oref = osim.OrientationsReference(rtable, wset)
        state = model.initSystem()
        solver = osim.InverseKinematicsSolver(model, osim.MarkersReference(), oref,
                                              osim.SimTKArrayCoordinateReference(), cfg.constraint_weight)
        solver.setAccuracy(cfg.accuracy)
        coords = [cset.get(i) for i in range(cset.getSize())]
        names = [c.getName() for c in coords]
        values = np.full((len(t), len(coords)), np.nan)
        max_err = np.full(len(t), np.nan)
        failures: list[dict[str, Any]] = []
        errs = osim.SimTKArrayDouble()
        assembled = False
        for k in progress(range(len(t)), total=len(t), desc="IK", unit="frame"):
            if bad[k]:
                which = [model_labels[i] for i in range(len(model_labels))
                         if not np.all(np.isfinite(all_q[k, i]))]
                failures.append({"frame": k, "time_s": float(t[k]), "kind": "failed",
                                 "reason": "non-finite orientation: " + ", ".join(which)})
                continue
            state.setTime(float(t[k]))
            try:
                if not assembled:
                    solver.assemble(state)
                    assembled = True
                else:
                    solver.track(state)
            except RuntimeError as exc:
                try:
                    solver.assemble(state)
                except RuntimeError:
                    failures.append({"frame": k, "time_s": float(t[k]), "kind": "failed",
                                     "reason": "solver: " + str(exc).strip().splitlines()[0][:200]})
                    assembled = False
                    continue
            values[k] = [c.getValue(state) for c in coords]
            solver.computeCurrentOrientationErrors(errs)
            e = np.degrees(max(errs.getElt(i) for i in range(errs.size()))) if errs.size() else 0.0
            max_err[k] = e
            if not np.isfinite(e) or e > cfg.max_orientation_error_deg:
                failures.append({"frame": k, "time_s": float(t[k]), "kind": "large_error",
                                 "reason": f"orientation error {e:.1f} deg > {cfg.max_orientation_error_deg:g} deg"})
        return values, max_err, failures, names

    def _solve_vectorised(self, model, frames, model_labels, weights, t, all_q, bad):
        """All frames at once (:class:`biofatigue.ik._vectorised.VectorisedIK`)."""
        cfg = self.config
        solver = VectorisedIK(model, model_labels, frames, weights)
        names = list(solver.kin.coordinate_names)
        values = np.full((len(t), len(names)), np.nan)
        max_err = np.full(len(t), np.nan)
        failures: list[dict[str, Any]] = []
        good = np.flatnonzero(~bad)
        if len(good):
            qs = all_q[good].reshape(-1, 4)
            r_go = Rotation.from_quat(qs, scalar_first=True).as_matrix().reshape(len(good), -1, 3, 3)
            q, err, done = solver.solve(r_go)
            values[good] = q
            max_err[good] = err
            self.unconverged_frames_ = [int(k) for k in good[~done]]
        for k in np.flatnonzero(bad):
            which = [model_labels[i] for i in range(len(model_labels)) if not np.all(np.isfinite(all_q[k, i]))]
            failures.append({"frame": int(k), "time_s": float(t[k]), "kind": "failed",
                             "reason": "non-finite orientation: " + ", ".join(which)})
        e_good = max_err[good]
        for k in good[~(np.isfinite(e_good) & (e_good <= cfg.max_orientation_error_deg))]:  # the few large ones
            e = max_err[k]
            failures.append({"frame": int(k), "time_s": float(t[k]), "kind": "large_error",
                             "reason": f"orientation error {e:.1f} deg > {cfg.max_orientation_error_deg:g} deg"})
        failures.sort(key=lambda f: f["frame"])
        return values, max_err, failures, names

    def _add_time(self, key: str, since: float) -> None:
        self.timings_s_[key] = self.timings_s_.get(key, 0.0) + _time.perf_counter() - since

    # ------------------------------------------------------------------------------------
    def _thighless(self, model, frames, t, labels, quats, gyro, acc, sides, static_window_s):
        cfg = self.config
        dt = float(np.median(np.diff(t)))
        # no system needed: frames are read in their base frames, knee tables by batched FK (or
        # by OpenSim in knee_geometry, which then builds its own)

        def sensor(lab):
            j = labels.index(lab)
            body, q_mount, pos = frame_in_base(frames[lab])
            q = quats[:, j]
            finite = np.all(np.isfinite(q), axis=1)
            q = np.where(finite[:, None], q, np.array([1.0, 0, 0, 0]))
            r_s = Rotation.from_quat(q, scalar_first=True)
            mount = Rotation.from_quat(q_mount, scalar_first=True)
            g = gyro[:, j] if gyro is not None else angular_velocity_from_quaternions(q, t)
            return dict(body=body, rot=r_s * mount.inv(), mount=mount, pos=pos, acc=acc[:, j], gyro=g,
                        finite=finite & np.all(np.isfinite(acc[:, j]), axis=1) & np.all(np.isfinite(g), axis=1))

        pel = sensor("pelvis_imu")
        try:  # one batched-FK reading of the model for both knees' tables
            kin = BatchKinematics.from_model(model)
        except ValidationError:
            kin = None  # knee_geometry tabulates with OpenSim
        anchor = None
        if static_window_s is not None:
            anchor = (t >= static_window_s[0]) & (t <= static_window_s[1])
        quats = quats.copy()
        out = {}
        for side in sides:
            lab = f"tibia_{side}_imu"
            sh = sensor(lab)
            tic = _time.perf_counter()
            geo = knee_geometry(model, sh["body"], kinematics=kin)
            self._add_time("thighless_knee_geometry", tic)
            valid = pel["finite"] & sh["finite"]
            fit_kw = dict(accel_sigma_m_s2=cfg.thighless_accel_sigma_m_s2,
                          qdd_sigma_rad_s2=cfg.thighless_qdd_sigma_rad_s2,
                          anchor_sigma_rad=np.radians(cfg.thighless_anchor_sigma_deg))

            def measurement(sl=slice(None), sh=sh, geo=geo):
                # the shank's heading offset enters one term only: the rest is computed once
                # per range of samples, not once per searched heading
                return HeadingShiftedMeasurement(
                    geo, pelvis_rot=pel["rot"][sl], pelvis_mount=pel["mount"], pelvis_acc=pel["acc"][sl],
                    pelvis_gyro=pel["gyro"][sl], pelvis_sensor_pos_m=pel["pos"],
                    shank_rot=sh["rot"][sl], shank_mount=sh["mount"],
                    shank_acc=sh["acc"][sl], shank_gyro=sh["gyro"][sl], shank_sensor_pos_m=sh["pos"], dt=dt)

            delta, search = 0.0, {}
            if cfg.thighless_heading_search_deg > 0:
                start = int(np.flatnonzero(anchor)[-1]) if anchor is not None and anchor.any() else 0
                stop = min(len(t), start + int(round(cfg.thighless_heading_search_s / dt)))
                sl = slice(max(0, start - int(round(0.5 / dt))), stop)
                anc = None if anchor is None else anchor[sl]
                fits: list[tuple[float, np.ndarray]] = []
                measure_search = measurement(sl)

                def cost(d, anc=anc, geo=geo, valid=valid[sl], fits=fits, measure=measure_search):
                    q, info = fit_knee_angle(geo, measure(d), dt, anchor=anc, valid=valid,
                                             q0=_search_start(fits, d), tolerance_rad=_SEARCH_TOL_RAD,
                                             **fit_kw)
                    fits.append((float(d), q))
                    return info["cost"]

                if sl.stop - sl.start >= 5:
                    tic = _time.perf_counter()
                    found, search = relative_heading(cost, np.radians(cfg.thighless_heading_search_deg))
                    self._add_time("thighless_heading_search", tic)
                    search["found_deg"] = float(np.degrees(found))
                    delta = found if abs(np.degrees(found)) >= cfg.thighless_heading_min_deg else 0.0
            tic = _time.perf_counter()
            q, info = fit_knee_angle(geo, measurement()(delta), dt, anchor=anchor, valid=valid, **fit_kw)
            self._add_time("thighless_knee_fit", tic)
            rot_fix = heading_rotation(-delta)
            femur = thigh_orientation(geo, rot_fix * sh["rot"], q)
            fem_frame = frames.get(f"femur_{side}_imu")
            if fem_frame is not None:
                femur = femur * Rotation.from_quat(frame_in_base(fem_frame)[1], scalar_first=True)
            qf = to_quaternion(femur)
            qf[~valid] = np.nan
            out[side] = qf
            j = labels.index(lab)
            ok = np.all(np.isfinite(quats[:, j]), axis=1)
            quats[ok, j] = to_quaternion(rot_fix * Rotation.from_quat(quats[ok, j], scalar_first=True))
            self.thighless_[side] = {"knee_coordinate": geo.coordinate, "femur_body": geo.femur_body,
                                     "relative_heading_deg": float(np.degrees(delta)),
                                     "heading_search": search, "knee_rad": q, **info}
        return out, quats

    # ------------------------------------------------------------------------------------
    def write(self, path: str | Path, *, report_path: str | Path | None = None,
              header: str | None = None) -> Path:
        """Write the coordinates as a ``.mot`` in degrees (``knee_*_beta`` and translations stay
        SI: pitfall 7) and the report as JSON (``<path stem>_report.json`` by default)."""
        path = Path(path)
        data = to_degrees(self.coordinates_, self.model_)
        rep = self.report_
        text = header or (
            (f"biofatigue ik: OpenSim InverseKinematicsSolver with OrientationsReference, accuracy "
             f"{self.config.accuracy:g}" if rep.get("engine", "opensim") == "opensim" else
             "biofatigue ik: vectorised orientation IK (OpenSim's IMU IK problem, all frames at once)")
            + f", sensors {' '.join(rep['sensors'])}, thigh-less "
            f"{'on (' + ' '.join(sorted(rep['thighless'])) + ')' if rep['thighless'] else 'off'}, "
            f"failed frames {rep['failed_frames']} (NaN rows), locked {len(rep['locked'])} coordinates"
            f" (the model's own locks kept: {' '.join(rep['model_locked_kept']) or 'none'}; freed on "
            f"request: {' '.join(rep['unlocked']) or 'none'})")
        out = write_table(path, data, in_degrees=True, header=text)
        write_json_atomic(report_path or path.with_name(path.stem + "_report.json"), rep)
        return out
