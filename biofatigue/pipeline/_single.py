"""Single-trial IK (the ``biofatigue ik`` command): orientations -> calibration -> IK."""

from __future__ import annotations

import dataclasses
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from biofatigue.consts import DEFAULT_IK_SENSORS
from biofatigue.errors import ValidationError
from biofatigue.datasets import sensor_orientations
from biofatigue.calibration import CalibrationConfig, ImuCalibration
from biofatigue.ik import IKConfig, InverseKinematics
from biofatigue.io import read_orientations
from biofatigue.model import load_model, write_model
from biofatigue.pipeline._context import fused_labels
from biofatigue.provenance import atomic_path, write_json_atomic


def _folder_orientations(folder: Path):
    """Orientation table and (T, S, 3) gyroscope/accelerometer of a Physilog sensor folder."""
    for c in DEFAULT_IK_SENSORS:
        p = folder / f"{c}.csv"
        if p.exists() and not p.is_file():
            raise ValidationError("a sensor file is not a regular file", path=p,
                                  expected=f"{c}.csv a Physilog export or cut file",
                                  actual="a folder" if p.is_dir() else "not a regular file")
    present = [c for c in DEFAULT_IK_SENSORS if (folder / f"{c}.csv").is_file()]
    if "SA" not in present:
        raise ValidationError("no sacrum sensor file in this folder", path=folder,
                              expected="SA.csv (and ST, RL, LL, RF, LF)",
                              actual=", ".join(sorted(p.name for p in folder.glob("*.csv"))) or "no .csv")
    result = sensor_orientations(folder, present)
    # the recordings as the orientations used them (cut to the sensors' common time span)
    recs = [result.recordings[c] for c in present]
    gyr = np.stack([r.gyr_rad_s for r in recs], axis=1)
    acc = np.stack([r.acc_m_s2 for r in recs], axis=1)
    sources = {c: result.provenance[c]["source"] for c in result.sensors}
    return result.to_table(), gyr, acc, {"sensors": present, "orientation_sources": sources}


def _orientations(src: Path):
    """``(table, gyro, acc, info)`` of a Physilog folder or an OpenSense table (no signals)."""
    if src.is_dir():
        return _folder_orientations(src)
    table = read_orientations(src)
    return table, None, None, {"labels": list(table.labels)}


def ik_outputs(out: str | PathLike) -> dict[str, Path]:
    """Every file :func:`run_ik_command` writes for the output ``out``.

    Parameters
    ----------
    out
        The joint-angle output (``.mot``).

    Returns
    -------
    dict
        ``{what: path}``: the motion, the calibrated model ``<stem>.osim``, the calibration,
        the IK report and the failed frames (``<stem>_calibration.json``, ``<stem>_report.json``,
        ``<stem>_failed_frames.csv``).
    """
    out = Path(out)
    stem = out.with_suffix("")
    return {"output": out, "calibrated model": stem.with_suffix(".osim"),
            "calibration record": Path(f"{stem}_calibration.json"),
            "IK report": Path(f"{stem}_report.json"),
            "failed-frames table": Path(f"{stem}_failed_frames.csv")}


def run_ik_command(orientations: str | PathLike, out: str | PathLike, *, model=None,
                   height_cm: float | None = None, mass_kg: float | None = None,
                   calibration_window_s: tuple[float, float] | None = None,
                   sensor_to_opensim_rad: tuple[float, float, float] | None = None,
                   base_imu: str | None = None, base_heading_axis: str | None = None,
                   accuracy: float | None = None, thighless: str | None = None,
                   unlock: tuple[str, ...] = (), engine: str | None = None,
                   drift_reference: str | PathLike | None = None) -> dict[str, Any]:
    """Calibrate the model on the static window and solve IK; write ``out`` (+ model, reports).

    ``drift_reference``: an earlier segment of the same recording (a Physilog folder or an
    OpenSense table, starting with the same standing pose): each sensor's heading drift since
    its static window is removed before calibrating (``CalibrationConfig.drift_reference``).

    Writes ``out`` (coordinates, degrees), ``<out stem>.osim`` (calibrated model),
    ``<out stem>_calibration.json``, ``<out stem>_report.json`` and
    ``<out stem>_failed_frames.csv``. Returns the configuration for provenance.
    """
    src = Path(orientations)
    out = Path(out)
    if out.suffix.lower() not in (".mot", ".sto"):
        raise ValidationError("IK output must be a .mot file", path=out, expected=".mot",
                              actual=out.suffix or "no suffix")
    table, gyr, acc, info = _orientations(src)
    reference = None
    if drift_reference is not None:
        ref_table, ref_gyr, _, _ = _orientations(Path(drift_reference))
        for path, t in ((src, table), (Path(drift_reference), ref_table)):
            fused = fused_labels(t)
            if fused:  # fused orientations restart with each file: no drift carries over
                raise ValidationError("--drift-reference needs the device's own quaternions of one "
                                      "recording (a cut file joined with its raw recording, or the "
                                      "raw export itself)", path=path, column=", ".join(fused),
                                      expected="device quaternions", actual="fused with ahrs")
        reference = (ref_table, ref_gyr)
    cal_kwargs: dict[str, Any] = {}
    if calibration_window_s is not None:
        cal_kwargs["calibration_window_s"] = tuple(calibration_window_s)
    if sensor_to_opensim_rad is not None:
        cal_kwargs["sensor_to_opensim_rad"] = tuple(sensor_to_opensim_rad)
    if base_imu is not None:
        if base_imu not in table.labels:
            raise ValidationError("--base-imu is not a column of the orientations", path=src,
                                  column="--base-imu", expected=f"one of {list(table.labels)}",
                                  actual=base_imu)
        cal_kwargs["base_imu"] = base_imu
        cal_kwargs["heading_method"] = "base_axis"
    if base_heading_axis is not None:
        if base_imu is None:
            raise ValidationError("--base-heading-axis needs --base-imu (the sensor whose axis "
                                  "gives the walking direction)", column="--base-heading-axis",
                                  expected="--base-imu LABEL as well", actual=base_heading_axis)
        cal_kwargs["base_heading_axis"] = base_heading_axis
    if drift_reference is not None:
        cal_kwargs["drift_reference"] = "first_segment"
    cal_config = CalibrationConfig(**cal_kwargs)
    ik_options = {k: v for k, v in (("accuracy", accuracy), ("thighless", thighless), ("engine", engine))
                  if v is not None}
    if unlock:
        ik_options["unlock"] = tuple(unlock)
    ik_config = IKConfig(**ik_options)  # validates both before any work (names the option)
    base = load_model(None if model is None else Path(model), height_cm=height_cm, mass_kg=mass_kg)
    cal = ImuCalibration(cal_config).run(table, base, gyro_rad_s=gyr, acc_m_s2=acc, reference=reference)
    ik = InverseKinematics(ik_config).run(cal.model_, cal.orientations_, gyro_rad_s=gyr,
                                          acc_m_s2=acc, static_window_s=cal.window_s_)
    paths = ik_outputs(out)
    # the model the motion plays on: what the IK freed (--unlock) unlocked, as preprocess's
    # ik_model.osim (the OpenSim GUI holds a locked coordinate at its default)
    for name in ik.report_["unlocked"]:
        cal.model_.getCoordinateSet().get(name).setDefaultLocked(False)
    model_path = write_model(cal.model_, paths["calibrated model"])
    write_json_atomic(paths["calibration record"],
                      {"config": dataclasses.asdict(cal_config), **dataclasses.asdict(cal.result_)})
    ik.write(out, report_path=paths["IK report"])
    with atomic_path(paths["failed-frames table"]) as tmp:
        ik.failures_.to_csv(tmp, index=False)
    return {"orientations": str(src), "model": str(model) if model else "biofatigue default",
            "height_cm": height_cm, "mass_kg": mass_kg, "calibrated_model": str(model_path),
            "calibration": dataclasses.asdict(cal_config), "ik": dataclasses.asdict(ik_config),
            "calibration_window_used_s": [float(v) for v in cal.window_s_],
            "calibration_window_clipped": bool(cal.result_.window_clipped),
            "failed_frames": int(ik.report_["failed_frames"]), "engine": ik.report_["engine"],
            "model_locked_kept": list(ik.report_["model_locked_kept"]),
            "unlocked": list(ik.report_["unlocked"]),
            "drift_reference": None if drift_reference is None else str(drift_reference),
            "drift_realignment": cal.result_.drift_realignment, **info}
