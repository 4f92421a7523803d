"""The fatigued walk of a visit, cut from the same recording as its control walk, with the
sensors' heading drift since then: preprocessing with the DUO-GAIT pipeline (drift measured
from the control walk's static window and removed) against the same pipeline calibrating each
segment on its own, both against the generator's true joint angles."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from biofatigue.io import read_table
from biofatigue.resources import pipeline_file

BIN = Path(sys.executable).with_name("biofatigue")
# the angles the IK solves (the pelvis translations and the locked coordinates excluded)
COORDS = ("pelvis_tilt", "pelvis_list", "hip_flexion_r", "hip_adduction_r", "hip_rotation_r",
          "knee_angle_r", "ankle_angle_r", "subtalar_angle_r", "hip_flexion_l", "hip_adduction_l",
          "hip_rotation_l", "knee_angle_l", "ankle_angle_l", "subtalar_angle_l",
          "lumbar_extension", "lumbar_bending", "lumbar_rotation")


@pytest.fixture(scope="module")
def drifting_dataset(tmp_path_factory) -> Path:
    """1 subject, one visit (control, sit-to-stand, fatigue; 0.1 min walks), heading drift
    5 deg/sqrt(min) per sensor (5x the preset's) so that it is clear of the noise."""
    from biofatigue.generator import SensorNoiseConfig, generate_dataset, preset_config

    root = tmp_path_factory.mktemp("drift") / "data"
    cfg = preset_config("demo", subjects=("sub_01",), minutes_per_condition=0.1, seed=11,
                        write_transfer_motions=False,
                        noise=SensorNoiseConfig(orientation_heading_drift_deg_per_sqrt_min=5.0))
    generate_dataset(root, cfg)
    return root


def _preprocess(dataset: Path, out: Path, pipeline: Path | None = None) -> Path:
    import subprocess

    args = [str(BIN), "-q", "preprocess", str(dataset), "--out", str(out)]
    if pipeline is not None:
        args += ["--pipeline", str(pipeline)]
    done = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def _walk_error_deg(dataset: Path, run: Path, condition: str) -> float:
    """Mean absolute IK error over the walk (after the static window), averaged over angles."""
    ik = read_table(run / "sub_01" / f"st_{condition}" / "ik.mot").data
    truth = read_table(dataset / "truth" / "sub_01" / f"st_{condition}_coordinates.mot").data
    assert len(ik) == len(truth)
    walk = slice(3 * 128, None)
    d = ik[list(COORDS)].to_numpy()[walk] - truth[list(COORDS)].to_numpy()[walk]
    return float(np.mean(np.abs(d)))


@pytest.fixture(scope="module")
def realigned_run(drifting_dataset, tmp_path_factory) -> Path:
    return _preprocess(drifting_dataset, tmp_path_factory.mktemp("realigned") / "run")


def test_fatigue_segment_ik_is_as_good_as_the_control_segments(drifting_dataset, realigned_run, tmp_path):
    own = tmp_path / "own.toml"
    text = pipeline_file("duo_gait").read_text(encoding="utf-8")
    assert 'drift_reference = "first_segment"' in text
    own.write_text(text.replace('drift_reference = "first_segment"', 'drift_reference = "none"'),
                   encoding="utf-8")
    realigned = realigned_run
    alone = _preprocess(drifting_dataset, tmp_path / "alone", own)

    cal = json.loads((realigned / "sub_01" / "st_fatigue" / "calibration.json").read_text())
    drift = cal["drift_realignment"]
    assert drift["base_imu"] == "pelvis_imu" and not drift["not_realigned"]
    assert max(abs(v) for v in drift["drift_deg"].values()) > 1.0  # there was drift to remove
    assert json.loads((realigned / "sub_01" / "st_control" / "calibration.json").read_text())[
        "drift_realignment"] is None  # the first segment is its own reference
    assert json.loads((alone / "sub_01" / "st_fatigue" / "calibration.json").read_text())[
        "drift_realignment"] is None

    control = _walk_error_deg(drifting_dataset, realigned, "control")
    fatigue = _walk_error_deg(drifting_dataset, realigned, "fatigue")
    fatigue_alone = _walk_error_deg(drifting_dataset, alone, "fatigue")
    assert _walk_error_deg(drifting_dataset, alone, "control") == pytest.approx(control, abs=1e-9)
    # measured (seed 11): control 0.73 deg, fatigue 0.42 realigned, 2.44 calibrated alone (the
    # control walk's error is the drift within it, 5x the preset's)
    assert fatigue < 0.6 * fatigue_alone, (control, fatigue, fatigue_alone)
    assert fatigue < control + 0.25, (control, fatigue, fatigue_alone)


def test_single_trial_ik_with_a_drift_reference(drifting_dataset, realigned_run, tmp_path):
    """``biofatigue ik FATIGUE_FOLDER --drift-reference CONTROL_FOLDER`` as a user runs it gives
    the pipeline's joint angles; a reference whose orientations are fused is refused."""
    import shutil
    import subprocess

    interim = drifting_dataset / "interim"
    cal = json.loads((realigned_run / "sub_01" / "st_fatigue" / "calibration.json").read_text())
    out = tmp_path / "fatigue.mot"
    args = [str(BIN), "-q", "ik", str(interim / "OG_st_fatigue" / "sub_01"), "--out", str(out),
            "--drift-reference", str(interim / "OG_st_control" / "sub_01"),
            "--height-cm", str(cal["height_cm"]), "--mass-kg", str(cal["mass_kg"]),
            "--unlock", "subtalar_angle_r,subtalar_angle_l"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "heading drift since the reference removed" in done.stdout
    ours = read_table(out).data
    pipeline = read_table(realigned_run / "sub_01" / "st_fatigue" / "ik.mot").data
    np.testing.assert_allclose(ours[list(COORDS)].to_numpy(), pipeline[list(COORDS)].to_numpy(), atol=1e-9)
    record = json.loads(out.with_name("fatigue_calibration.json").read_text())
    assert record["drift_realignment"]["drift_deg"] == cal["drift_realignment"]["drift_deg"]

    # a copy outside the DUO-GAIT layout has no raw recording to join: its orientations are
    # fused from gyroscope and accelerometer, with no drift shared with the trial's
    copied = tmp_path / "reference"
    shutil.copytree(interim / "OG_st_control" / "sub_01", copied)
    bad = subprocess.run([str(BIN), "-q", "ik", str(interim / "OG_st_fatigue" / "sub_01"),
                          "--out", str(tmp_path / "bad.mot"), "--drift-reference", str(copied)],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0
    assert "needs the device's own quaternions" in bad.stderr and str(copied) in bad.stderr
    assert not list(tmp_path.glob("bad*"))
