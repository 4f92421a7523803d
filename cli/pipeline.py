"""``biofatigue ik | events | id | preprocess``: single-trial stages and the dataset pipeline.

Thin wrappers over the stage classes; every output is written atomically and gets a provenance
record next to it (``<output>.run.json``: options, versions).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
import dataclasses

import click

from biofatigue.cli._guard import check_body, in_range, refuse_overwrites, sensor_files
from biofatigue.errors import ValidationError
from biofatigue.provenance import write_output_record
from biofatigue.consts import DEFAULT_MOTION_COORDINATES


def _record(out: Path, command: str, config: dict) -> None:
    write_output_record(out, command, config)


def _parse_floats(text: str | None, n: int, option: str, sep: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    parts = text.split(sep)
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ValidationError(f"bad {option} value", column=option,
                              expected=sep.join(["number"] * n) + " (finite)", actual=text)
    return values


def _lowpass(text: str) -> float | None:
    """``--lowpass-hz``: a finite cut-off > 0 Hz, or ``none`` (no filter). 0 is not a spelling of
    "no filter": it is refused like any other cut-off that is not positive."""
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValidationError("bad --lowpass-hz value", column="--lowpass-hz",
                              expected="a cut-off > 0 Hz, or 'none' for no filter", actual=text)
    return value


# ---------------------------------------------------------------------------------------- ik
@click.command("ik")
@click.argument("orientations", type=click.Path(exists=True, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output joint angles, OpenSim .mot (degrees; open it in the OpenSim GUI).")
@click.option("--model", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="OpenSim model to calibrate and track (default: biofatigue's Rajagopal 2016 "
                   "model). The calibrated model is written next to --out (ik.osim for --out ik.mot), "
                   "with the coordinates --unlock freed unlocked.")
@click.option("--height-cm", type=float, help="Subject height: scales the model before calibration.")
@click.option("--mass-kg", type=float, help="Subject mass: scales the model's segment masses.")
@click.option("--calibration-window", metavar="T0:T1",
              help="Seconds during which the subject stands still in the model's default pose "
                   "(e.g. 0:2). Default: detected from the sensors' angular rates.")
@click.option("--sensor-to-opensim", metavar="RX,RY,RZ",
              help="Rotation (radians, body-fixed X-Y-Z, as OpenSense's sensor_to_opensim_rotations) "
                   "from the sensors' Earth frame to OpenSim ground. Default -1.5708,0,0 "
                   "(z-up Physilog Earth frame to y-up ground).")
@click.option("--base-imu", metavar="LABEL",
              help="Sensor whose heading defines 'forward' (e.g. pelvis_imu). Default: the walking "
                   "direction from the foot sensors where they exist.")
@click.option("--base-heading-axis", metavar="AXIS",
              help="Axis of --base-imu pointing forward: x, y, z, -x, -y or -z (default x).")
@click.option("--engine", type=click.Choice(["opensim", "vectorised"]), default=None,
              help="IK solver: opensim (OpenSim's InverseKinematicsSolver, frame by frame) or "
                   "vectorised (the same problem for all frames at once with numpy, much faster; "
                   "falls back to OpenSim for a model with a joint it cannot evaluate). Default: "
                   "IKConfig's.")
@click.option("--accuracy", type=float, default=None,
              help="OpenSim IK solver accuracy (default 1e-4, as OpenSense; smaller is slower).")
@click.option("--thighless", type=click.Choice(["auto", "on", "off"]), default=None,
              help="Knee fit from the shank and sacrum accelerometers when there is no thigh "
                   "sensor (auto, the default: on when no femur_*_imu is present and the input "
                   "has accelerometers, i.e. a Physilog folder); off: orientation-only IK.")
@click.option("--unlock", metavar="COORD,...",
              help="Coordinates the model locks that IK should free anyway (e.g. "
                   "subtalar_angle_r,subtalar_angle_l). Default: the model's locked coordinates "
                   "stay locked, as in OpenSim's own IK; the IK report lists them.")
@click.option("--drift-reference", type=click.Path(exists=True, path_type=Path), default=None,
              help="An earlier segment of the same recording (Physilog folder or OpenSense .sto, "
                   "starting with the same standing pose, sensors not moved since), e.g. the "
                   "visit's control walk for its fatigued walk: each sensor's heading drift since "
                   "that segment's static window is removed before calibrating. Default: the "
                   "trial is calibrated on its own.")
def ik(orientations: Path, out: Path, model: Path | None, height_cm: float | None,
       mass_kg: float | None, calibration_window: str | None, sensor_to_opensim: str | None,
       base_imu: str | None, base_heading_axis: str | None, engine: str | None,
       accuracy: float | None, thighless: str | None, unlock: str | None,
       drift_reference: Path | None) -> None:
    """Calibrate and run IMU inverse kinematics on one trial.

    ORIENTATIONS is an OpenSense quaternion table (.sto; columns named <body>_imu, e.g.
    pelvis_imu, tibia_r_imu, femur_r_imu) or a Physilog sensor folder (<LOC>.csv files: SA, ST,
    RL, LL, RF, LF, ...), whose orientations are taken from the device or fused with ahrs.
    """
    from biofatigue.pipeline import ik_outputs, run_ik_command  # lazy: --help imports every command module

    inputs = {"orientations": orientations, "model": model, "drift reference": drift_reference}
    if orientations.is_dir():
        inputs.update(sensor_files(orientations))
    if drift_reference is not None and drift_reference.is_dir():
        inputs.update({f"reference {k}": v for k, v in sensor_files(drift_reference).items()})
    refuse_overwrites(inputs, ik_outputs(out))
    check_body(height_cm, mass_kg)
    in_range("--accuracy", accuracy, 0.0, 1.0, low_open=True)
    window = _parse_floats(calibration_window, 2, "--calibration-window", ":")
    s2o = _parse_floats(sensor_to_opensim, 3, "--sensor-to-opensim", ",")
    config = run_ik_command(orientations, out, model=model, height_cm=height_cm, mass_kg=mass_kg,
                            calibration_window_s=window, sensor_to_opensim_rad=s2o,
                            base_imu=base_imu, base_heading_axis=base_heading_axis,
                            accuracy=accuracy, thighless=thighless, engine=engine,
                            unlock=tuple(c.strip() for c in (unlock or "").split(",") if c.strip()),
                            drift_reference=drift_reference)
    _record(out, "ik", config)
    if config.get("calibration_window_clipped"):
        t0, t1 = config["calibration_window_used_s"]
        click.echo(f"calibration window {calibration_window} s reaches beyond the data: "
                   f"clipped to {t0:.5f}:{t1:.5f} s")
    if config.get("model_locked_kept"):
        click.echo("kept locked as the model says: " + ", ".join(config["model_locked_kept"]))
    if config.get("unlocked"):
        click.echo("freed on request: " + ", ".join(config["unlocked"]))
    from biofatigue.calibration import DRIFT_LEFT_AS_IS  # lazy: --help imports every command module

    drift = config.get("drift_realignment")
    if drift and "skipped" in drift:
        click.echo(f"heading drift not removed: {drift['skipped']}")
    elif drift:
        click.echo("heading drift since the reference removed (deg, relative to "
                   f"{drift['base_imu']}): " + ", ".join(f"{k} {v:+.2f}" for k, v in drift["drift_deg"].items()
                                                          if k != drift["base_imu"]))
        for key, what in DRIFT_LEFT_AS_IS.items():
            if drift[key]:
                click.echo(f"drift not removed ({what}): " + ", ".join(drift[key]))
    click.echo(f"wrote {out}")


# ------------------------------------------------------------------------------------ events
@click.command("events")
@click.argument("foot", type=click.Path(exists=True, path_type=Path), metavar="FOOT_FILE_OR_FOLDER")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output stride table (.csv, DUO-GAIT columns: stride_times, stance_times, ...).")
@click.option("--foot", "side", type=click.Choice(["left", "right"]),
              help="Which foot a single file is (default: from its name, LF.csv / RF.csv).")
@click.option("--stance-threshold-rad-s", type=float,
              help="Gyroscope magnitude below which the foot counts as still (stance).")
def events(foot: Path, out: Path, side: str | None, stance_threshold_rad_s: float | None) -> None:
    """Detect initial contacts, foot-offs and strides from foot IMU data.

    FOOT_FILE_OR_FOLDER is one foot sensor's Physilog export or cut file (LF.csv / RF.csv), or
    a folder holding LF.csv and/or RF.csv.
    """
    from biofatigue.datasets import read_sensor_file  # lazy: --help imports every command module
    from biofatigue.events import ImuEventConfig, detect_strides, write_strides_csv  # lazy: --help imports every command module

    if out.suffix.lower() != ".csv":
        raise ValidationError("the stride table is a CSV file", path=out, expected=".csv",
                              actual=out.suffix or "no suffix")
    codes = {"LF": "left", "RF": "right"}
    if foot.is_dir():
        for c in codes:
            if (foot / f"{c}.csv").exists() and not (foot / f"{c}.csv").is_file():
                raise ValidationError("a foot sensor file is not a regular file", path=foot / f"{c}.csv",
                                      expected="a Physilog export or cut file",
                                      actual="a folder" if (foot / f"{c}.csv").is_dir() else "not a file")
        files = {f: foot / f"{c}.csv" for c, f in codes.items() if (foot / f"{c}.csv").is_file()}
        if not files:
            raise ValidationError("no foot sensor file in this folder", path=foot,
                                  expected="LF.csv and/or RF.csv",
                                  actual=", ".join(sorted(p.name for p in foot.glob("*.csv"))) or "no .csv")
    else:
        name = side or codes.get(foot.stem.upper())
        if name is None:
            raise ValidationError("cannot tell which foot this file is", path=foot,
                                  expected="a file named LF.csv / RF.csv, or --foot left|right",
                                  actual=foot.name)
        files = {name: foot}
    refuse_overwrites({f"{f} foot sensor file": p for f, p in files.items()}, {"stride table": out})
    in_range("--stance-threshold-rad-s", stance_threshold_rad_s, 0.0, 100.0, low_open=True,
             unit=" rad/s")
    config = ImuEventConfig()
    if stance_threshold_rad_s is not None:
        config = dataclasses.replace(config, stance_gyr_threshold_rad_s=stance_threshold_rad_s)
    # events use the gyroscope and accelerometer only: a defect in the quaternion or barometer
    # columns (e.g. the all-zero quaternions a device writes while its filter is off) is not read
    channels = ("gyr", "acc")
    recs = {f: read_sensor_file(p, channels=channels) for f, p in files.items()}
    feet = {f: r.data for f, r in recs.items()}
    strides = detect_strides(feet, config, paths={f: str(p) for f, p in files.items()})
    write_strides_csv(out, strides)
    _record(out, "events", {"inputs": {f: str(p) for f, p in files.items()},
                            "channels_read": list(channels),
                            "repairs": {f: [str(x) for x in r.repairs] for f, r in recs.items()},
                            "config": dataclasses.asdict(config)})
    counts = ", ".join(f"{f} {int((strides['foot'] == f).sum())}" for f in files)
    click.echo(f"wrote {out}: {len(strides)} strides ({counts})")


# --------------------------------------------------------------------------- inverse dynamics
@click.command("id")
@click.argument("motion", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="IK.mot")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output generalized forces, OpenSim .sto (<coordinate>_moment in N m, "
                   "<coordinate>_force in N).")
@click.option("--model", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="The subject's model (e.g. model.osim from calibration). Default: biofatigue's "
                   "Rajagopal 2016 model, scaled with --height-cm/--mass-kg if given.")
@click.option("--height-cm", type=float, help="Scale the default model to this height.")
@click.option("--mass-kg", type=float, help="Scale the default model to this mass.")
@click.option("--external-loads", type=click.Path(dir_okay=False, path_type=Path),
              help="OpenSim ExternalLoads .xml (naming its .mot data file), e.g. ground reaction "
                   "forces. Without it the pelvis residuals carry the body weight (said in the "
                   "output header).")
@click.option("--lowpass-hz", default=None,
              help="Low-pass cut-off for the coordinates before differentiation (zero-phase "
                   "Butterworth) > 0 Hz, or 'none' for no filter [default: "
                   "InverseDynamicsConfig.lowpass_hz, 6 Hz].")
@click.option("--in-degrees", "in_degrees", type=click.Choice(["yes", "no"]), default=None,
              help="Whether the motion's angles are in degrees. Needed when its header has no "
                   "inDegrees line (OpenSim would read radians, silently); must agree with the "
                   "header where it has one. Recorded in <out>.run.json.")
def inverse_dynamics(motion: Path, out: Path, model: Path | None, height_cm: float | None,
                     mass_kg: float | None, external_loads: Path | None, lowpass_hz: str | None,
                     in_degrees: str | None) -> None:
    """Joint moments from a motion with OpenSim inverse dynamics.

    IK.mot is a coordinates file as IK writes it (degrees where the header says inDegrees=yes;
    the patella knee_*_beta columns stay in radians). A header without inDegrees needs
    --in-degrees yes|no. Every pelvis, leg and lumbar coordinate the model leaves free (not
    locked, not coupled) must have a column; others (arms) keep the model's default value.
    """
    from biofatigue.dynamics import InverseDynamics, angle_unit  # lazy: --help imports every command module
    from biofatigue.io import read_table  # lazy: --help imports every command module
    from biofatigue.model import load_model  # lazy: --help imports every command module

    if model is not None and (height_cm is not None or mass_kg is not None):
        raise ValidationError("--height-cm/--mass-kg scale the default model only", column="--model",
                              expected="either --model or --height-cm/--mass-kg", actual="both")
    refuse_overwrites({"motion": motion, "model": model, "external loads": external_loads},
                      {"output": out})
    check_body(height_cm, mass_kg)
    options = {} if lowpass_hz is None else {"lowpass_hz": _lowpass(lowpass_hz)}

    table = read_table(motion)  # the angle unit is decided before any model is built
    degrees = angle_unit(table.in_degrees, None if in_degrees is None else in_degrees == "yes", motion)
    the_model = model
    if model is None:
        the_model = load_model(height_cm=height_cm, mass_kg=mass_kg)
    stage = InverseDynamics(external_loads=external_loads, **options)

    stage.run(motion, the_model, in_degrees=degrees, required_coordinates=DEFAULT_MOTION_COORDINATES)
    stage.write(out)
    _record(out, "id", {"motion": str(motion), "model": str(model) if model else "biofatigue default",
                        "height_cm": height_cm, "mass_kg": mass_kg,
                        "in_degrees": degrees,
                        "in_degrees_from": "header" if table.in_degrees is not None else "--in-degrees",
                        "stage": dataclasses.asdict(stage.config),
                        "missing_coordinates": stage.missing_coordinates_,
                        "frames_per_s": stage.frames_per_s_})
    click.echo(f"wrote {out}: {len(stage.forces_)} frames, {stage.frames_per_s_:.0f} frames/s"
               + ("" if external_loads else " (no external loads: pelvis residuals carry body weight)"))


# -------------------------------------------------------------------------------- preprocess
def _split(values: tuple[str, ...]) -> list[str] | None:
    out = [v.strip() for item in values for v in item.split(",") if v.strip()]
    return out or None


def _inside(path: Path, folder: Path) -> bool:
    try:
        return path.resolve().is_relative_to(folder.resolve())
    except OSError:
        return False


def _refuse_run_dir_over_inputs(root: Path, out: Path, model: Path | None) -> None:
    """The run directory may be neither the dataset root nor inside its raw/, interim/ or truth/
    (its trial folders would sit among the recordings), and --model may not be inside it (a
    trial's model.osim would replace it)."""
    if _inside(out, root) and (out.resolve() == root.resolve()
                               or any(_inside(out, root / sub) for sub in ("raw", "interim", "truth"))):
        raise ValidationError("the run directory would be written among the dataset's recordings",
                              path=out, column="--out",
                              expected=f"a folder outside {root} (or beside raw/ and interim/)",
                              actual=str(out))
    if model is not None and _inside(model, out):
        raise ValidationError("the run directory would write over the --model file", path=model,
                              column="--model", expected=f"a model outside {out}", actual=str(model))


@click.command("preprocess")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path), required=False)
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              help="Run directory: <subject>/<visit>_<condition>/ per trial, summary.csv, "
                   "subjects.csv, run.json.")
@click.option("--pipeline", default="duo_gait", show_default=True,
              help="Pipeline declaration: a .toml file or an installed name.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Trials processed in parallel (one local process each).")
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run one task per trial on this dask.distributed cluster instead of local "
                   "processes (overrides the pipeline's [executor]). The dataset and --out must "
                   "be at the same path on every worker (shared storage); see the README.")
@click.option("--subjects", multiple=True, help="Only these subjects (e.g. sub_01,sub_02).")
@click.option("--visits", multiple=True, help="Only these visits: st, dt.")
@click.option("--model", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Use this .osim instead of biofatigue's Rajagopal model (scaled per subject).")
@click.option("--force", is_flag=True, help="Recompute everything, even what is up to date.")
@click.option("--list-steps", is_flag=True, help="List the steps a pipeline stage can use and exit.")
def preprocess(root: Path | None, out: Path | None, pipeline: str, workers: int,
               scheduler: str | None, subjects: tuple[str, ...], visits: tuple[str, ...],
               model: Path | None, force: bool, list_steps: bool) -> None:
    """Run the preprocessing pipeline over the walking trials of a DUO-GAIT dataset.

    ROOT holds raw/ and interim/ (the real DUO-GAIT layout or 'biofatigue dataset synth'
    output). Each control/fatigue segment becomes a trial: orientations, calibrated model, IK
    joint angles, strides, joint moments. A re-run skips what is done and unchanged; a trial that
    cannot be completed (e.g. a sensor missing) is processed as far as possible and the command
    exits with status 1 after the summary.
    """
    from biofatigue.pipeline import Preprocess, STAGE_ORDER, STEPS, check_scheduler_address  # lazy: --help imports every command module

    if list_steps:
        for stage in STAGE_ORDER:
            for s in STEPS.values():
                if s.stage == stage:
                    click.echo(f"{stage:<13} {s.name:<22} {s.summary}")
        return
    if root is None or out is None:
        raise click.UsageError("ROOT and --out are required")
    _refuse_run_dir_over_inputs(root, out, model)

    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler, "--scheduler")
    run = Preprocess(pipeline, workers=workers, subjects=_split(subjects), visits=_split(visits),
                     model=model, force=force, scheduler=scheduler).run(root, out)
    summary = run.summary_
    counts = summary["status"].value_counts().to_dict()
    click.echo(f"{len(summary)} trials: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
               + f"; summary in {out / 'summary.csv'}")
    rss = summary["peak_rss_mib"].max()
    click.echo(f"{run.frames_} frames in {run.wall_s_:.1f} s ({run.frames_ / max(run.wall_s_, 1e-9):.0f} "
               f"frames/s, {run.executor_} executor)"
               + (f"; peak RSS of a trial {rss:.0f} MiB" if rss == rss else ""))
    for row in summary.itertuples():
        if row.status != "ok":
            click.echo(f"  {row.subject}/{row.visit}_{row.condition}: {row.status}: {row.message}", err=True)
    if not run.ok_:
        sys.exit(1)
