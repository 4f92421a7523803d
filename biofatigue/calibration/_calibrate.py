"""Orientation preparation and OpenSense calibration (IMUPlacer on a static-window mean)."""

from __future__ import annotations

import logging
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biofatigue._opensim import opensim
from biofatigue.core.imu import check_sensor_signals
from biofatigue.model import frame_in_base, offset_frames, write_model, load_model
from biofatigue.calibration._heading import (
    correction_for_heading,
    heading_from_base_axis,
    walking_heading,
)
from biofatigue.core.rotations import (
    angular_velocity_from_quaternions,
    axis_vector,
    euler_xyz_rotation,
    mean_quaternion,
    to_quaternion,
    to_rotation,
    twist_angle_rad,
)
from biofatigue.calibration._static import check_window, detect_static_window
from biofatigue.core.stage import Stage
from biofatigue.errors import ValidationError, require_positive
from biofatigue.provenance import write_json_atomic
from biofatigue.io import OrientationTable, write_orientations

log = logging.getLogger(__name__)

#: Physilog / DUO-GAIT Earth frame is z up; OpenSim ground is y up: the usual OpenSense rotation.
PHYSILOG_SENSOR_TO_OPENSIM_RAD: tuple[float, float, float] = (-np.pi / 2, 0.0, 0.0)

HEADING_METHODS = ("auto", "walking", "base_axis", "none")
DRIFT_REFERENCES = ("none", "first_segment")
#: The drift report's lists of sensors whose drift was left as it was, and why.
DRIFT_LEFT_AS_IS = {"not_realigned": "moved, or another pose", "no_finite_sample": "no finite sample in a static window",
                    "not_in_reference": "not in the reference segment"}
_WRITER_KEYS = ("DataType", "version", "OpenSimVersion", "inDegrees", "nRows", "nColumns", "header")


@dataclass
class CalibrationConfig:
    """Settings of :class:`ImuCalibration` (every default in one place).

    Attributes
    ----------
    sensor_to_opensim_rad
        Body-fixed X-Y-Z rotation from the sensors' Earth frame to OpenSim ground, as OpenSense's
        ``sensor_to_opensim_rotations``. Default -90 deg about X (z-up Earth -> y-up ground).
    calibration_window_s
        ``(t0, t1)`` in s of standing still in the model's default pose; ``None`` = detected.
    heading_method
        ``walking``: ground x = direction of travel over the first straight walk (foot-sensor
        trajectories with zero-velocity updates; needs foot accelerations); ``base_axis``: the
        base sensor's axis projected on the horizontal plane; ``none``: no heading correction;
        ``auto``: ``base_axis`` where a ``base_imu`` is given, else ``walking`` where foot
        accelerations exist (falling back to ``none``, logged and reported, when the trial has
        no walk after the static window), else ``none`` (logged).
    base_imu, base_heading_axis
        Base sensor label and its forward axis (``x``, ``-z``, ...) for ``base_axis``.
    foot_labels
        Foot sensors for ``walking``.
    static_*
        Static-window detection: every sensor's angular rate (smoothed over ``static_smoothing_s``)
        below ``static_threshold_rad_s`` for ``static_min_duration_s``, starting within
        ``static_search_s``; ``static_margin_s`` dropped at its end; at most
        ``static_max_duration_s`` used.
    heading_*, zupt_*
        Walking-direction heading: strides within ``heading_duration_s`` after the window, until
        a turn of ``heading_max_turn_deg``; stance = angular rate below ``zupt_gyro_rad_s`` (or
        1.2 x the walk's 20th percentile, whichever is larger) and specific force within
        ``zupt_acc_tolerance_m_s2`` of g.
    drift_reference
        ``first_segment``: a later segment of one continuous recording (DUO-GAIT's fatigued
        walk, cut from the visit's recording after the control walk) gets each sensor's
        Earth-frame heading drift since the recording's first segment removed before calibrating
        (measured between the two static windows; :meth:`ImuCalibration.run`'s ``reference``,
        which the pipeline step supplies); ``none``: every segment calibrated on its own, as
        OpenSense does.
    drift_pose_tolerance_deg
        A sensor whose two static orientations differ by more than this beyond a turn about the
        vertical (tilted: the poses differ, or it was moved) is left as it is, and listed; the
        base sensor beyond it: no drift is removed. A sensor turned about the vertical between
        the segments (a strap slipping about the shank, a foot placed at another angle) cannot
        be told from drift: the reference assumes the sensors were not moved.
    drift_base_imu
        The sensor the others' drift is measured against (the heading then takes up its own).
    """

    sensor_to_opensim_rad: tuple[float, float, float] = PHYSILOG_SENSOR_TO_OPENSIM_RAD
    calibration_window_s: tuple[float, float] | None = None
    heading_method: str = "auto"
    base_imu: str | None = None
    base_heading_axis: str = "x"
    foot_labels: tuple[str, ...] = ("calcn_r_imu", "calcn_l_imu")
    static_threshold_rad_s: float = 0.15
    static_min_duration_s: float = 0.5
    static_max_duration_s: float = 3.0
    static_search_s: float = 10.0
    static_smoothing_s: float = 0.25
    static_margin_s: float = 0.25
    heading_duration_s: float = 8.0
    heading_max_turn_deg: float = 30.0
    heading_min_stride_m: float = 0.3
    zupt_gyro_rad_s: float = 0.6
    zupt_acc_tolerance_m_s2: float = 1.5
    zupt_smoothing_s: float = 0.05
    drift_reference: str = "none"
    drift_pose_tolerance_deg: float = 5.0
    drift_base_imu: str = "pelvis_imu"

    def __post_init__(self) -> None:
        if self.drift_reference not in DRIFT_REFERENCES:
            raise ValidationError("unknown drift reference", column="drift_reference",
                                  expected=" | ".join(DRIFT_REFERENCES), actual=self.drift_reference)
        if self.heading_method not in HEADING_METHODS:
            raise ValidationError("unknown heading method", column="heading_method",
                                  expected=" | ".join(HEADING_METHODS), actual=self.heading_method)
        axis_vector(self.base_heading_axis)  # x, y, z, -x, -y or -z: refused here, not after the work
        require_positive(self, "static_threshold_rad_s", "static_min_duration_s",
                         "static_max_duration_s", "static_search_s",
                         "heading_duration_s", "heading_max_turn_deg", "zupt_gyro_rad_s",
                         "zupt_acc_tolerance_m_s2", "drift_pose_tolerance_deg",
                         non_negative=("static_margin_s", "heading_min_stride_m",
                                       "static_smoothing_s", "zupt_smoothing_s"))  # 0: no smoothing


@dataclass
class CalibrationResult:
    """What calibration found (also written as ``calibration.json``)."""

    window_s: tuple[float, float]
    window_detected: bool
    heading_method: str
    heading_deg: float
    heading_details: dict[str, Any] = field(default_factory=dict)
    sensor_to_opensim_rad: tuple[float, float, float] = PHYSILOG_SENSOR_TO_OPENSIM_RAD
    offsets: dict[str, dict[str, Any]] = field(default_factory=dict)
    not_calibrated: list[str] = field(default_factory=list)
    #: The window as given (None when detected); differs from ``window_s`` when it reached
    #: beyond the data and was clipped to it (``window_clipped``).
    window_requested_s: tuple[float, float] | None = None
    window_clipped: bool = False
    #: Earth-frame heading drift removed per sensor before calibrating (``reference`` given):
    #: reference window, drift about the vertical relative to the base sensor's (deg), the
    #: two static orientations' difference beyond it (deg), sensors left as they were.
    drift_realignment: dict[str, Any] | None = None


def _rotate_finite(rotation, quaternions: np.ndarray) -> np.ndarray:
    """``rotation * q`` (applied on the left) for every finite (..., 4) quaternion; NaN rows stay NaN."""
    flat = quaternions.reshape(-1, 4)
    finite = np.all(np.isfinite(flat), axis=1)
    out = np.full_like(flat, np.nan)
    out[finite] = to_quaternion(rotation * to_rotation(flat[finite]))
    return out.reshape(quaternions.shape)


def _as_model(model: Any) -> Any:
    osim = opensim()
    if model is None or isinstance(model, (str, Path)):
        return load_model(model)
    return osim.Model(model)  # a copy: the caller's model is not changed


class ImuCalibration(Stage):
    """Rotate sensor orientations into OpenSim ground, correct heading, calibrate the model.

    Parameters
    ----------
    config
        :class:`CalibrationConfig`; defaults fit Physilog / DUO-GAIT data.

    Examples
    --------
    >>> cal = ImuCalibration(CalibrationConfig()).run(table, model_path,   # doctest: +SKIP
    ...                                                      gyro_rad_s=g, acc_m_s2=a)
    >>> cal.model_, cal.orientations_, cal.result_.heading_deg                   # doctest: +SKIP
    """

    def __init__(self, config: CalibrationConfig | None = None) -> None:
        self.config = config or CalibrationConfig()

    # ------------------------------------------------------------------------------------
    def run(self, orientations: Any, model: Any = None, *, gyro_rad_s: np.ndarray | None = None,
                  acc_m_s2: np.ndarray | None = None,
                  reference: tuple[Any, np.ndarray | None] | None = None) -> ImuCalibration:
        """Run the calibration; results in ``model_``, ``orientations_``, ``result_``.

        Parameters
        ----------
        orientations
            :class:`biofatigue.io.OrientationTable` in the sensors' Earth frame.
        model
            An OpenSim model (copied), a ``.osim`` path, or ``None`` for the project's model;
            it should carry ``<body>_imu`` frames at the sensor positions (``load_model``).
        gyro_rad_s, acc_m_s2
            Optional (T, S, 3) sensor-frame gyroscope and specific force, columns in the order of
            ``orientations.labels``: used to find the static window and the walking direction.
        reference
            ``(orientations, gyro_rad_s)`` of an earlier segment of the same recording, starting
            with the same standing pose and the sensors not moved since (DUO-GAIT's control walk
            for its fatigued walk). A magnetometer-free orientation estimate drifts about the
            vertical, differently per sensor; calibrating again absorbs each sensor's drift into
            its offset on the segment, which then turns the segment's motion about a wrong axis.
            With a reference, the drift of each sensor relative to ``drift_base_imu`` between the
            two static windows is removed on the Earth side first (``result_.drift_realignment``).
        """
        cfg = self.config
        t = np.asarray(orientations.time_s, dtype=float)
        labels = list(orientations.labels)
        q_e = np.asarray(orientations.quaternions, dtype=float)
        check_sensor_signals(len(t), labels, gyro_rad_s=gyro_rad_s, acc_m_s2=acc_m_s2)

        q_up = self._to_ground_axes(q_e)
        window, detected, requested, clipped = self._static_window(t, q_up, gyro_rad_s)
        in_window = (t >= window[0]) & (t <= window[1])
        drift = None
        if reference is not None:
            try:
                q_up, drift = self._realign_drift(labels, q_up, in_window, reference)
            except ValidationError as exc:  # e.g. no static window in the reference segment
                log.warning("heading drift not removed: %s", exc)
                drift = {"skipped": str(exc)}
        method, heading, details = self._heading(t, labels, q_up, in_window, gyro_rad_s, acc_m_s2)
        # the whole table pre-rotated: IK itself applies no heading correction
        q_g = _rotate_finite(correction_for_heading(heading), q_up)
        self.orientations_ = self._ground_table(orientations, t, labels, q_g, heading, method)
        calibrated, offsets, skipped = self._place_sensors(model, labels, q_g, in_window, window[0])

        self.model_ = calibrated
        self.window_s_ = window
        self.heading_deg_ = float(np.degrees(heading))
        self.result_ = CalibrationResult(
            window_s=window, window_detected=detected, window_requested_s=requested,
            window_clipped=clipped, heading_method=method,
            heading_deg=self.heading_deg_, heading_details=details,
            sensor_to_opensim_rad=tuple(cfg.sensor_to_opensim_rad), offsets=offsets,
            not_calibrated=skipped, drift_realignment=drift)
        return self

    # -- the steps of run -----------------------------------------------------------------
    def _to_ground_axes(self, q_e: np.ndarray) -> np.ndarray:
        """Earth-frame quaternions rotated into OpenSim ground's axes (sensor-to-OpenSim)."""
        return _rotate_finite(euler_xyz_rotation(self.config.sensor_to_opensim_rad), q_e)

    def _static_window(self, t, q_up, gyro_rad_s, given: bool = True):
        """``(window, detected, requested, clipped)``: the given window (checked) or one detected
        from the angular rates (the gyroscope's, else the orientations' own); ``given=False``:
        always detected (a reference segment's window)."""
        cfg = self.config
        if given and cfg.calibration_window_s is not None:
            window = check_window(t, cfg.calibration_window_s)
            requested = (float(cfg.calibration_window_s[0]), float(cfg.calibration_window_s[1]))
            clipped = window != requested
            if clipped:
                log.warning("calibration window %g:%g s clipped to the data: %.5f:%.5f s",
                            requested[0], requested[1], window[0], window[1])
            return window, False, requested, clipped
        if gyro_rad_s is not None:
            rate = np.asarray(gyro_rad_s, dtype=float)
        else:
            rate = np.stack([angular_velocity_from_quaternions(q_up[:, j], t)
                             for j in range(q_up.shape[1])], axis=1)
        window = detect_static_window(
            t, rate, threshold_rad_s=cfg.static_threshold_rad_s,
            min_duration_s=cfg.static_min_duration_s, max_duration_s=cfg.static_max_duration_s,
            search_s=cfg.static_search_s, smoothing_s=cfg.static_smoothing_s,
            margin_s=cfg.static_margin_s)
        return window, True, None, False

    def _realign_drift(self, labels, q_up, in_window, reference):
        """``(q_up, report)``: each sensor turned about ground vertical by its drift since the
        reference's static window, relative to the base sensor's.

        The sensors' static orientations in the two windows differ by ``Y(h + d_i)`` for the
        same pose and mounting: ``h`` the subject's change of facing direction (shared), ``d_i``
        sensor i's drift about the vertical (its twist about ground y); ``d_i - d_base`` is
        removed from sensor i (``Y(-(d_i - d_base)) q_i``, on the Earth side, where drift acts).
        """
        cfg = self.config
        ref_table, ref_gyro = reference
        t_r = np.asarray(ref_table.time_s, dtype=float)
        ref_labels = list(ref_table.labels)
        q_r = self._to_ground_axes(np.asarray(ref_table.quaternions, dtype=float))
        if ref_gyro is not None:
            check_sensor_signals(len(t_r), ref_labels, gyro_rad_s=ref_gyro)
        ref_window, _, _, _ = self._static_window(t_r, q_r, ref_gyro, given=False)
        in_ref = (t_r >= ref_window[0]) & (t_r <= ref_window[1])
        base = cfg.drift_base_imu
        if base not in labels or base not in ref_labels:
            raise ValidationError("the drift base sensor is missing", column="drift_base_imu",
                                  expected=f"one of {sorted(set(labels) & set(ref_labels))}", actual=base)
        twist, rest, unusable = {}, {}, []
        for lab in labels:
            if lab not in ref_labels:
                continue
            try:
                m_w = mean_quaternion(q_up[in_window, labels.index(lab)])
                m_r = mean_quaternion(q_r[in_ref, ref_labels.index(lab)])
            except ValidationError:  # no finite sample in one of the windows
                if lab == base:
                    raise
                unusable.append(lab)
                continue
            d = to_quaternion(to_rotation(m_w) * to_rotation(m_r).inv())[0]
            twist[lab] = float(twist_angle_rad(d, "y"))  # about ground vertical
            rest[lab] = float(np.degrees((to_rotation(d) * correction_for_heading(twist[lab])).magnitude()[0]))
        if rest[base] > cfg.drift_pose_tolerance_deg:  # every other sensor is aligned to it
            raise ValidationError("the drift base sensor's two static orientations differ beyond a "
                                  "turn about the vertical (moved, or another pose)", column=base,
                                  expected=f"<= {cfg.drift_pose_tolerance_deg:g} deg",
                                  actual=f"{rest[base]:.1f} deg")
        out = q_up.copy()
        yaw_deg, kept = {}, []
        for lab, a in twist.items():
            delta = float(np.angle(np.exp(1j * (a - twist[base]))))
            if lab != base and rest[lab] > cfg.drift_pose_tolerance_deg:
                kept.append(lab)
                log.warning("%s: static orientations differ by %.1f deg beyond a turn about the "
                            "vertical: its drift is not removed", lab, rest[lab])
                continue
            yaw_deg[lab] = float(np.degrees(delta))
            if lab != base:
                j = labels.index(lab)
                out[:, j] = _rotate_finite(correction_for_heading(delta), q_up[:, j])
        report = {"reference_window_s": [float(ref_window[0]), float(ref_window[1])], "base_imu": base,
                  "drift_deg": yaw_deg, "pose_difference_deg": rest, "not_realigned": kept,
                  "no_finite_sample": unusable,
                  "not_in_reference": [lab for lab in labels if lab not in ref_labels]}
        return out, report

    def _heading(self, t, labels, q_up, in_window, gyro_rad_s, acc_m_s2):
        """``(method, heading_rad, details)`` of the configured heading method (``auto`` resolved)."""
        cfg = self.config
        method = cfg.heading_method
        automatic = method == "auto"
        feet = [lab for lab in cfg.foot_labels if lab in labels]
        if method == "auto":
            if cfg.base_imu:  # an explicit base sensor wins (OpenSense-style data)
                method = "base_axis"
            elif acc_m_s2 is not None and feet:
                method = "walking"
            else:
                method = "none"
                log.warning("no foot accelerations and no base IMU: no heading correction")
        if method == "walking":
            return self._walking_heading(t, labels, feet, q_up, in_window, gyro_rad_s, acc_m_s2,
                                         automatic)
        if method == "base_axis":
            if not cfg.base_imu or cfg.base_imu not in labels:
                raise ValidationError("base IMU not in the orientation table", column="base_imu",
                                      expected=f"one of {labels}", actual=cfg.base_imu)
            jb = labels.index(cfg.base_imu)
            heading = heading_from_base_axis(mean_quaternion(q_up[in_window, jb]), cfg.base_heading_axis)
            return method, heading, {"base_imu": cfg.base_imu, "base_heading_axis": cfg.base_heading_axis}
        return method, 0.0, {}

    def _walking_heading(self, t, labels, feet, q_up, in_window, gyro_rad_s, acc_m_s2, automatic):
        """The walking direction's heading; under ``auto`` a trial without a walk falls back to none."""
        cfg = self.config
        if acc_m_s2 is None or not feet:
            raise ValidationError("walking-direction heading needs foot-sensor accelerations",
                                  column="heading_method", expected=f"acc for {cfg.foot_labels}",
                                  actual="missing")
        idx = [labels.index(lab) for lab in feet]
        gyr = (np.asarray(gyro_rad_s)[:, idx] if gyro_rad_s is not None else np.stack(
            [angular_velocity_from_quaternions(q_up[:, j], t) for j in idx], axis=1))
        start = int(np.flatnonzero(in_window)[-1])
        try:
            heading, details = walking_heading(
                t, q_up[:, idx], np.asarray(acc_m_s2)[:, idx], gyr, start,
                duration_s=cfg.heading_duration_s, gyro_threshold_rad_s=cfg.zupt_gyro_rad_s,
                acc_tolerance_m_s2=cfg.zupt_acc_tolerance_m_s2, smoothing_s=cfg.zupt_smoothing_s,
                max_turn_deg=cfg.heading_max_turn_deg, min_stride_m=cfg.heading_min_stride_m)
            details["feet"] = feet
        except ValidationError as exc:
            if not automatic:
                raise
            # e.g. a sit-to-stand segment: no walk to take "forward" from
            log.warning("no heading correction: %s", exc.reason)
            return "none", 0.0, {"fallback": exc.reason}
        return "walking", heading, details

    def _ground_table(self, orientations, t, labels, q_g, heading, method) -> OrientationTable:
        """The orientation table in OpenSim ground, its header saying the rotations applied."""
        cfg = self.config
        # the writer adds DataType/version itself; keep the rest (e.g. DataRate)
        meta = {k: v for k, v in (getattr(orientations, "metadata", {}) or {}).items()
                if k not in _WRITER_KEYS}
        header = "biofatigue calibration: sensor_to_opensim {} rad, heading correction {:.3f} deg ({})".format(
            ",".join(f"{x:.6f}" for x in cfg.sensor_to_opensim_rad), -np.degrees(heading), method)
        return OrientationTable(t, labels, q_g, meta, header)

    @staticmethod
    def _place_sensors(model, labels, q_g, in_window, window_start_s):
        """OpenSim's IMUPlacer on the window's mean orientation of each sensor (not one frame).

        Returns the calibrated model, each calibrated sensor's frame in its body, and the labels
        not calibrated (no ``<body>_imu`` body in the model, or no frame placed).
        """
        osim = opensim()
        base = _as_model(model)
        bodies = base.getBodySet()
        usable = [lab for lab in labels if lab.endswith("_imu") and bodies.contains(lab[:-4])]
        skipped = [lab for lab in labels if lab not in usable]
        if not usable:
            raise ValidationError("no sensor label names a body of the model", column="labels",
                                  expected="<body>_imu, e.g. pelvis_imu", actual=labels)
        means = np.stack([mean_quaternion(q_g[in_window, labels.index(lab)]) for lab in usable])
        with tempfile.TemporaryDirectory(prefix="biofatigue-cal-") as tmp:
            path = Path(tmp) / "calibration_pose.sto"
            _write_pose(path, window_start_s, usable, means)
            placer = osim.IMUPlacer()
            placer.setModel(base)
            placer.set_orientation_file_for_calibration(str(path))
            placer.set_sensor_to_opensim_rotations(osim.Vec3(0.0, 0.0, 0.0))
            try:
                placer.run(False)
            except RuntimeError as exc:
                raise ValidationError(f"OpenSim IMUPlacer failed: {str(exc).strip()[:300]}") from exc
            calibrated = osim.Model(placer.getCalibratedModel())
        calibrated.finalizeConnections()
        calibrated.initSystem()
        frames = offset_frames(calibrated)
        offsets = {}
        for lab in usable:
            if lab not in frames:
                skipped.append(lab)
                continue
            body, q, p = frame_in_base(frames[lab])
            offsets[lab] = {"body": body, "quaternion_wxyz": q.tolist(),
                            "euler_xyz_deg": np.degrees(to_rotation(q)[0].as_euler("XYZ")).tolist(),
                            "position_m": p.tolist()}
        return calibrated, offsets, skipped

    # ------------------------------------------------------------------------------------
    def write(self, folder: str | Path) -> dict[str, Path]:
        """Write ``model.osim``, ``orientations.sto`` and ``calibration.json`` into ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = {"model": write_model(self.model_, folder / "model.osim"),
               "orientations": write_orientations(folder / "orientations.sto", self.orientations_)}
        report = {"config": asdict(self.config), **asdict(self.result_)}
        out["report"] = write_json_atomic(folder / "calibration.json", report)
        return out


def _write_pose(path: Path, time_s: float, labels: list[str], quats: np.ndarray) -> None:
    """A two-row OpenSense table holding one pose (IMUPlacer reads the first row)."""
    osim = opensim()
    table = osim.TimeSeriesTableQuaternion()
    names = osim.StdVectorString()
    for lab in labels:
        names.append(lab)
    table.setColumnLabels(names)
    for dt in (0.0, 0.01):
        row = osim.RowVectorQuaternion(len(labels))
        for i, q in enumerate(quats):
            for k in range(4):
                row.updElt(0, i).set(k, float(q[k]))
        table.appendRow(float(time_s) + dt, row)
    table.addTableMetaDataString("DataRate", "100")
    table.addTableMetaDataString("DataType", "Quaternion")
    osim.STOFileAdapterQuaternion.write(table, str(path))
