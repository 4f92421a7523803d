"""End to end: a tiny synthetic DUO-GAIT tree through ``biofatigue preprocess`` as a user runs it.

One subject, one walking segment (~8 s: standing, then a few strides). Checks the outputs and
their provenance, the torques against the generator's true inverse dynamics, a killed run that
resumes, skipping of what is done (manifest hashes), byte-identical recomputation, a parameter
change that recomputes only its stage, and a trial with a sensor missing (run what can run,
exit 1). The single-trial commands (ik, events, id) run on the same data.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from biofatigue.io import read_table
from biofatigue.pipeline import Preprocess

BIN = Path(sys.executable).with_name("biofatigue")
TRIAL = Path("sub_01") / "st_control"
OUTPUTS = ("orientations.sto", "model.osim", "ik.mot", "ik_model.osim", "strides.csv", "id.sto",
           "id_accelerations.sto")
DETERMINISTIC = OUTPUTS + ("orientations_ground.sto", "calibration.json", "gait_parameters.csv")


def _biofatigue(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN), "-q", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """1 subject, single-task visit, control segment only, 0.05 min of walking."""
    from biofatigue.generator import generate_dataset, preset_config

    root = tmp_path_factory.mktemp("duo_gait") / "data"
    cfg = preset_config("demo", subjects=("sub_01",), minutes_per_condition=0.05, seed=3,
                        write_transfer_motions=False)
    generate_dataset(root, cfg)
    for cut in ("OG_st_fatigue", "OG_st_sit_to_stand"):  # keep the test to one trial
        shutil.rmtree(root / "interim" / cut)
    return root


@pytest.fixture(scope="module")
def run_dir(dataset, tmp_path_factory) -> Path:
    """A run that is killed during IK, then resumed to completion (both as subprocesses)."""
    out = tmp_path_factory.mktemp("run") / "run"
    proc = subprocess.Popen([str(BIN), "-q", "preprocess", str(dataset), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    trigger = out / TRIAL / "manifests" / "calibration.json"
    deadline = time.monotonic() + 240
    while not trigger.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    killed = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if killed:  # killed while IK was running: no IK output, no half-written file
        trial = out / TRIAL
        assert not (trial / "ik.mot").exists()
        assert not (trial / "manifests" / "ik.json").exists()
    done = _biofatigue("preprocess", str(dataset), "--out", str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    if killed:
        statuses = json.loads((out / TRIAL / "trial.json").read_text())["stages"]
        by = {s["stage"]: s["status"] for s in statuses}
        assert by["orientations"] == "done" and by["calibration"] == "done" and by["ik"] == "ok"
    return out


def _bytes(trial: Path) -> dict[str, bytes]:
    return {name: (trial / name).read_bytes() for name in DETERMINISTIC}


def _statuses(run) -> dict[str, str]:
    return {s.stage: s.status for s in run.reports_[0].stages}


def test_outputs_summary_and_provenance(dataset, run_dir):
    trial = run_dir / TRIAL
    for name in OUTPUTS:
        assert (trial / name).is_file(), name
    assert not [p.name for p in trial.iterdir() if p.name.startswith(".")]  # no temp files left
    summary = pd.read_csv(run_dir / "summary.csv")
    row = summary.iloc[0]
    assert (row["subject"], row["visit"], row["condition"], row["status"]) == ("sub_01", "st", "control", "ok")
    n_frames = len(read_table(trial / "ik.mot").data)
    assert row["frames"] == n_frames and row["strides"] >= 2 and row["ik_failed_frames"] == 0
    subjects = pd.read_csv(run_dir / "subjects.csv")
    info = pd.read_csv(dataset / "raw" / "subject_info.csv")
    assert subjects.loc[0, "height_cm"] == pytest.approx(info.loc[0, "height(cm)"])
    assert subjects.loc[0, "mass_kg"] == pytest.approx(info.loc[0, "weight(kg)"])
    record = json.loads((run_dir / "run.json").read_text())
    assert record["config"]["pipeline"]["stages"]["id"]["lowpass_hz"] == 6.0
    assert record["trials"] == ["sub_01/st_control"]
    manifest = json.loads((trial / "manifests" / "id.json").read_text())
    assert set(manifest["inputs"]) >= {"ik", "model"} and "id.sto" in manifest["outputs"]
    assert manifest["versions"]["opensim"] and manifest["timing_s"] > 0
    ik = read_table(trial / "ik.mot")
    assert ik.in_degrees is True
    assert "No external loads were applied" in read_table(trial / "id.sto").header
    # the model ik.mot plays on: what the IK freed is unlocked there (the GUI holds a locked
    # coordinate still), model.osim stays the calibration's; synthesis takes the IK's model
    import opensim as osim

    from biofatigue.fatiguefusion import load_source

    unlocked = json.loads((trial / "ik_report.json").read_text())["unlocked"]
    assert unlocked, "the DUO-GAIT pipeline frees the subtalar joints"
    models = [osim.Model(str(trial / f)) for f in ("ik_model.osim", "model.osim")]  # kept alive (SWIG)
    solved, calibrated = (m.getCoordinateSet() for m in models)
    for name in unlocked:
        assert not solved.get(name).getDefaultLocked() and calibrated.get(name).getDefaultLocked(), name
    assert load_source(trial, run_dir=run_dir).model_path == trial / "ik_model.osim"
    assert (run_dir / "gait_parameters.csv").is_file()


def test_torques_match_true_inverse_dynamics(dataset, run_dir):
    """Goal: R^2 >= 0.9 for hip, knee, ankle flexion moments vs ID on the true motion.

    Both sides: the subject's model, 6 Hz low-pass, no external loads; ours from IMU IK with
    the pelvis acceleration from the sacrum IMU.
    """
    ours = read_table(run_dir / TRIAL / "id.sto").data
    truth = read_table(dataset / "truth" / "sub_01" / "st_control_torques.sto").data
    assert len(ours) == len(truth)
    for coord in ("hip_flexion_r", "hip_flexion_l", "knee_angle_r", "knee_angle_l",
                  "ankle_angle_r", "ankle_angle_l"):
        x, y = ours[f"{coord}_moment"].to_numpy(), truth[f"{coord}_moment"].to_numpy()
        r2 = 1 - np.sum((x - y) ** 2) / np.sum((y - y.mean()) ** 2)
        assert r2 >= 0.9, (coord, r2)


def test_pelvis_accelerations_match_the_true_motion(dataset, run_dir):
    """IMU IK keeps the pelvis translations at rest; the ID stage takes their accelerations from
    the sacrum accelerometer and writes what it used to id_accelerations.sto. Goal: R^2 >= 0.95
    and RMSE <= 0.25 m/s^2 per axis against the true translations' accelerations (same filter).
    """
    from biofatigue.dynamics import smooth_derivatives

    cols = ["pelvis_tx", "pelvis_ty", "pelvis_tz"]
    used = read_table(run_dir / TRIAL / "id_accelerations.sto")
    assert used.in_degrees is False and "sacrum accelerometer" in used.header
    truth = read_table(dataset / "truth" / "sub_01" / "st_control_coordinates.mot").data
    assert len(used.data) == len(truth)
    true_acc = smooth_derivatives(truth.index.to_numpy(), truth[cols].to_numpy())[2]
    ik = read_table(run_dir / TRIAL / "ik.mot").data
    assert np.ptp(ik[cols].to_numpy(), axis=0).max() < 1e-9  # IK: translations at rest
    for j, c in enumerate(cols):
        x, y = used.data[c].to_numpy(), true_acc[:, j]
        r2 = 1 - np.sum((x - y) ** 2) / np.sum((y - y.mean()) ** 2)
        rmse = float(np.sqrt(np.mean((x - y) ** 2)))
        assert r2 >= 0.95 and rmse <= 0.25, (c, r2, rmse)


def test_rerun_skips_done_stages_and_recomputes_identical_bytes(dataset, run_dir, tmp_path):
    trial = run_dir / TRIAL
    before = _bytes(trial)
    mtimes = {n: (trial / n).stat().st_mtime_ns for n in OUTPUTS}

    run = Preprocess().run(dataset, run_dir)
    assert set(_statuses(run).values()) == {"done"} and run.ok_
    assert {n: (trial / n).stat().st_mtime_ns for n in OUTPUTS} == mtimes  # nothing rewritten

    (trial / "id.sto").unlink()  # a deleted output: only its stage runs again
    run = Preprocess().run(dataset, run_dir)
    st = _statuses(run)
    assert st.pop("id") == "ok" and set(st.values()) == {"done"}
    assert _bytes(trial) == before

    # a run made before the stage wrote id_accelerations.sto: its manifest does not list it
    mpath = trial / "manifests" / "id.json"
    manifest = json.loads(mpath.read_text())
    del manifest["outputs"]["id_accelerations.sto"]
    mpath.write_text(json.dumps(manifest))
    run = Preprocess().run(dataset, run_dir)
    st = _statuses(run)
    assert st.pop("id") == "ok" and set(st.values()) == {"done"}
    assert _bytes(trial) == before

    (trial / "manifests" / "events.json").write_text("{ truncated")  # a corrupt manifest
    run = Preprocess().run(dataset, run_dir)
    st = _statuses(run)
    assert st.pop("events") == "ok"
    assert set(st.values()) == {"done"}  # parameters: strides.csv came out byte-identical
    assert _bytes(trial) == before

    # A changed parameter recomputes that stage only.
    toml = Path(__file__).resolve().parents[2] / "pipelines" / "duo_gait.toml"
    text = toml.read_text().replace("lowpass_hz = 6.0", "lowpass_hz = 4.0")
    assert "lowpass_hz = 4.0" in text
    variant = tmp_path / "duo_gait_4hz.toml"
    variant.write_text(text)
    run = Preprocess(variant).run(dataset, run_dir)
    st = _statuses(run)
    assert st.pop("id") == "ok" and set(st.values()) == {"done"}
    assert (trial / "id.sto").read_bytes() != before["id.sto"]
    Preprocess().run(dataset, run_dir)  # back to the shipped pipeline for the other tests
    assert (trial / "id.sto").read_bytes() == before["id.sto"]


def test_missing_sensor_runs_what_can_run_and_exits_1(dataset, tmp_path):
    """A trial without its left-shank sensor still gets orientations, calibration, IK and ID from
    the sensors it has (the summary says which was missing: the trial is partial); without the
    sacrum sensor, IK's base, only events and gait parameters run."""
    root = tmp_path / "data"
    shutil.copytree(dataset / "raw", root / "raw")
    shutil.copytree(dataset / "interim", root / "interim")
    (root / "interim" / "OG_st_control" / "sub_01" / "LL.csv").unlink()
    out = tmp_path / "run"
    proc = _biofatigue("preprocess", str(root), "--out", str(out), "--workers", "2")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "partial" in proc.stdout
    row = pd.read_csv(out / "summary.csv").iloc[0]
    assert row["status"] == "partial" and "LL.csv missing" in row["message"]
    assert (row["orientations_status"], row["calibration_status"], row["ik_status"],
            row["id_status"]) == ("ok",) * 4
    trial = out / TRIAL
    from biofatigue.io import read_orientations
    assert "tibia_l_imu" not in read_orientations(trial / "orientations.sto").labels
    assert (trial / "ik.mot").is_file() and (trial / "id.sto").is_file()

    (root / "interim" / "OG_st_control" / "sub_01" / "SA.csv").unlink()
    out = tmp_path / "run2"
    proc = _biofatigue("preprocess", str(root), "--out", str(out), "--workers", "2")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    row = pd.read_csv(out / "summary.csv").iloc[0]
    assert row["orientations_status"] == "failed" and "SA.csv" in row["message"]
    assert (row["calibration_status"], row["ik_status"], row["id_status"]) == ("skipped",) * 3
    assert row["events_status"] == "ok" and row["parameters_status"] == "ok" and row["strides"] >= 2
    trial = out / TRIAL
    assert (trial / "strides.csv").is_file()
    assert not (trial / "ik.mot").exists() and not (trial / "id.sto").exists()
    assert not [p.name for p in trial.iterdir() if p.name.startswith(".")]


def test_single_trial_commands(dataset, run_dir, tmp_path, capsys):
    from biofatigue.cli.main import cli

    trial = run_dir / TRIAL
    runner = CliRunner()
    res = runner.invoke(cli, ["-q", "id", str(trial / "ik.mot"), "--out", str(tmp_path / "id.sto"),
                              "--model", str(trial / "model.osim")], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    ours = read_table(tmp_path / "id.sto").data
    assert list(ours.columns) == list(read_table(trial / "id.sto").data.columns)
    assert (tmp_path / "id.sto.run.json").is_file()

    folder = dataset / "interim" / "OG_st_control" / "sub_01"
    res = runner.invoke(cli, ["-q", "events", str(folder), "--out", str(tmp_path / "strides.csv")],
                        catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "strides.csv").read_bytes() == (trial / "strides.csv").read_bytes()

    # ik on an OpenSense table: the standing window and the first second of walking
    from biofatigue.io import read_orientations, write_orientations

    cal = json.loads((trial / "calibration.json").read_text())
    window = f"{cal['window_s'][0]}:{cal['window_s'][1]}"
    table = read_orientations(trial / "orientations.sto")
    keep = table.time_s <= cal["window_s"][1] + 1.0
    short = type(table)(table.time_s[keep], table.labels, table.quaternions[keep], table.metadata, table.header)
    write_orientations(tmp_path / "short.sto", short)
    res = runner.invoke(cli, ["-q", "ik", str(tmp_path / "short.sto"), "--out", str(tmp_path / "ik.mot"),
                              "--model", str(trial / "model.osim"), "--calibration-window", window],
                        catch_exceptions=False)
    assert res.exit_code == 0, res.output
    ik = read_table(tmp_path / "ik.mot")
    assert ik.in_degrees is True and len(ik.data) == int(keep.sum())
    assert (tmp_path / "ik.osim").is_file() and (tmp_path / "ik.mot.run.json").is_file()
    # standing in the default pose during the calibration window: pelvis tilt ~ 0
    t = ik.data.index.to_numpy()
    still = (t >= cal["window_s"][0]) & (t <= cal["window_s"][1])
    assert np.max(np.abs(ik.data.loc[still, "pelvis_tilt"])) < 2.0
    rec = json.loads((tmp_path / "ik.mot.run.json").read_text())
    assert "ik" in json.dumps(rec) and '"thighless": "auto"' in json.dumps(rec)

    # solver options: recorded in the provenance; an OpenSense .sto has no accelerometers, so the
    # thigh-less fit cannot be forced on, and a non-positive accuracy is refused
    res = runner.invoke(cli, ["-q", "ik", str(tmp_path / "short.sto"), "--out", str(tmp_path / "ik2.mot"),
                              "--model", str(trial / "model.osim"), "--calibration-window", window,
                              "--accuracy", "1e-5", "--thighless", "off", "--unlock", "subtalar_angle_r"],
                        catch_exceptions=False)
    assert res.exit_code == 0, res.output
    rec = json.dumps(json.loads((tmp_path / "ik2.mot.run.json").read_text()))
    assert '"accuracy": 1e-05' in rec and '"thighless": "off"' in rec
    # the model written beside the motion frees what --unlock freed, and keeps the other locks
    import opensim as osim

    written = osim.Model(str(tmp_path / "ik2.osim"))
    coords = written.getCoordinateSet()
    assert not coords.get("subtalar_angle_r").getDefaultLocked()
    assert coords.get("subtalar_angle_l").getDefaultLocked()
    from biofatigue.cli.main import main

    for bad, message in ((["--thighless", "on"], "accelerations"), (["--accuracy", "0"], "accuracy")):
        code = main(["-q", "ik", str(tmp_path / "short.sto"), "--out", str(tmp_path / "ik3.mot"),
                     "--model", str(trial / "model.osim"), "--calibration-window", window, *bad])
        assert code == 2 and message in capsys.readouterr().err
        assert not (tmp_path / "ik3.mot").exists()


@pytest.mark.parametrize("seed", [1])
def test_killed_at_a_random_moment_resumes_to_identical_bytes(dataset, run_dir, tmp_path, seed):
    """SIGKILL at a seeded random moment of a fresh run, then a rerun: the outputs are byte for
    byte those of the uninterrupted run (run records aside), and no temporary file is left."""
    out = tmp_path / "run"
    delay = float(np.random.default_rng(seed).uniform(0.5, 8.0))
    proc = subprocess.Popen([str(BIN), "-q", "preprocess", str(dataset), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = _biofatigue("preprocess", str(dataset), "--out", str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    assert _bytes(out / TRIAL) == _bytes(run_dir / TRIAL)
    left = [p for p in (out / TRIAL).rglob("*") if p.name.startswith(".") or p.name.endswith(".tmp")]
    assert not left, left
