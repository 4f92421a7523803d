"""Issue 14.7 (messages point to the right place) and 14.8 (too lenient) for the commands."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from cli_helpers import assert_one_line_error, checksums, run, write_mot


def _torques(path, value=None, row=None):
    from biofatigue.io import write_table

    t = np.arange(0, 1.0, 0.01)
    df = pd.DataFrame({"hip_flexion_r_moment": 50 * np.sin(2 * np.pi * t),
                       "knee_angle_r_moment": 30 * np.cos(2 * np.pi * t)}, index=pd.Index(t, name="time"))
    write_table(path, df, in_degrees=False)
    if value is not None:
        lines = path.read_text().splitlines()
        first = next(i for i, line in enumerate(lines) if line.startswith("time")) + 1
        cells = lines[first + row].split("\t")
        cells[2] = value
        lines[first + row] = "\t".join(cells)
        path.write_text("\n".join(lines) + "\n")
        return path, first + row + 1  # 1-based file line
    return path, None


@pytest.mark.parametrize("value", ["nan", "inf", "1e300"])
def test_fatigue_bad_torque_names_the_file_line(tmp_path, capsys, value):
    path, line = _torques(tmp_path / "id.sto", value, row=7)
    before = checksums(tmp_path)
    rc, _, err = run(["fatigue", "simulate", "--torques", path, "--out", tmp_path / "f.sto",
                      "--mass-kg", "70"], capsys)
    assert_one_line_error(rc, err, f"id.sto:{line}", "knee_angle_r_moment")
    assert checksums(tmp_path) == before


@pytest.mark.parametrize("option,value", [
    ("--mass-kg", "1e9"), ("--mass-kg", "0"), ("--mass-kg", "nan"), ("--level", "1.5"),
    ("--level", "nan"), ("--lambda", "-0.1"), ("--time-scale", "0"), ("--time-scale", "1e9"),
    ("--time-scale", "inf"),
])
def test_fatigue_numeric_options_are_bounded(tmp_path, capsys, option, value):
    path, _ = _torques(tmp_path / "id.sto")
    before = checksums(tmp_path)
    rc, _, err = run(["fatigue", "simulate", "--torques", path, "--out", tmp_path / "f.sto",
                      option, value], capsys)
    assert_one_line_error(rc, err, option)
    assert checksums(tmp_path) == before


def test_tempo_encode_nan_names_the_file(tmp_path, capsys):
    t = np.arange(0, 1.0, 0.01)
    q = np.sin(t)
    q[40] = np.nan
    mot = write_mot(tmp_path / "m.mot", {"knee_angle_r": q.tolist()}, t.tolist())
    (tmp_path / "s.csv").write_text("ic_samples,fo_samples\n1,20\n")
    rc, _, err = run(["tempo", "encode", "--motion", mot, "--strides", tmp_path / "s.csv",
                      "--out", tmp_path / "e.mot", "--map", tmp_path / "e.json"], capsys)
    lines = mot.read_text().splitlines()
    nan_line = next(i for i, line in enumerate(lines, start=1) if "nan" in line)
    assert_one_line_error(rc, err, f"m.mot:{nan_line}", "knee_angle_r")


def test_sacrum_file_that_is_a_folder(tmp_path, capsys):
    (tmp_path / "rec" / "SA.csv").mkdir(parents=True)
    rc, _, err = run(["ik", tmp_path / "rec", "--out", tmp_path / "ik.mot"], capsys)
    assert_one_line_error(rc, err, "SA.csv", "not a regular file", "a folder")
    assert "no sacrum" not in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_output_folder_names_the_output(tmp_path, capsys):
    path, _ = _torques(tmp_path / "id.sto")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, _, err = run(["fatigue", "simulate", "--torques", path, "--out", ro / "f.sto",
                          "--mass-kg", "70"], capsys)
    finally:
        ro.chmod(0o755)
    assert_one_line_error(rc, err, str(ro / "f.sto"))
    assert "/.f." not in err  # not the hidden temporary file


def test_stride_table_row_with_extra_fields(tmp_path, capsys):
    (tmp_path / "s.csv").write_text("stance_times,swing_times\n0.6,0.4\n0.6,0.4,9\n")
    rc, _, err = run(["tempo", "profile", tmp_path / "s.csv"], capsys)
    assert_one_line_error(rc, err, "s.csv:3", "more fields")


def test_unwritable_output_folder_names_the_output_even_as_root(tmp_path, capsys, monkeypatch):
    """As above without relying on permissions: the temporary file cannot be created."""
    import tempfile

    def refuse(dir=None, prefix="", suffix=""):
        raise PermissionError(13, "Permission denied", os.path.join(dir, prefix + "x1y2" + suffix))

    path, _ = _torques(tmp_path / "id.sto")
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    rc, _, err = run(["fatigue", "simulate", "--torques", path, "--out", tmp_path / "out" / "f.sto",
                      "--mass-kg", "70"], capsys)
    assert_one_line_error(rc, err, str(tmp_path / "out" / "f.sto"), "Permission denied")
    assert "x1y2" not in err
