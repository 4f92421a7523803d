"""Issue 14.1: no command writes over one of its inputs (same path, symlink, hard link, or a file
it writes beside its output); it refuses before any work, naming both, and changes nothing."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cli_helpers import assert_one_line_error, checksums, run, write_mot


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "RF.csv").write_text("raw sensor recording\n")
    (tmp_path / "rec" / "SA.csv").write_text("raw sensor recording\n")
    write_mot(tmp_path / "IK.mot", {"knee_angle_r": [1.0, 2.0, 3.0]}, [0.0, 0.01, 0.02])
    (tmp_path / "X.sto").write_text("torques\n")
    (tmp_path / "X.sto.run.json").write_text("{}\n")
    (tmp_path / "O.sto").write_text("orientations\n")
    (tmp_path / "M.osim").write_text("<OpenSimDocument/>\n")
    (tmp_path / "s.csv").write_text("ic_samples,fo_samples\n1,2\n")
    (tmp_path / "j.json").write_text("{}\n")
    (tmp_path / "ds" / "raw").mkdir(parents=True)
    (tmp_path / "ds" / "interim").mkdir()
    (tmp_path / "run" / "models").mkdir(parents=True)
    (tmp_path / "run" / "models" / "train.toml").write_text("seed = 1\n")
    os.symlink(tmp_path / "IK.mot", tmp_path / "link.mot")
    os.link(tmp_path / "IK.mot", tmp_path / "hard.mot")
    return tmp_path


CASES = [
    (["events", "{d}/rec", "--out", "{d}/rec/RF.csv"], "RF.csv"),
    (["id", "{d}/IK.mot", "--out", "{d}/IK.mot"], "motion"),
    (["id", "{d}/IK.mot", "--out", "{d}/link.mot"], "motion"),
    (["id", "{d}/IK.mot", "--out", "{d}/hard.mot"], "motion"),
    (["id", "{d}/IK.mot", "--model", "{d}/M.osim", "--out", "{d}/M.osim"], "model"),
    (["fatigue", "simulate", "--torques", "{d}/X.sto", "--out", "{d}/X.sto"], "torques"),
    (["fatigue", "simulate", "--torques", "{d}/X.sto.run.json", "--out", "{d}/X.sto"], "record"),
    (["fatigue", "simulate", "--torques", "{d}/IK.mot", "--out", "{d}/f.sto", "--plot", "{d}/f.sto"],
     "same file"),
    (["tempo", "encode", "--motion", "{d}/IK.mot", "--strides", "{d}/s.csv", "--out", "{d}/IK.mot",
      "--map", "{d}/m.json"], "motion"),
    (["tempo", "encode", "--motion", "{d}/IK.mot", "--strides", "{d}/s.csv", "--out", "{d}/e.mot",
      "--map", "{d}/s.csv"], "stride table"),
    (["tempo", "encode", "--motion", "{d}/IK.mot", "--strides", "{d}/s.csv", "--out", "{d}/e.mot",
      "--map", "{d}/e.mot"], "same file"),
    (["tempo", "decode", "--encoded", "{d}/IK.mot", "--map", "{d}/j.json", "--out", "{d}/j.json"],
     "tempo map"),
    (["tempo", "profile", "{d}/s.csv", "--out", "{d}/s.csv"], "stride table"),
    (["ik", "{d}/O.sto", "--out", "{d}/O.sto"], "orientations"),
    (["ik", "{d}/O.sto", "--model", "{d}/M.osim", "--out", "{d}/M.mot"], "calibrated model"),
    (["model", "build", "{d}/M.osim", "--model", "{d}/M.osim"], "--model"),
    (["convert", "orientations", "{d}/rec", "{d}/rec/SA.csv"], "SA.csv"),
    (["preprocess", "{d}/ds", "--out", "{d}/ds"], "--out"),
    (["train", "{d}/run", "--config", "{d}/run/models/train.toml"], "--config"),
    (["preprocess", "{d}/ds", "--out", "{d}/ds/raw/run"], "--out"),
]


@pytest.mark.parametrize("args,fragment", [c for c in CASES if c[1] is not None],
                         ids=lambda v: " ".join(v[:3]) if isinstance(v, list) else None)
def test_output_over_an_input_is_refused(files, capsys, args, fragment):
    before = checksums(files)
    rc, _, err = run([a.format(d=files) for a in args], capsys)
    assert_one_line_error(rc, err, fragment)
    assert "write over" in err or "same file" in err or "among the dataset" in err
    assert checksums(files) == before


def test_the_message_names_output_and_input(files, capsys):
    rc, _, err = run(["id", files / "IK.mot", "--out", files / "link.mot"], capsys)
    assert_one_line_error(rc, err, "link.mot", "IK.mot", "would write over the motion")
