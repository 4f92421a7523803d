"""Inverse dynamics with OpenSim's ``InverseDynamicsSolver``, frame by frame.

Why a direct solver loop and not ``InverseDynamicsTool``: the tool needs files on disk for every
input, has the default-time-range trap of OpenSim 4.6's tools (without an explicit range they
solve only [-inf, 2.0] s, silently), prints
to stdout, and measured 1,100-1,900 frames/s here against ~4,000 frames/s for the loop. Doing the
filtering ourselves also makes it explicit and testable: the coordinates are low-pass filtered
(zero-phase Butterworth, 6 Hz by default as in the ID tool's usual setting), then fitted with an
interpolating quintic spline (the ID tool also differentiates a quintic spline) whose analytic
first and second derivatives give speeds and accelerations. The solver then returns, for each
frame, the generalized forces that produce those accelerations under gravity and the optional
external loads, with every actuator (muscles, coordinate actuators) switched off, as the ID tool
does with its excluded forces.

Sign convention: a positive ``<coordinate>_moment`` acts in the positive direction of the
coordinate (OpenSim's convention), e.g. a positive ``knee_angle_r_moment`` flexes the knee.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.interpolate import make_interp_spline

from biofatigue._opensim import opensim
from biofatigue._threads import one_math_thread
from biofatigue.core.signal import lowpass
from biofatigue.dynamics.base import BaseInverseDynamics
from biofatigue.errors import ValidationError, require_positive
from biofatigue.io import read_table, write_table
from biofatigue.model import load_model

log = logging.getLogger(__name__)

NO_EXTERNAL_LOADS_NOTE = (
    "No external loads were applied (IMU data carry no ground reaction forces): the pelvis "
    "residuals (pelvis_tx/ty/tz_force, pelvis_tilt/list/rotation_moment) carry the body weight "
    "and every ground contact force, so mean pelvis_ty_force is about m g, and joint moments are "
    "those of a body held at the pelvis (stance-phase leg moments lack the ground reaction)."
)


@dataclass(frozen=True)
class InverseDynamicsConfig:
    """Defaults of the inverse-dynamics stage (the one place they are set).

    Attributes
    ----------
    lowpass_hz
        Cut-off of the zero-phase Butterworth low-pass applied to the coordinates before they
        are differentiated; ``None`` disables filtering.
    lowpass_order
        Butterworth order of one pass; the filter runs forward and backward, so the effective
        order is twice this (2 -> the usual 4th-order zero-lag filter).
    external_loads
        OpenSim ``ExternalLoads`` XML file (its data file is named inside); ``None``: none.
    exclude_actuators
        Switch off every actuator (muscles, coordinate actuators) so the result is the net
        generalized force, as the ID tool's default exclusions do.
    max_gap_s
        Longest run of missing (NaN) frames, e.g. frames where IK failed, that is bridged by
        linear interpolation before filtering; longer gaps are an error.
    """

    lowpass_hz: float | None = 6.0
    lowpass_order: int = 2
    external_loads: str | None = None
    exclude_actuators: bool = True
    max_gap_s: float = 0.1

    def __post_init__(self) -> None:
        if isinstance(self.external_loads, PathLike):
            object.__setattr__(self, "external_loads", str(self.external_loads))
        require_positive(self, optional=("lowpass_hz",), non_negative=("max_gap_s",))
        order = self.lowpass_order
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 8:
            raise ValidationError("invalid filter order", column="lowpass_order",
                                  expected="an integer 1..8", actual=order)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


_DEFAULTS = InverseDynamicsConfig()
_UNIFORM_STEP_TOLERANCE = 0.05  # relative deviation of a time step from the median
_SPLINE_DEGREE = 5  # quintic: continuous accelerations (the ID tool's GCVSplineSet degree)


# ---------------------------------------------------------------------------------- helpers
def _coordinate_name(column: str) -> str:
    """``/jointset/hip_r/hip_flexion_r/value`` -> ``hip_flexion_r``; plain names unchanged."""
    if column.startswith("/"):
        parts = [p for p in column.split("/") if p]
        if len(parts) >= 2 and parts[-1] == "value":
            return parts[-2]
        return parts[-1]
    return column


def resolve_model(model: Any) -> Any:
    """An ``opensim.Model`` from a path, a Model (copied, the caller's is not modified) or None.

    ``None`` gives biofatigue's default model (:func:`biofatigue.model.load_model`).

    Parameters
    ----------
    model
        An ``.osim`` path, an ``opensim.Model`` or None.

    Returns
    -------
    opensim.Model
        A new model object (a copy when ``model`` is a Model).

    Raises
    ------
    ValidationError
        A missing or unreadable model file, or ``model`` of another type.
    """
    osim = opensim()
    if model is None:
        return load_model()
    if isinstance(model, (str, PathLike)):
        p = Path(model)
        if not p.is_file():
            raise ValidationError("model file not found", path=p, expected="an OpenSim .osim file",
                                  actual="no such file")
        try:
            return osim.Model(str(p))
        except RuntimeError as exc:
            raise ValidationError(f"OpenSim cannot read this model: {str(exc).strip()[:200]}",
                                  path=p) from None
    if isinstance(model, osim.Model):
        return osim.Model(model)
    raise ValidationError("model must be an .osim path or an opensim.Model",
                          expected="path or opensim.Model", actual=type(model).__name__)


def angle_unit(header: bool | None, given: bool | None, path: Any) -> bool:
    """Whether a motion's rotational coordinates are in degrees, decided explicitly.

    OpenSim reads a file without ``inDegrees`` as radians, which silently turns a motion in
    degrees into torques of thousands of N m. biofatigue therefore needs the header's
    ``inDegrees=yes|no`` or the user's ``--in-degrees yes|no``; with both they must agree.

    Parameters
    ----------
    header
        The file's flag (None: the header does not say).
    given
        The caller's ``in_degrees`` (None: not given).
    path
        The file, for the message.

    Returns
    -------
    bool
        True for degrees.

    Raises
    ------
    ValidationError
        Neither says, or they disagree.
    """
    if header is None:
        if given is None:
            raise ValidationError("the motion's header does not say whether angles are in degrees",
                                  path=path, column="inDegrees",
                                  expected="inDegrees=yes|no in the header, or --in-degrees yes|no",
                                  actual="absent")
        return bool(given)
    if given is not None and bool(given) != bool(header):
        raise ValidationError("--in-degrees contradicts the motion's header", path=path,
                              column="inDegrees", expected=f"inDegrees={'yes' if header else 'no'}",
                              actual=f"--in-degrees {'yes' if given else 'no'}")
    return bool(header)


def _motion_frame(motion: Any, in_degrees: bool | None) -> tuple[pd.DataFrame, bool, str]:
    """(DataFrame with the file's values, whether rotational columns are in degrees, source)."""
    if isinstance(motion, (str, PathLike)):
        table = read_table(motion)
        degrees = angle_unit(table.in_degrees, in_degrees, motion)
        return table.data, degrees, Path(motion).name  # name only: outputs independent of location
    if isinstance(motion, pd.DataFrame):
        return motion, bool(in_degrees), "DataFrame"
    if hasattr(motion, "data") and hasattr(motion, "in_degrees"):
        degrees = angle_unit(motion.in_degrees, in_degrees, "Table")
        return motion.data, degrees, "Table"
    raise ValidationError("motion must be a .mot/.sto path, a Table or a DataFrame",
                          expected="path, Table or DataFrame", actual=type(motion).__name__)


def _fill_gaps(values: np.ndarray, time_s: np.ndarray, max_gap_s: float, names: list[str],
               source: str) -> np.ndarray:
    """Bridge interior NaN runs no longer than ``max_gap_s`` linearly; indices of filled rows."""
    bad = ~np.isfinite(values).all(axis=1)
    if not bad.any():
        return np.zeros(0, dtype=int)
    idx = np.flatnonzero(bad)
    if bad[0] or bad[-1]:
        row = int(idx[0])
        raise ValidationError("motion starts or ends with missing (NaN) frames", path=source,
                              line=None, column=names[int(np.flatnonzero(~np.isfinite(values[row]))[0])],
                              expected="finite first and last frames", actual=f"NaN at row {row}")
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    for run in runs:
        span = time_s[run[-1] + 1] - time_s[run[0] - 1]
        if span > max_gap_s + 1e-12:
            raise ValidationError("gap of missing (NaN) frames too long to interpolate", path=source,
                                  expected=f"<= {max_gap_s} s", actual=f"{span:.3f} s from t = "
                                  f"{time_s[run[0]]:.4f} s (rows {int(run[0])}-{int(run[-1])})")
    good = ~bad
    for j in range(values.shape[1]):
        values[bad, j] = np.interp(time_s[bad], time_s[good], values[good, j])
    return idx


def smooth_derivatives(time_s: np.ndarray, values: np.ndarray, lowpass_hz: float | None = _DEFAULTS.lowpass_hz,
                       lowpass_order: int = _DEFAULTS.lowpass_order, *, source: Any = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Filtered values and their first and second time derivatives, as inverse dynamics takes them.

    The (T, C) ``values`` are low-passed (:func:`lowpass`, skipped when ``lowpass_hz`` is None),
    then a quintic interpolating spline through them is differentiated.

    Parameters
    ----------
    time_s
        (T,) frame times (s).
    values
        (T, C) values per frame (e.g. coordinates).
    lowpass_hz
        Low-pass cut-off (Hz); None: no filtering.
    lowpass_order
        Butterworth filter order.
    source
        The file the values come from, for messages.

    Returns
    -------
    values, first, second
        (T, C) each: the filtered values and their first and second time derivatives (per s, per s^2).

    Raises
    ------
    ValidationError
        Filtering asked for on non-uniformly sampled frames (``source`` names the file).
    """
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if lowpass_hz is not None:
        dt = np.diff(time_s)
        # Timestamps printed with few decimals jitter by a rounding unit (DUO-GAIT's 1e-5 s
        # at 128 Hz is 0.13 %); a dropped sample (a 100 % step) is what this catches.
        if np.max(np.abs(dt - np.median(dt))) > _UNIFORM_STEP_TOLERANCE * np.median(dt):
            raise ValidationError("low-pass filtering needs uniformly sampled frames", path=source,
                                  column="time", expected=f"constant step {np.median(dt):.6g} s",
                                  actual=f"steps from {dt.min():.6g} to {dt.max():.6g} s")
        values = lowpass(values, 1.0 / float(np.median(dt)), float(lowpass_hz), int(lowpass_order))

    spline = make_interp_spline(time_s, values, k=_SPLINE_DEGREE, axis=0)
    return values, spline.derivative(1)(time_s), spline.derivative(2)(time_s)


def external_loads_info(xml_path: str | PathLike, t0_s: float, t1_s: float,
                        model: Any | None = None) -> dict[str, Any]:
    """Validate an ``ExternalLoads`` XML and its data file for a motion over [t0_s, t1_s].

    Checks: the XML exists and OpenSim reads it; its data file exists (relative names are
    resolved against the XML's folder, as OpenSim does); every force's columns are in it; the
    bodies exist in ``model`` (when given); the data's time range covers the motion's.

    Parameters
    ----------
    xml_path
        An OpenSim ``ExternalLoads`` ``.xml`` file.
    t0_s, t1_s
        First and last time of the motion (s).
    model
        ``opensim.Model`` whose bodies the forces must be applied to; None skips that check.

    Returns
    -------
    dict
        ``xml`` and ``data_file`` (absolute paths), ``forces`` (names), ``time_range_s``.

    Raises
    ------
    ValidationError
        Naming the file, the force or column, and expected vs actual.
    """
    osim = opensim()
    xml = Path(xml_path).resolve()
    if not xml.is_file():
        raise ValidationError("external loads file not found", path=xml_path,
                              expected="an OpenSim ExternalLoads .xml file", actual="no such file")
    try:
        loads = osim.ExternalLoads(str(xml), True)
    except RuntimeError as exc:
        raise ValidationError(f"OpenSim cannot read these external loads: {str(exc).strip()[:200]}",
                              path=xml) from None
    data_name = loads.getDataFileName()
    if not data_name:
        raise ValidationError("external loads name no data file", path=xml, column="datafile",
                              expected="a .mot/.sto file name", actual="empty")
    data_path = Path(data_name)
    if not data_path.is_absolute():
        data_path = (xml.parent / data_path).resolve()
    if not data_path.is_file():
        raise ValidationError("external loads data file not found", path=xml, column="datafile",
                              expected="an existing .mot/.sto file", actual=str(data_path))

    data = read_table(data_path).data
    columns = set(map(str, data.columns))
    forces = []
    for i in range(loads.getSize()):
        force = loads.get(i)
        forces.append(force.getName())
        for prop in ("force_identifier", "point_identifier", "torque_identifier"):
            # optional properties: reading an unset one throws, so check its size first
            if not force.hasProperty(prop) or force.getPropertyByName(prop).size() == 0:
                continue
            ident = getattr(force, "get_" + prop)()
            if not ident:
                continue
            wanted = [ident + axis for axis in ("x", "y", "z")]
            missing = [w for w in wanted if w not in columns]
            if missing:
                raise ValidationError(f"external force '{force.getName()}' needs columns missing "
                                      "from the data file", path=data_path, column=missing[0],
                                      expected=", ".join(wanted), actual="absent")
        if model is not None:
            body = force.get_applied_to_body()
            if not model.getBodySet().contains(body):
                raise ValidationError(f"external force '{force.getName()}' is applied to a body "
                                      "the model does not have", path=xml, column="applied_to_body",
                                      expected="a body of the model", actual=body)
    t = data.index.to_numpy(dtype=float)
    tol = 1e-9 * max(1.0, abs(t1_s))
    if len(t) == 0 or t[0] > t0_s + tol or t[-1] < t1_s - tol:
        raise ValidationError("external loads do not cover the motion's time range", path=data_path,
                              expected=f"[{t0_s:g}, {t1_s:g}] s or wider",
                              actual=f"[{t[0]:g}, {t[-1]:g}] s" if len(t) else "no rows")
    return {"xml": str(xml), "data_file": str(data_path), "forces": forces,
            "time_range_s": [float(t[0]), float(t[-1])]}


def _coupler_functions(model: Any) -> dict[str, tuple[str, Any]]:
    """dependent coordinate -> (independent coordinate, OpenSim function) of 1-D couplers."""
    osim = opensim()
    out = {}
    cset = model.getConstraintSet()
    for i in range(cset.getSize()):
        cc = osim.CoordinateCouplerConstraint.safeDownCast(cset.get(i))
        if cc is None:
            continue
        indep = cc.getIndependentCoordinateNames()
        if indep.getSize() == 1:
            out[cc.getDependentCoordinateName()] = (indep.get(0), cc.getFunction())
    return out


def _frame_times(frame: pd.DataFrame, source: str) -> np.ndarray:
    """The motion's frame times (s), checked: enough frames, strictly increasing."""
    time_s = np.asarray(frame.index, dtype=float)
    n = len(time_s)
    if n < _SPLINE_DEGREE + 1:
        raise ValidationError("motion too short for inverse dynamics", path=source,
                              expected=f">= {_SPLINE_DEGREE + 1} frames", actual=f"{n} frames")
    if not np.all(np.diff(time_s) > 0):
        row = int(np.flatnonzero(np.diff(time_s) <= 0)[0]) + 1
        raise ValidationError("time is not strictly increasing", path=source, column="time",
                              expected=f"t > {time_s[row - 1]}", actual=f"t = {time_s[row]} (row {row})")
    return time_s


def _columns_by_coordinate(frame: pd.DataFrame, names: list[str], motion_type: dict[str, Any],
                           source: str) -> dict[str, Any]:
    """coordinate name -> the motion's column holding it; other columns are logged and ignored."""
    by_name = {}
    for col in frame.columns:
        nm = _coordinate_name(str(col))
        if nm in motion_type:
            by_name[nm] = col
    ignored = [str(c) for c in frame.columns if _coordinate_name(str(c)) not in motion_type]
    if not by_name:
        raise ValidationError("motion has no column named after a model coordinate", path=source,
                              expected=f"some of {names[:6]}...", actual=list(map(str, frame.columns))[:6])
    if ignored:
        log.warning("%s: columns that are not coordinates of the model were ignored: %s",
                    source, ", ".join(ignored))
    return by_name


def _check_required(missing: list[str], wanted: set[str], coords: Any, names: list[str],
                    couplers: dict[str, tuple[str, Any]], by_name: dict[str, Any], source: str) -> None:
    """Refuse a motion lacking a required coordinate that the model neither locks nor couples."""
    free = [nm for nm in missing if nm in wanted
            and not coords.get(names.index(nm)).getDefaultLocked()
            and not (nm in couplers and couplers[nm][0] in by_name)]
    if free:
        raise ValidationError(
            "the motion lacks gait coordinates the model leaves free (their torques "
            "would be those of the default pose)", path=source, column=free[0],
            expected="a column for each pelvis, leg and lumbar coordinate the model does "
                     "not lock or couple",
            actual=f"{len(free)} missing: {', '.join(free[:5])}{', ...' if len(free) > 5 else ''}")


def _coupled_values(function: Any, independent: np.ndarray) -> np.ndarray:
    """A coupler's OpenSim function evaluated at every value of its independent coordinate."""
    osim = opensim()
    arg = osim.Vector(1, 0.0)
    col = np.empty(len(independent))
    for i in range(len(independent)):
        arg.set(0, float(independent[i]))
        col[i] = function.calcValue(arg)
    return col


# ---------------------------------------------------------------------------------- the stage
class InverseDynamics(BaseInverseDynamics):
    """Net joint moments and residual forces of a motion, with OpenSim's ID solver.

    Parameters
    ----------
    config
        :class:`InverseDynamicsConfig` (its defaults when None).
    **overrides
        Fields of :class:`InverseDynamicsConfig` that replace those of ``config``
        (``InverseDynamics(lowpass_hz=None)``); the result is validated by the config.

    Attributes
    ----------
    forces_
        DataFrame indexed by time (s): ``<coordinate>_moment`` (N m) / ``<coordinate>_force``
        (N) for every coordinate of the model, in the model's coordinate order.
    coordinates_
        The motion used, in radians / m, after gap filling and filtering (DataFrame).
    speeds_, accelerations_
        Their first and second time derivatives (DataFrames).
    header_, metadata_
        Text and ``key=value`` entries for the output file; ``header_`` states the external-load
        assumption.
    missing_coordinates_
        Model coordinates absent from the motion (held at their default value, or computed from
        their coupler constraint for coupled coordinates such as ``knee_angle_r_beta``).
    interpolated_frames_
        Row indices of missing frames that were bridged by interpolation.
    external_loads_
        :func:`external_loads_info` of the external loads, or ``None``.
    timings_s_, frames_per_s_
        Wall time per step (s) and solver throughput.

    Examples
    --------
    >>> id_ = InverseDynamics().run("ik.mot", "model.osim")  # doctest: +SKIP
    >>> id_.write("id.sto")  # doctest: +SKIP
    """

    def __init__(self, config: InverseDynamicsConfig | None = None, **overrides: Any) -> None:
        config = config if config is not None else _DEFAULTS
        if not isinstance(config, InverseDynamicsConfig):
            raise ValidationError("the inverse-dynamics configuration must be an InverseDynamicsConfig",
                                  column="config",
                                  expected="InverseDynamicsConfig or None (the model is an argument of run)",
                                  actual=type(config).__name__)
        # only the stage's own fields: a subclass (the pipeline's step parameters) carries more
        own = {f.name: getattr(config, f.name) for f in fields(InverseDynamicsConfig)}
        unknown = sorted(set(overrides) - set(own))
        if unknown:
            raise ValidationError("unknown inverse-dynamics setting", column=unknown[0],
                                  expected=f"one of {sorted(own)}", actual=unknown[0])
        self.config = InverseDynamicsConfig(**{**own, **overrides})

    # -- preparing the model ------------------------------------------------------------------
    def _prepare_model(self, model: Any, t0_s: float, t1_s: float):
        osim = opensim()
        model = resolve_model(model)
        if self.config.exclude_actuators:
            forces = model.updForceSet()
            for i in range(forces.getSize()):
                if osim.Actuator.safeDownCast(forces.get(i)) is not None:
                    forces.get(i).set_appliesForce(False)
        info = None
        if self.config.external_loads is not None:
            info = external_loads_info(self.config.external_loads, t0_s, t1_s, model)
            loads = osim.ExternalLoads(info["xml"], True)
            loads.setDataFileName(info["data_file"])  # absolute: independent of the cwd
            model.addModelComponent(loads)
        state = model.initSystem()
        return model, state, info

    # -- the action ---------------------------------------------------------------------------
    @one_math_thread()
    def run(self, motion: Any, model: Any = None, *, in_degrees: bool | None = None,
            accelerations: pd.DataFrame | None = None,
            required_coordinates: Iterable[str] | None = None) -> InverseDynamics:
        """Compute generalized forces for every frame of ``motion``.

        Parameters
        ----------
        motion
            IK output: a ``.mot``/``.sto`` path (its ``inDegrees`` flag is honoured; the coupled
            ``knee_*_beta`` columns stay in radians: OpenSim converts only rotational coordinates), a
            :class:`biofatigue.io.Table`, or a time-indexed DataFrame (radians unless
            ``in_degrees=True``). Column names are coordinate names or full coordinate paths.
        model
            The (subject-scaled) model the motion belongs to: an ``.osim`` path, an
            ``opensim.Model`` (copied, the caller's is not modified) or ``None`` for biofatigue's
            default model.
        in_degrees
            Whether the motion's angles are in degrees. Needed for a file or Table whose header
            has no ``inDegrees`` flag (:func:`angle_unit`; there is no silent default); must agree
            with the flag where there is one. For a DataFrame, None means radians.
        accelerations
            Measured second derivatives (rad/s^2, m/s^2) that replace the motion's for some
            coordinates: a DataFrame with coordinate-name columns and one row per motion frame.
            Used for the pelvis translations, which IMU IK cannot observe but the sacrum
            accelerometer measures (:func:`body_origin_acceleration`). They are low-pass filtered
            like the coordinates.
        required_coordinates
            Refuse a motion that lacks one of these coordinates where the model leaves it free
            (not locked by default, not following a coupler): its torques would be those of a
            default pose, not of the motion. ``biofatigue id`` passes the gait coordinates
            (:data:`biofatigue.consts.DEFAULT_MOTION_COORDINATES`: pelvis, legs, lumbar); other
            absent coordinates (e.g. arms) keep their default value, as the header says.

        Returns
        -------
        self
        """
        timings: dict[str, float] = {}
        tic = time.perf_counter()
        frame, degrees, source = _motion_frame(motion, in_degrees)
        time_s = _frame_times(frame, source)
        osim_model, state, ext_info = self._prepare_model(model, float(time_s[0]), float(time_s[-1]))
        timings["model_s"] = time.perf_counter() - tic

        coords = osim_model.getCoordinateSet()
        names = [coords.get(i).getName() for i in range(coords.getSize())]
        motion_type = {nm: coords.get(i).getMotionType() for i, nm in enumerate(names)}
        by_name = _columns_by_coordinate(frame, names, motion_type, source)
        q, missing, filled = self._coordinates(frame, time_s, by_name, degrees, osim_model, names,
                                               motion_type, required_coordinates, source)
        timings["read_s"] = time.perf_counter() - tic - timings["model_s"]

        tic = time.perf_counter()
        q, qd, qdd = self._derivatives(time_s, q, accelerations, names, source)
        timings["filter_s"] = time.perf_counter() - tic

        tic = time.perf_counter()
        tau = self._solve(osim_model, state, coords, names, time_s, q, qd, qdd)
        timings["solve_s"] = time.perf_counter() - tic

        self._store_results(time_s, names, motion_type, q, qd, qdd, tau)
        self.missing_coordinates_ = missing
        self.in_degrees_ = bool(degrees)
        self.interpolated_frames_ = [int(i) for i in filled]
        self.external_loads_ = ext_info
        self.timings_s_ = timings
        self.frames_per_s_ = len(time_s) / timings["solve_s"] if timings["solve_s"] > 0 else float("inf")
        self.header_, self.metadata_ = self._describe(source, osim_model, missing, filled)
        return self

    # -- the steps of run ---------------------------------------------------------------------
    def _coordinates(self, frame, time_s, by_name, degrees, model, names, motion_type,
                     required_coordinates, source):
        """(T, C) coordinates in the model's order (radians / m), missing names, filled rows.

        Coordinates the motion has are gap-filled and converted to radians; absent ones follow
        their coupler (coupled coordinates) or keep their default value.
        """
        osim = opensim()
        coords = model.getCoordinateSet()
        n = len(time_s)
        present = [nm for nm in names if nm in by_name]
        values = frame[[by_name[nm] for nm in present]].to_numpy(dtype=float, copy=True)
        filled = _fill_gaps(values, time_s, self.config.max_gap_s, present, source)
        if degrees:
            rot = [j for j, nm in enumerate(present) if motion_type[nm] == osim.Coordinate.Rotational]
            values[:, rot] = np.deg2rad(values[:, rot])

        q = np.empty((n, len(names)))
        couplers = _coupler_functions(model)
        missing = [nm for nm in names if nm not in by_name]
        if required_coordinates is not None:
            _check_required(missing, set(required_coordinates), coords, names, couplers, by_name, source)
        for j, nm in enumerate(present):
            q[:, names.index(nm)] = values[:, j]
        for nm in missing:
            k = names.index(nm)
            if nm in couplers and couplers[nm][0] in by_name:
                indep, fn = couplers[nm]
                q[:, k] = _coupled_values(fn, q[:, names.index(indep)])
            else:
                q[:, k] = coords.get(k).getDefaultValue()
        return q, missing, filled

    def _derivatives(self, time_s, q, accelerations, names, source):
        """Filtered coordinates, speeds and accelerations; measured accelerations replace some."""
        cfg = self.config
        q, qd, qdd = smooth_derivatives(time_s, q, cfg.lowpass_hz, cfg.lowpass_order, source=source)
        replaced = self._measured_accelerations(accelerations, names, len(time_s), source)
        if replaced:
            cols = list(replaced)
            measured = np.column_stack([replaced[c] for c in cols])
            if cfg.lowpass_hz is not None:
                measured = lowpass(measured, 1.0 / float(np.median(np.diff(time_s))),
                                   float(cfg.lowpass_hz), int(cfg.lowpass_order))
            for j, c in enumerate(cols):
                qdd[:, names.index(c)] = measured[:, j]
        self.measured_accelerations_ = list(replaced)
        return q, qd, qdd

    def _solve(self, model, state, coords, names, time_s, q, qd, qdd) -> np.ndarray:
        """(T, C) generalized forces of every frame, from OpenSim's InverseDynamicsSolver."""
        osim = opensim()
        n = len(time_s)
        # Where each coordinate sits in the state's Q and U vectors (mobility order).
        q_index, u_index = self._state_indices(model, state, coords, names)
        nu = state.getNU()
        q_state = np.asarray(state.getQ().to_numpy(), dtype=float)
        solver = osim.InverseDynamicsSolver(model)
        tau = np.empty((n, len(names)))
        # Whole state vectors per frame (numpy -> SimTK::Vector in one call): far fewer SWIG
        # round trips than setting coordinates one by one.
        q_rows = np.tile(q_state, (n, 1))
        q_rows[:, q_index] = q
        u_rows = np.zeros((n, nu))
        u_rows[:, u_index] = qd
        udot_rows = np.zeros((n, nu))
        udot_rows[:, u_index] = qdd
        from_mat = osim.Vector.createFromMat
        for i in range(n):
            state.setTime(float(time_s[i]))
            state.setQ(from_mat(q_rows[i]))
            state.setU(from_mat(u_rows[i]))
            tau[i] = solver.solve(state, from_mat(udot_rows[i])).to_numpy()[u_index]
        return tau

    def _store_results(self, time_s, names, motion_type, q, qd, qdd, tau) -> None:
        """The time-indexed result tables, named as OpenSim's ID tool names them."""
        osim = opensim()
        # _moment for rotational coordinates, _force for the rest (translations and coupled
        # coordinates such as knee_angle_r_beta).
        columns = [nm + ("_moment" if motion_type[nm] == osim.Coordinate.Rotational else "_force")
                   for nm in names]
        index = pd.Index(time_s, name="time")
        self.forces_ = pd.DataFrame(tau, index=index, columns=columns)
        self.coordinates_ = pd.DataFrame(q, index=index, columns=names)
        self.speeds_ = pd.DataFrame(qd, index=index, columns=names)
        self.accelerations_ = pd.DataFrame(qdd, index=index, columns=names)

    @staticmethod
    def _measured_accelerations(acc, names, n, source) -> dict[str, np.ndarray]:
        if acc is None:
            return {}
        if not isinstance(acc, pd.DataFrame):
            raise ValidationError("accelerations must be a DataFrame", column="accelerations",
                                  expected="DataFrame with coordinate columns", actual=type(acc).__name__)
        unknown = [str(c) for c in acc.columns if c not in names]
        if unknown:
            raise ValidationError("accelerations for coordinates the model does not have",
                                  column=unknown[0], expected=f"some of {names[:6]}...", actual=unknown)
        if len(acc) != n:
            raise ValidationError("accelerations do not match the motion's frames", path=source,
                                  column="accelerations", expected=f"{n} rows", actual=f"{len(acc)} rows")
        values = acc.to_numpy(dtype=float)
        if not np.isfinite(values).all():
            row = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
            raise ValidationError("accelerations contain NaN or inf", column="accelerations",
                                  expected="finite values", actual=f"row {row}")
        return {str(c): values[:, j] for j, c in enumerate(acc.columns)}

    @staticmethod
    def _state_indices(model, state, coords, names):
        """Q and U slots of each coordinate, found by writing distinct values into a state copy.

        Clamping and locks are lifted on the copy only, so out-of-range probe values stick.
        """
        osim = opensim()
        probe = osim.State(state)
        for i in range(len(names)):
            c = coords.get(i)
            c.setClamped(probe, False)
            c.setLocked(probe, False)
        for i in range(len(names)):
            c = coords.get(i)
            c.setValue(probe, 1000.0 + i, False)
            c.setSpeedValue(probe, 1000.0 + i)
        qs = probe.getQ().to_numpy()
        us = probe.getU().to_numpy()
        q_index, u_index = [], []
        for i, nm in enumerate(names):
            qi = np.flatnonzero(np.isclose(qs, 1000.0 + i))
            ui = np.flatnonzero(np.isclose(us, 1000.0 + i))
            if len(qi) != 1 or len(ui) != 1:
                raise ValidationError("cannot locate a coordinate in the model's state (joints with "
                                      "quaternion or coupled mobilities are not supported)",
                                      column=nm, expected="one Q and one U slot",
                                      actual=f"{len(qi)} Q and {len(ui)} U slots")
            q_index.append(int(qi[0]))
            u_index.append(int(ui[0]))
        return np.asarray(q_index), np.asarray(u_index)

    def _describe(self, source, model, missing, filled) -> tuple[str, dict[str, str]]:
        cfg = self.config
        filt = ("none (coordinates differentiated unfiltered)" if cfg.lowpass_hz is None else
                f"{float(cfg.lowpass_hz):g} Hz zero-phase Butterworth (order {cfg.lowpass_order} "
                "forward and backward)")
        lines = [
            "Inverse dynamics: OpenSim InverseDynamicsSolver, biofatigue.dynamics.InverseDynamics",
            f"motion: {source}",
            f"model: {model.getName()} (mass {model.getTotalMass(model.getWorkingState()):.3f} kg)"
            if model.hasSystem() else f"model: {model.getName()}",
            f"low-pass: {filt}; derivatives of a quintic interpolating spline",
            "actuators excluded (net generalized forces)" if cfg.exclude_actuators else
            "actuators included as in the model",
            "units: N m for _moment columns, N for _force columns",
        ]
        if cfg.external_loads is None:
            has_pelvis = model.getCoordinateSet().contains("pelvis_ty")
            lines.append(NO_EXTERNAL_LOADS_NOTE if has_pelvis else "No external loads were applied.")
        else:
            lines.append(f"external loads: {cfg.external_loads}")
        if missing:
            lines.append("coordinates not in the motion (default value or coupler): " + ", ".join(missing))
        if len(filled):
            lines.append(f"{len(filled)} missing frames bridged by linear interpolation")
        if self.measured_accelerations_:
            lines.append("accelerations measured, not differentiated, for: "
                         + ", ".join(self.measured_accelerations_))
        meta = {
            "external_loads": "none" if cfg.external_loads is None else Path(cfg.external_loads).name,
            "lowpass_hz": "none" if cfg.lowpass_hz is None else f"{float(cfg.lowpass_hz):g}",
        }
        return "\n".join(line.replace("=", "-") for line in lines), meta

    def write(self, path: str | PathLike) -> Path:
        """Write ``forces_`` as an OpenSim ``.sto`` (header states the assumptions), atomically."""
        if not hasattr(self, "forces_"):
            raise ValidationError("run() has not been called", expected="run() first",
                                  actual="no results")
        return write_table(path, self.forces_, in_degrees=False, metadata=self.metadata_,
                           header=self.header_)
