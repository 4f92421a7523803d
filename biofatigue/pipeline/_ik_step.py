"""The pipeline's IK step: calibrated orientations + calibrated model -> ``ik.mot``."""

from __future__ import annotations

import json
from typing import Any

from biofatigue.core.layout import (
    CALIBRATION_FILE,
    GROUND_ORIENTATIONS_FILE,
    IK_FAILURES_FILE,
    IK_FILE,
    IK_MODEL_FILE,
    MODEL_FILE,
)
from biofatigue.pipeline._context import StepOutcome, TrialContext, sensor_signals
from biofatigue.provenance import atomic_path
from biofatigue.ik import InverseKinematics
from biofatigue.io import read_orientations
from biofatigue.model import load_model, write_model

IK_REPORT_FILE = "ik_report.json"


def run_ik_step(ctx: TrialContext, params: Any) -> StepOutcome:
    """Run :class:`biofatigue.ik.InverseKinematics` with the sensors' gyroscope/accelerometer
    (for the thigh-less knee fit) and the calibration's static window."""
    table = read_orientations(ctx.path(GROUND_ORIENTATIONS_FILE))
    gyr, acc = sensor_signals(ctx, list(table.labels), table.time_s)
    if gyr is not None and gyr.shape[0] != len(table.time_s):
        gyr = acc = None
    window = None
    cal_path = ctx.path(CALIBRATION_FILE)
    if cal_path.is_file():
        window = tuple(json.loads(cal_path.read_text(encoding="utf-8"))["window_s"])
    ik = InverseKinematics(params).run(ctx.path(MODEL_FILE), table, gyro_rad_s=gyr, acc_m_s2=acc,
                                       static_window_s=window)
    ik.write(ctx.path(IK_FILE), report_path=ctx.path(IK_REPORT_FILE))
    with atomic_path(ctx.path(IK_FAILURES_FILE)) as tmp:
        ik.failures_.to_csv(tmp, index=False)
    # the model ik.mot plays on: the calibrated one with what the IK freed unlocked (model.osim
    # itself stays the calibration's output, the input of this step)
    solved = load_model(ctx.path(MODEL_FILE), imu_frames=False)
    for name in ik.report_["unlocked"]:
        solved.getCoordinateSet().get(name).setDefaultLocked(False)
    write_model(solved, ctx.path(IK_MODEL_FILE))
    n = len(ik.coordinates_)
    ctx.progress("ik", n)
    report = ik.report_
    failed, large = int(report["failed_frames"]), int(report["large_error_frames"])
    notes = [f"IK {ik.frames_per_s_:.0f} frames/s, thigh-less: "
             f"{', '.join(sorted(report['thighless'])) or 'off'}"]
    if failed or large:
        notes.append(f"IK: {failed} failed frames (NaN rows), {large} frames with orientation "
                     f"errors above the limit; each listed in {IK_FAILURES_FILE}")
    return StepOutcome(frames=n, notes=notes,
                       counts={"failed_frames": failed, "large_error_frames": large})
