"""The step registry: what each pipeline stage can use, its parameters, inputs and outputs.

Each :class:`Step` wraps one stage class of biofatigue (the code that computes lives in the
stage's own folder; here only the glue: which files it reads, which it writes). The parameter
dataclass of a step is the stage's own configuration class wherever it has one, so defaults are
defined once, by the stage.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from biofatigue.calibration import DRIFT_LEFT_AS_IS, CalibrationConfig, ImuCalibration
from biofatigue.core.layout import (  # noqa: F401  (the trial folder's names, used by the steps)
    CALIBRATION_FILE,
    GROUND_ORIENTATIONS_FILE,
    ID_ACCELERATIONS_FILE,
    ID_FILE,
    IK_FAILURES_FILE,
    IK_MODEL_FILE,
    IK_FILE,
    MODEL_FILE,
    ORIENTATIONS_FILE,
    PARAMETERS_FILE,
    STRIDES_FILE,
)
from biofatigue.consts import DEFAULT_IK_SENSORS, SENSOR_CODES, SENSOR_OPENSENSE_LABEL
from biofatigue.datasets import (
    DEFAULT_FUSION_CONFIG,
    FUSION_METHODS,
    ORIENTATION_SOURCES,
    FusionConfig,
    dataset_root_of_segment,
    segment_folder,
    sensor_orientations,
    read_sensor_file,
)
from biofatigue.dynamics import (
    InverseDynamicsConfig,
    pelvis_accelerations_from_imu,
    InverseDynamics,
)
from biofatigue.errors import ValidationError
from biofatigue.events import ImuEventConfig, detect_strides, write_strides_csv, read_strides_csv
from biofatigue.parameters import GaitParametersConfig, GaitParameters
from biofatigue.pipeline._context import (StepOutcome, Step, TrialContext, fused_labels, label_to_code,
                                          sensor_signals)
from biofatigue.pipeline._ik_step import run_ik_step
from biofatigue.pipeline._trials import Trial
from biofatigue.io import write_orientations, read_orientations, read_table, write_table
from biofatigue.model import load_model, write_model
from biofatigue.provenance import write_json_atomic, atomic_path
from biofatigue.ik import IKConfig

log = logging.getLogger(__name__)



def _absent(ctx: TrialContext, code: str) -> str:
    """Why a sensor is not used: 'unreadable (<problem>)' for a file the index could not read
    (e.g. 0 bytes), else 'missing'."""
    name = f"{code}.csv"
    why = [p for p in ctx.trial.problems if Path(p.split(":", 1)[0]).name == name]
    return f"unreadable ({why[0]})" if why else "missing"


def _missing_sensor_error(ctx: TrialContext, codes) -> ValidationError:
    missing = [c for c in codes if c not in ctx.trial.sensors]
    return ValidationError(", ".join(f"{c}.csv {_absent(ctx, c)}" for c in missing),
                           path=ctx.trial.folder, expected=", ".join(c + ".csv" for c in codes),
                           actual=", ".join(c + ".csv" for c in ctx.trial.sensors) or "none")


# ------------------------------------------------------------------------------ orientations
_SO_DEFAULTS = inspect.signature(sensor_orientations).parameters


@dataclass(frozen=True)
class OrientationParams:
    """Sensor orientations for OpenSense (:func:`biofatigue.datasets.sensor_orientations`).

    Attributes
    ----------
    sensors
        Location codes used for calibration and IK.
    source
        ``auto``: device quaternions (raw file, or joined from the raw recording for a cut
        file) where available, else ``ahrs`` fusion; ``raw``: device quaternions required;
        ``ahrs``: always fuse gyroscope + accelerometer.
    fusion, gain, fusion_config
        The ``ahrs`` filter where fusion is used.
    """

    sensors: tuple[str, ...] = DEFAULT_IK_SENSORS
    source: str = _SO_DEFAULTS["source"].default
    fusion: str = _SO_DEFAULTS["fusion"].default
    gain: float | None = _SO_DEFAULTS["gain"].default
    fusion_config: FusionConfig = DEFAULT_FUSION_CONFIG

    def validate(self) -> None:
        bad = [s for s in self.sensors if s not in SENSOR_CODES]
        if bad or not self.sensors:
            raise ValidationError("unknown sensor codes", column="stages.orientations.sensors",
                                  expected=f"some of {list(SENSOR_CODES)}", actual=bad or list(self.sensors))
        if self.source not in ORIENTATION_SOURCES:
            raise ValidationError("unknown orientation source", column="stages.orientations.source",
                                  expected=" | ".join(ORIENTATION_SOURCES), actual=self.source)
        if self.fusion not in FUSION_METHODS:
            raise ValidationError("unknown fusion filter", column="stages.orientations.fusion",
                                  expected=" | ".join(FUSION_METHODS), actual=self.fusion)


#: Orientation sensors a trial cannot do without: the sacrum is IK's base (and ID's pelvis
#: accelerometer); any other missing sensor only leaves its segment untracked.
_REQUIRED_ORIENTATION_SENSORS = ("SA",)


def _present_sensors(ctx: TrialContext, p: OrientationParams) -> list[str]:
    """The declared sensors this trial has; an error when a required one, or all but one, is missing."""
    present = [c for c in p.sensors if c in ctx.trial.sensors]
    required = [c for c in _REQUIRED_ORIENTATION_SENSORS if c in p.sensors]
    if any(c not in present for c in required) or len(present) < min(2, len(p.sensors)):
        raise _missing_sensor_error(ctx, p.sensors)
    return present


def _orientation_inputs(ctx: TrialContext, p: OrientationParams) -> dict[str, Path]:
    present = _present_sensors(ctx, p)
    files = {c: ctx.trial.sensor_file(c) for c in present}
    if p.source != "ahrs" and ctx.trial.raw_folder:
        for c in present:
            raw = Path(ctx.trial.raw_folder) / f"{c}.csv"
            if raw.is_file() and raw.stat().st_size:
                files[f"raw_{c}"] = raw
    return files


def _orientation_run(ctx: TrialContext, p: OrientationParams) -> StepOutcome:
    present = _present_sensors(ctx, p)
    result = sensor_orientations(ctx.trial.folder, present, source=p.source, fusion=p.fusion,
                                 gain=p.gain, fusion_config=p.fusion_config)
    write_orientations(ctx.path(ORIENTATIONS_FILE), result.to_table())
    warnings = [f"{c}.csv {_absent(ctx, c)}: IK without {SENSOR_OPENSENSE_LABEL[c]}"
                for c in p.sensors if c not in present]
    sources = {code: result.provenance[code]["source"] for code in result.sensors}
    notes = [f"orientation of {c}: {s}" for c, s in sources.items()]
    repaired = {c: sum(r.n_samples for r in reps) for c, reps in result.repairs.items()}
    notes += [f"{c}: {n} samples repaired while reading" for c, n in repaired.items() if n]
    n = len(result.time_s)
    ctx.progress("orientations", n)
    return StepOutcome(frames=n, notes=notes, warnings=warnings,
                       counts={"fused_sensors": sum(s == "ahrs" for s in sources.values())})


# ------------------------------------------------------------------------------- calibration
#: The segment of a visit's recording that a later segment's drift is measured from.
_FIRST_SEGMENT = "control"


def _drift_reference_trial(ctx: TrialContext, p: CalibrationConfig) -> tuple[Trial | None, str]:
    """``(trial, why not)``: the visit's first walking segment (its control walk), when
    ``drift_reference`` asks for it and this trial is a later segment of the same raw
    recording; else None and the reason ("" when none was asked for)."""
    tr = ctx.trial
    if p.drift_reference != "first_segment" or tr.condition == _FIRST_SEGMENT:
        return None, ""
    if not tr.raw_folder:
        return None, "no raw recording of this visit (the cut files' orientations restart with each file)"
    folder = segment_folder(dataset_root_of_segment(tr.folder), tr.visit, _FIRST_SEGMENT, tr.subject)
    if not folder.is_dir():
        return None, f"no {_FIRST_SEGMENT} segment of this visit ({folder})"
    present = tuple(c for c in tr.sensors if (folder / f"{c}.csv").is_file())
    return dataclasses.replace(tr, condition=_FIRST_SEGMENT, folder=str(folder), sensors=present), ""


def _calibration_inputs(ctx: TrialContext, p: CalibrationConfig) -> dict[str, Path]:
    files = {"orientations": ctx.path(ORIENTATIONS_FILE)}
    for code in ctx.trial.sensors:  # gyroscope/accelerometer: static window, walking heading
        files[f"sensor_{code}"] = ctx.trial.sensor_file(code)
    ref, _ = _drift_reference_trial(ctx, p)
    if ref is not None:  # the drift reference: its cut files and the raw recording
        for code in ref.sensors:
            files[f"reference_{code}"] = ref.sensor_file(code)
            raw = Path(ref.raw_folder) / f"{code}.csv"
            if raw.is_file():
                files[f"reference_raw_{code}"] = raw
    if ctx.base_model:
        files["base_model"] = Path(ctx.base_model)
    return files


def _drift_reference(ctx: TrialContext, p: CalibrationConfig, table) -> tuple[Any, list[str]]:
    """``((orientations, gyro) or None, notes)``: the first segment's device orientations of
    this table's sensors, when every one of them is a device quaternion of the raw recording
    (fused orientations restart with each cut file: no drift carries over to measure)."""
    ref, why = _drift_reference_trial(ctx, p)
    if ref is None:
        return None, [f"drift not realigned: {why}"] if why else []
    fused = fused_labels(table)
    if fused:
        return None, [f"drift not realigned: {', '.join(fused)} not the device's own quaternions"]
    codes = label_to_code()
    labels = [lab for lab in table.labels if codes.get(lab) in ref.sensors]  # the rest: not_in_reference
    try:
        result = sensor_orientations(ref.folder, [codes[lab] for lab in labels], source="raw")
    except ValidationError as exc:
        return None, [f"drift not realigned: the {_FIRST_SEGMENT} segment's orientations: {exc.reason}"]
    ref_table = result.to_table().select(labels)
    gyr, _ = sensor_signals(ctx, labels, ref_table.time_s, trial=ref)
    return (ref_table, gyr), []


def _body_context(ctx: TrialContext) -> dict[str, Any]:
    return {"height_cm": ctx.height_cm, "mass_kg": ctx.mass_kg, "base_model": ctx.base_model}


def _without_adapter_keys(table):
    """The table without header keys the OpenSim adapter writes itself (DataType, version)."""
    meta = {k: v for k, v in table.metadata.items() if k not in ("DataType", "version", "OpenSimVersion")}
    return dataclasses.replace(table, metadata=meta)


def _calibration_run(ctx: TrialContext, p: CalibrationConfig) -> StepOutcome:
    table = read_orientations(ctx.path(ORIENTATIONS_FILE))
    gyr, acc = sensor_signals(ctx, list(table.labels), table.time_s)
    if gyr is not None and gyr.shape[0] != len(table.time_s):
        gyr = acc = None  # different sample counts: let calibration work from orientations only
    model = load_model(ctx.base_model, height_cm=ctx.height_cm, mass_kg=ctx.mass_kg)
    reference, ref_notes = _drift_reference(ctx, p, table)
    cal = ImuCalibration(p).run(table, model, gyro_rad_s=gyr, acc_m_s2=acc, reference=reference)
    write_model(cal.model_, ctx.path(MODEL_FILE))
    write_orientations(ctx.path(GROUND_ORIENTATIONS_FILE), _without_adapter_keys(cal.orientations_))
    write_json_atomic(ctx.path(CALIBRATION_FILE),
                      {"config": dataclasses.asdict(p), **dataclasses.asdict(cal.result_),
                       "height_cm": ctx.height_cm, "mass_kg": ctx.mass_kg})
    notes = [f"static window {cal.window_s_[0]:.3f}-{cal.window_s_[1]:.3f} s"
             f" ({'detected' if cal.result_.window_detected else 'given'}), heading "
             f"{cal.heading_deg_:.2f} deg ({cal.result_.heading_method})"]
    drift = cal.result_.drift_realignment
    if drift is not None and "skipped" in drift:
        notes.append(f"heading drift since the {_FIRST_SEGMENT} segment not removed: {drift['skipped']}")
    elif drift is not None:
        worst = max(drift["drift_deg"].items(), key=lambda kv: abs(kv[1]))
        notes.append(f"heading drift since the {_FIRST_SEGMENT} segment removed (largest: "
                     f"{worst[0]} {worst[1]:+.2f} deg relative to {drift['base_imu']})")
        for key, what in DRIFT_LEFT_AS_IS.items():
            if drift[key]:
                notes.append(f"drift not removed ({what}): {', '.join(drift[key])}")
    notes += ref_notes
    if ctx.height_cm is None or ctx.mass_kg is None:
        notes.append("no height/mass for this subject: model not scaled")
    warnings = [f"not calibrated: {', '.join(cal.result_.not_calibrated)}"] if cal.result_.not_calibrated else []
    return StepOutcome(frames=len(table.time_s), notes=notes, warnings=warnings)


# ------------------------------------------------------------------------------------ events
_FOOT_SENSOR = {"left": "LF", "right": "RF"}


def _events_inputs(ctx: TrialContext, p: ImuEventConfig) -> dict[str, Path]:
    files = {foot: ctx.trial.sensor_file(code) for foot, code in _FOOT_SENSOR.items()
             if code in ctx.trial.sensors}
    if not files:
        raise _missing_sensor_error(ctx, tuple(_FOOT_SENSOR.values()))
    return files


def _events_run(ctx: TrialContext, p: ImuEventConfig) -> StepOutcome:
    feet, paths, warnings = {}, {}, []
    for foot, code in _FOOT_SENSOR.items():
        if code not in ctx.trial.sensors:
            warnings.append(f"{code}.csv {_absent(ctx, code)}: no {foot}-foot strides")
            continue
        rec = read_sensor_file(ctx.trial.sensor_file(code), code)
        feet[foot], paths[foot] = rec.data, str(rec.path)
    strides = detect_strides(feet, p, paths=paths)
    write_strides_csv(ctx.path(STRIDES_FILE), strides)
    n = max(len(df) for df in feet.values())
    ctx.progress("events", n)
    counts = {"strides": int(len(strides))}
    for foot in feet:
        counts[f"strides_{foot}"] = int((strides["foot"] == foot).sum())
    return StepOutcome(frames=n, counts=counts, warnings=warnings)


# --------------------------------------------------------------------------- inverse dynamics
PELVIS_ACCELERATION_SOURCES = ("sacrum_imu", "motion")
_PELVIS_TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


@dataclass(frozen=True)
class IdStepParams(InverseDynamicsConfig):
    """:class:`biofatigue.dynamics.InverseDynamicsConfig` plus where the pelvis acceleration
    comes from.

    Attributes
    ----------
    pelvis_acceleration
        ``sacrum_imu``: the pelvis translations' accelerations from the sacrum sensor
        (:func:`biofatigue.dynamics.body_origin_acceleration`); IMU IK keeps the translations
        at their defaults, so ``motion`` (differentiating them) gives zero acceleration.
    """

    pelvis_acceleration: str = "sacrum_imu"

    def validate(self) -> None:
        if self.pelvis_acceleration not in PELVIS_ACCELERATION_SOURCES:
            raise ValidationError("unknown pelvis acceleration source",
                                  column="stages.id.pelvis_acceleration",
                                  expected=" | ".join(PELVIS_ACCELERATION_SOURCES),
                                  actual=self.pelvis_acceleration)

    def stage_config(self) -> InverseDynamicsConfig:
        fields = {f.name for f in dataclasses.fields(InverseDynamicsConfig)}
        return InverseDynamicsConfig(**{k: v for k, v in dataclasses.asdict(self).items() if k in fields})


def _id_inputs(ctx: TrialContext, p: IdStepParams) -> dict[str, Path]:
    files = {"ik": ctx.path(IK_FILE), "model": ctx.path(MODEL_FILE)}
    if p.pelvis_acceleration == "sacrum_imu":
        files["orientations"] = ctx.path(GROUND_ORIENTATIONS_FILE)
        files["sensor_SA"] = ctx.trial.sensor_file("SA")
    if p.external_loads:
        files["external_loads"] = Path(p.external_loads)
    return files


def pelvis_accelerations(ctx: TrialContext, model_path: Path, time_s) -> Any:
    """(T, 3) DataFrame ``pelvis_tx/ty/tz`` accelerations from the sacrum IMU, at ``time_s``."""
    table = read_orientations(ctx.path(GROUND_ORIENTATIONS_FILE))
    label = SENSOR_OPENSENSE_LABEL["SA"]
    if label not in table.labels:
        raise ValidationError("no sacrum sensor in the calibrated orientations", column=label,
                              expected=f"a '{label}' column", actual=list(table.labels))
    gyr, acc = sensor_signals(ctx, [label], table.time_s)
    if gyr is None or gyr.shape[0] != len(table.time_s):
        raise ValidationError("sacrum sensor samples do not match the orientation table",
                              path=ctx.trial.sensor_file("SA"), expected=f"{len(table.time_s)} samples",
                              actual="missing" if gyr is None else f"{gyr.shape[0]} samples")
    q = table.quaternions[:, list(table.labels).index(label)]
    return pelvis_accelerations_from_imu(model_path, label, table.time_s, q, acc[:, 0], gyr[:, 0], time_s)


def _id_run(ctx: TrialContext, p: IdStepParams) -> StepOutcome:
    motion = read_table(ctx.path(IK_FILE))
    accelerations, notes = None, []
    if p.pelvis_acceleration == "sacrum_imu":
        accelerations = pelvis_accelerations(ctx, ctx.path(MODEL_FILE), motion.data.index.to_numpy())
        notes.append("pelvis translation accelerations from the sacrum accelerometer")
    stage = InverseDynamics(p.stage_config())
    stage.run(motion, ctx.path(MODEL_FILE), accelerations=accelerations)
    stage.write(ctx.path(ID_FILE))
    write_table(ctx.path(ID_ACCELERATIONS_FILE), stage.accelerations_, in_degrees=False,
                header="\n".join(["generalized accelerations used by inverse dynamics (rad/s^2, m/s^2)",
                                   *notes[:1]]))
    n = len(stage.forces_)
    ctx.progress("id", n)
    if not p.external_loads:
        notes.append("no external loads: pelvis residuals carry body weight")
    if stage.interpolated_frames_:
        notes.append(f"{len(stage.interpolated_frames_)} missing IK frames bridged by interpolation")
    return StepOutcome(frames=n, notes=notes, counts={"id_frames_per_s": int(stage.frames_per_s_)})


# ---------------------------------------------------------------------------- gait parameters
def _parameters_inputs(ctx: TrialContext, p: GaitParametersConfig) -> dict[str, Path]:
    return {"strides": ctx.path(STRIDES_FILE)}


def _parameters_run(ctx: TrialContext, p: GaitParametersConfig) -> StepOutcome:
    strides = read_strides_csv(ctx.path(STRIDES_FILE))
    strides.insert(0, "condition", ctx.trial.condition)
    strides.insert(0, "visit", ctx.trial.visit)
    strides.insert(0, "subject", ctx.trial.subject)
    result = GaitParameters(p).run(strides)
    with atomic_path(ctx.path(PARAMETERS_FILE)) as tmp:
        result.aggregates_.to_csv(tmp, index=False, float_format="%.6g")
    good = int(result.aggregates_["n_strides"].sum()) if len(result.aggregates_) else 0
    return StepOutcome(frames=0, counts={"strides_used": good})


# ---------------------------------------------------------------------------------------- IK
def _ik_params_class() -> type:
    return IKConfig


def _ik_inputs(ctx: TrialContext, p: Any) -> dict[str, Path]:
    files = {"orientations": ctx.path(GROUND_ORIENTATIONS_FILE), "model": ctx.path(MODEL_FILE),
             "calibration": ctx.path(CALIBRATION_FILE)}
    codes = label_to_code()
    for code in ctx.trial.sensors:  # gyroscope/accelerometer for the thigh-less knee fit
        if code in codes.values():
            files[f"sensor_{code}"] = ctx.trial.sensor_file(code)
    return files


def _ik_run(ctx: TrialContext, p: Any) -> StepOutcome:
    return run_ik_step(ctx, p)


def _registry() -> dict[str, Step]:
    steps = [
        Step("sensor_orientations", "orientations", OrientationParams, (), (ORIENTATIONS_FILE,),
             _orientation_inputs, _orientation_run,
             summary="sensor files -> OpenSense quaternion table (device or ahrs orientation)"),
        Step("imu_placer", "calibration", CalibrationConfig, ("orientations",),
             (MODEL_FILE, GROUND_ORIENTATIONS_FILE, CALIBRATION_FILE), _calibration_inputs,
             _calibration_run, context=_body_context,
             summary="scaled model + sensor-to-OpenSim rotation, heading correction, IMUPlacer"),
        Step("foot_imu_events", "events", ImuEventConfig, (), (STRIDES_FILE,), _events_inputs,
             _events_run, summary="IC/FO and strides from the foot IMUs (DUO-GAIT columns)"),
        Step("inverse_dynamics", "id", IdStepParams, ("ik", "calibration"),
             (ID_FILE, ID_ACCELERATIONS_FILE),
             _id_inputs, _id_run, summary="OpenSim inverse dynamics of the IK motion"),
        Step("gait_parameters", "parameters", GaitParametersConfig, ("events",), (PARAMETERS_FILE,),
             _parameters_inputs, _parameters_run,
             summary="DUO-GAIT aggregates (_avg, _CV, _SI) of the trial's strides"),
    ]
    try:
        ik_params = _ik_params_class()
    except ImportError:  # the IK stage is not installed in this tree
        ik_params = None
    if ik_params is not None:
        steps.append(Step("opensense_ik", "ik", ik_params, ("calibration",),
                          (IK_FILE, IK_FAILURES_FILE, "ik_report.json", IK_MODEL_FILE),
                          _ik_inputs, _ik_run, summary="orientation-tracking IK (OpenSim)"))
    return {s.name: s for s in steps}


STEPS: dict[str, Step] = _registry()


def finite_or_none(x: Any) -> float | None:
    """``x`` as float, or None when missing/NaN (subject table cells)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
