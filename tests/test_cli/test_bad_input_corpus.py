"""Issue 14: the bad-input corpus. One table of cases (command, input, a fragment of the expected
message), covering every reader (Physilog raw and interim, OpenSense .sto, .mot/.sto tables, stride
tables, subject info, TOML, checkpoints) and every command's numeric options.

Each case: exit status 2, one line on stderr naming the file and line (or the option), no
traceback, and no file created or changed anywhere under the case's folder (checksums before and
after). Inputs are tiny, so each case runs in well under a second or two (OpenSim is imported
once).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, checksums, run, write_mot

FS = 128.0


# ------------------------------------------------------------------------------ input makers
def physilog(path: Path, n: int = 400, quaternions: bool = True) -> Path:
    from biofatigue.datasets import write_physilog

    t = (np.arange(n) + 1) / FS
    gyr = np.zeros((n, 3))
    gyr[:, 2] = 0.5 * np.sin(2 * np.pi * t)
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if quaternions else None
    return write_physilog(path, t, gyr, acc, q, created="2022-01-01 09:00:00")


def interim(path: Path, n: int = 400) -> Path:
    from biofatigue.datasets import write_interim

    t = (np.arange(n) + 101) / FS
    gyr = np.zeros((n, 3))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    return write_interim(path, t, gyr, acc, index=np.arange(100, 100 + n))


def orientations(path: Path) -> Path:
    from biofatigue.io import OrientationTable, write_orientations

    t = np.arange(0, 0.5, 0.01)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 2, 1))
    return write_orientations(path, OrientationTable(t, ["pelvis_imu", "torso_imu"], q))


def motion(path: Path, in_degrees: str | None = "yes") -> Path:
    t = np.arange(0, 0.5, 0.01)
    return write_mot(path, {"knee_angle_r": (10 * np.sin(t)).tolist(),
                            "hip_flexion_r": (20 * np.cos(t)).tolist()}, t.tolist(), in_degrees)


def torques(path: Path) -> Path:
    t = np.arange(0, 0.5, 0.01)
    return write_mot(path, {"hip_flexion_r_moment": (50 * np.sin(t)).tolist(),
                            "knee_angle_r_moment": (30 * np.cos(t)).tolist()}, t.tolist(), "no")


STRIDES = ("foot,ic_samples,fo_samples,stance_times,swing_times,is_outlier,turning_step\n"
           "right,10,60,0.6,0.4,False,False\nright,140,190,0.6,0.4,False,False\n")
SUBJECT_INFO = ("sub,sex,age,height(cm),weight(kg),leg_length(cm),dual_task_visit\n"
                "sub_01,m,30,175,70,90,1\n")


def set_line(path: Path, lineno: int, text: str) -> Path:
    """Replace line ``lineno`` (1-based) of a file."""
    lines = path.read_text().splitlines()
    lines[lineno - 1] = text
    path.write_text("\n".join(lines) + "\n")
    return path


def set_cell(path: Path, lineno: int, column: int, value: str, sep: str) -> Path:
    lines = path.read_text().splitlines()
    cells = lines[lineno - 1].split(sep)
    cells[column] = value
    lines[lineno - 1] = sep.join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path


def label_line(path: Path) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), start=1)
                if line.startswith("time"))


def dataset_root(d: Path, info: str = SUBJECT_INFO) -> Path:
    root = d / "ds"
    interim(root / "interim" / "OG_st_control" / "sub_01" / "SA.csv")
    (root / "raw").mkdir(parents=True, exist_ok=True)
    (root / "raw" / "subject_info.csv").write_text(info)
    return root


def model_folder(d: Path) -> Path:
    """A checkpoint folder written by biofatigue's own save_model (tiny, untrained)."""
    import torch

    from biofatigue.learn._checkpoint import save_model
    from biofatigue.learn._config import SurrogateConfig

    run_dir = d / "run"
    shapes = {"n_in": 2, "n_out": 2, "n_frames": 300, "input_columns": ["a", "b"],
              "output_columns": ["c", "d"]}
    save_model(run_dir / "models" / "id", "id", {"w": torch.zeros(2)}, section=SurrogateConfig(),
               shapes=shapes, normalization={}, metrics={}, seed=0, data={})
    return run_dir


def rehash(folder: Path) -> None:
    from biofatigue.provenance import sha256_file

    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["sha256"] = {f: sha256_file(folder / f) for f in manifest["sha256"]}
    (folder / "manifest.json").write_text(json.dumps(manifest))


# ----------------------------------------------------------------------------------- cases
@dataclass
class Case:
    id: str
    setup: Callable[[Path], list]  # writes the inputs under the folder, returns the arguments
    fragment: Callable[[Path], str] | str  # expected in the one-line message


def _fragment(case: Case, d: Path) -> str:
    return case.fragment(d) if callable(case.fragment) else case.fragment


def _events(make):
    def setup(d):
        make(d)
        return ["events", d / "RF.csv", "--out", d / "s.csv"]
    return setup


def _ik(make, *extra):
    def setup(d):
        make(d)
        return ["ik", d / "o.sto", "--out", d / "ik.mot", *extra]
    return setup


def _id(make, *extra):
    def setup(d):
        make(d)
        return ["id", d / "m.mot", "--out", d / "id.sto", *extra]
    return setup


def _simulate(make, *extra):
    def setup(d):
        make(d)
        return ["fatigue", "simulate", "--torques", d / "t.sto", "--out", d / "f.sto",
                "--mass-kg", "70", *extra]
    return setup


def _profile(text, *extra):
    def setup(d):
        (d / "s.csv").write_text(text)
        return ["tempo", "profile", d / "s.csv", "--out", d / "p.json", *extra]
    return setup


def _encode(make):
    def setup(d):
        make(d)
        (d / "s.csv").write_text(STRIDES)
        return ["tempo", "encode", "--motion", d / "m.mot", "--strides", d / "s.csv",
                "--out", d / "e.mot", "--map", d / "e.json"]
    return setup


def _info(text):
    def setup(d):
        return ["dataset", "info", dataset_root(d, text)]
    return setup


def _train_toml(text):
    def setup(d):
        (d / "run").mkdir()
        (d / "bad.toml").write_text(text)
        return ["train", d / "run", "--config", d / "bad.toml", "--models", "id"]
    return setup


def _models_info(damage):
    def setup(d):
        run_dir = model_folder(d)
        damage(run_dir / "models" / "id")
        return ["models", "info", run_dir]
    return setup


def _huge_d_model(folder: Path) -> None:
    cfg = json.loads((folder / "config.json").read_text())
    cfg["architecture"]["d_model"] = 10_000_000
    (folder / "config.json").write_text(json.dumps(cfg))
    rehash(folder)


def _option(command: list, option: str, value: str, make=None):
    """A command with one bad numeric option; inputs made valid by ``make``."""
    def setup(d):
        if make is not None:
            make(d)
        return [a.format(d=d) if isinstance(a, str) else a for a in command] + [option, value]
    return Case(f"{command[0]} {option} {value}", setup, option)


def _valid_inputs(d: Path) -> None:
    orientations(d / "o.sto")
    motion(d / "m.mot")
    torques(d / "t.sto")
    physilog(d / "rec" / "RF.csv")
    physilog(d / "rec" / "SA.csv")
    (d / "s.csv").write_text(STRIDES)
    (d / "run").mkdir()


CASES = [
    # Physilog raw export (events reads gyroscope + accelerometer)
    Case("physilog 0 bytes", _events(lambda d: (d / "RF.csv").write_bytes(b"")), "RF.csv"),
    Case("physilog header", _events(lambda d: set_line(physilog(d / "RF.csv"), 1, "Gait Down")),
         "RF.csv:1"),
    Case("physilog units", _events(lambda d: set_line(physilog(d / "RF.csv"), 7, "[s],[furlong],[deg/s],"
                                                      "[deg/s],[g],[g],[g],[mBar],[degree C],[],[],[],[],")),
         "RF.csv:7"),
    Case("physilog text cell", _events(lambda d: set_cell(physilog(d / "RF.csv"), 20, 2, "abc", ",")),
         "RF.csv:20"),
    Case("physilog extra field", _events(lambda d: set_line(
        physilog(d / "RF.csv"), 20, (physilog(d / "RF.csv").read_text().splitlines()[19] + ",7"))),
        "RF.csv:20"),
    Case("physilog truncated", _events(lambda d: (d / "RF.csv").write_text(
        "".join(physilog(d / "RF.csv").read_text().splitlines(True)[:5]))), "RF.csv"),
    # interim (cut) file
    Case("interim header", _events(lambda d: set_line(interim(d / "RF.csv"), 1, ",time,GyrX")), "RF.csv:1"),
    Case("interim text cell", _events(lambda d: set_cell(interim(d / "RF.csv"), 30, 3, "x", ",")),
         "RF.csv:30"),
    Case("interim extra field", _events(lambda d: set_line(
        interim(d / "RF.csv"), 30, interim(d / "RF.csv").read_text().splitlines()[29] + ",1")),
        "RF.csv:30"),
    # OpenSense orientations
    Case("sto NaN quaternion", _ik(lambda d: set_cell(orientations(d / "o.sto"),
                                                      label_line(d / "o.sto") + 3, 1, "nan,0,0,0", "\t")),
         lambda d: f"o.sto:{label_line(d / 'o.sto') + 3}"),
    Case("sto text quaternion", _ik(lambda d: set_cell(orientations(d / "o.sto"),
                                                       label_line(d / "o.sto") + 3, 2, "a,b,c,d", "\t")),
         lambda d: f"o.sto:{label_line(d / 'o.sto') + 3}"),
    Case("sto |q| = 2", _ik(lambda d: set_cell(orientations(d / "o.sto"),
                                               label_line(d / "o.sto") + 3, 2, "2,0,0,0", "\t")),
         lambda d: f"o.sto:{label_line(d / 'o.sto') + 3}"),
    Case("sto no endheader", _ik(lambda d: (d / "o.sto").write_text("DataType=Quaternion\ntime\tx\n")),
         "o.sto"),
    # .mot coordinates (id)
    Case("mot no inDegrees", _id(lambda d: motion(d / "m.mot", None)), "inDegrees"),
    Case("mot text cell", _id(lambda d: set_cell(motion(d / "m.mot"), label_line(d / "m.mot") + 5, 1,
                                                 "oops", "\t")),
         lambda d: f"m.mot:{label_line(d / 'm.mot') + 5}"),
    Case("mot time decreasing", _id(lambda d: set_cell(motion(d / "m.mot"), label_line(d / "m.mot") + 5,
                                                       0, "0.0", "\t")),
         lambda d: f"m.mot:{label_line(d / 'm.mot') + 5}"),
    Case("mot duplicate column", _id(lambda d: set_line(motion(d / "m.mot"), label_line(d / "m.mot"),
                                                        "time\tknee_angle_r\tknee_angle_r")),
         lambda d: f"m.mot:{label_line(d / 'm.mot')}"),
    Case("mot ragged row", _id(lambda d: set_line(motion(d / "m.mot"), label_line(d / "m.mot") + 4,
                                                  "0.03\t1.0")),
         lambda d: f"m.mot:{label_line(d / 'm.mot') + 4}"),
    Case("mot no endheader", _id(lambda d: (d / "m.mot").write_text("inDegrees=yes\ntime\tq\n0\t1\n")),
         "m.mot"),
    # .sto torques (fatigue simulate) and motions (tempo encode)
    Case("torques NaN", _simulate(lambda d: set_cell(torques(d / "t.sto"), label_line(d / "t.sto") + 9,
                                                     2, "nan", "\t")),
         lambda d: f"t.sto:{label_line(d / 't.sto') + 9}"),
    Case("torques 1e300", _simulate(lambda d: set_cell(torques(d / "t.sto"), label_line(d / "t.sto") + 9,
                                                       1, "1e300", "\t")),
         lambda d: f"t.sto:{label_line(d / 't.sto') + 9}"),
    Case("tempo motion NaN", _encode(lambda d: set_cell(motion(d / "m.mot"), label_line(d / "m.mot") + 7,
                                                        1, "nan", "\t")),
         lambda d: f"m.mot:{label_line(d / 'm.mot') + 7}"),
    # stride tables
    Case("strides extra field", _profile(STRIDES + "right,300,350,0.6,0.4,False,False,9\n"), "s.csv:4"),
    Case("strides 0 bytes", _profile(""), "s.csv"),
    Case("strides no event columns", _profile("a,b\n1,2\n"), "s.csv"),
    # subject info
    Case("subject info extra field", _info(SUBJECT_INFO + "sub_02,f,31,160,60,80,1,x\n"),
         "subject_info.csv:3"),
    Case("subject info text height", _info(SUBJECT_INFO.replace("175", "tall")), "subject_info.csv:2"),
    Case("subject info duplicate", _info(SUBJECT_INFO + "sub_01,f,31,160,60,80,2\n"), "subject_info.csv"),
    # TOML
    Case("train toml syntax", _train_toml("[id\nd_model = 8\n"), "bad.toml"),
    Case("train toml huge size", _train_toml("[id]\nd_model = 10000000\n"), "id.d_model"),
    Case("train toml unknown key", _train_toml("[id]\nwidth = 8\n"), "id.width"),
    Case("pipeline toml", lambda d: [(d / "p.toml").write_text("[stages\n") and "preprocess",
                                     dataset_root(d), "--out", d / "out", "--pipeline", d / "p.toml"],
         "p.toml"),
    # checkpoints
    Case("checkpoint tampered", _models_info(lambda f: (f / "weights.pt").write_bytes(b"x")), "weights.pt"),
    Case("checkpoint re-hashed huge", _models_info(_huge_d_model), "d_model"),
    Case("checkpoint no manifest", _models_info(lambda f: (f / "manifest.json").unlink()), "manifest.json"),
    # numeric options, every command
    _option(["ik", "{d}/o.sto", "--out", "{d}/ik.mot"], "--height-cm", "nan", _valid_inputs),
    _option(["ik", "{d}/o.sto", "--out", "{d}/ik.mot"], "--mass-kg", "1e9", _valid_inputs),
    _option(["ik", "{d}/o.sto", "--out", "{d}/ik.mot"], "--accuracy", "nan", _valid_inputs),
    _option(["ik", "{d}/o.sto", "--out", "{d}/ik.mot"], "--sensor-to-opensim", "inf,0,0", _valid_inputs),
    _option(["ik", "{d}/o.sto", "--out", "{d}/ik.mot"], "--calibration-window", "0:nan", _valid_inputs),
    _option(["events", "{d}/rec/RF.csv", "--out", "{d}/s2.csv"], "--stance-threshold-rad-s", "-1",
            _valid_inputs),
    _option(["events", "{d}/rec/RF.csv", "--out", "{d}/s2.csv"], "--stance-threshold-rad-s", "nan",
            _valid_inputs),
    _option(["id", "{d}/m.mot", "--out", "{d}/id.sto"], "--height-cm", "1e9", _valid_inputs),
    _option(["id", "{d}/m.mot", "--out", "{d}/id.sto"], "--mass-kg", "1e9", _valid_inputs),
    _option(["id", "{d}/m.mot", "--out", "{d}/id.sto"], "--lowpass-hz", "0", _valid_inputs),
    _option(["fatigue", "simulate", "--torques", "{d}/t.sto", "--out", "{d}/f.sto"], "--level", "2",
            _valid_inputs),
    _option(["fatigue", "simulate", "--torques", "{d}/t.sto", "--out", "{d}/f.sto"], "--mass-kg", "1e9",
            _valid_inputs),
    _option(["fatigue", "simulate", "--torques", "{d}/t.sto", "--out", "{d}/f.sto"], "--lambda", "nan",
            _valid_inputs),
    _option(["fatigue", "simulate", "--torques", "{d}/t.sto", "--out", "{d}/f.sto"], "--time-scale", "0",
            _valid_inputs),
    _option(["fatigue", "simulate", "--torques", "{d}/t.sto", "--out", "{d}/f.sto"], "--mvt",
            "knee_angle_r=nan,1", _valid_inputs),
    _option(["fatigue", "pinn", "--out", "{d}/pinn"], "--adam-steps", "-1"),
    _option(["fatigue", "pinn", "--out", "{d}/pinn"], "--lbfgs-steps", "-5"),
    _option(["tempo", "profile", "{d}/s.csv"], "--rate-hz", "0", _valid_inputs),
    _option(["model", "build", "{d}/m.osim"], "--height-cm", "0"),
    _option(["model", "build", "{d}/m.osim"], "--mass-kg", "1e9"),
    _option(["convert", "orientations", "{d}/rec", "{d}/o2.sto", "--sensors", "SA,RF",
             "--source", "ahrs"], "--gain", "nan", _valid_inputs),
    _option(["train", "{d}/run"], "--epochs", "0", _valid_inputs),
    _option(["train", "{d}/run"], "--epochs", "1000000000000", _valid_inputs),
    _option(["train", "{d}/run"], "--seed", "-1", _valid_inputs),
    _option(["train", "{d}/run"], "--threads", "-1", _valid_inputs),
    _option(["models", "transfer", "{d}/run"], "--max-stances", "0", _valid_inputs),
    _option(["preprocess", "{d}/run", "--out", "{d}/out"], "--workers", "0", _valid_inputs),
    _option(["evaluate", "{d}/run"], "--max-stances", "0", _valid_inputs),
    _option(["evaluate", "{d}/run"], "--seeds", "0,x", _valid_inputs),
    _option(["evaluate", "{d}/run"], "--seeds", "-1", _valid_inputs),
    *(_option(["synthesize", "{d}/run", "{d}/m.mot", "--profile", "sub_02", "--out", "{d}/x.mot"], opt, val,
              _valid_inputs)
      for opt, val in (("--intensity", "1.5"), ("--intensity", "nan"), ("--mass-kg", "1e9"),
                       ("--height-cm", "nan"), ("--seed", "-1"))),
    _option(["demo"], "--workers", "0"),
    _option(["report", "{d}/run"], "--workers", "0", _valid_inputs),
    _option(["dataset", "synth", "{d}/syn"], "--minutes", "0"),
    _option(["dataset", "synth", "{d}/syn"], "--subjects", "99"),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(case, tmp_path, capsys, monkeypatch):
    d = tmp_path / "case"
    d.mkdir()
    monkeypatch.chdir(d)  # whatever a command might write in the working folder is seen too
    args = case.setup(d)
    before = checksums(d)
    rc, _, err = run(args, capsys)
    assert_one_line_error(rc, err, _fragment(case, d))
    assert checksums(d) == before
