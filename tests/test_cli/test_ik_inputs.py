"""Issue 14.3: ``ik`` on an OpenSense .sto validates its quaternions (zero, NaN, inf, text,
|q| = 2, three components) and --sensor-to-opensim / --calibration-window are finite numbers."""

from __future__ import annotations

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, checksums, run


def _sto(tmp_path, bad_cell: str | None = None):
    from biofatigue.io import OrientationTable, write_orientations

    t = np.arange(0, 0.2, 0.01)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 2, 1))
    path = write_orientations(tmp_path / "o.sto", OrientationTable(t, ["pelvis_imu", "torso_imu"], q))
    if bad_cell is None:
        return path, None
    lines = path.read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("time")) + 1
    row = first + 4
    cells = lines[row].split("\t")
    cells[2] = bad_cell
    lines[row] = "\t".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path, row + 1


@pytest.mark.parametrize("cell,fragment", [
    ("0,0,0,0", "not a unit quaternion"), ("nan,0,0,0", "NaN or inf"), ("1,inf,0,0", "NaN or inf"),
    ("abc,0,0,0", "not a quaternion cell"), ("2,0,0,0", "not a unit quaternion"),
    ("1,0,0", "not a quaternion cell"), ("", "not a quaternion cell"),
])
def test_bad_quaternion_cells(tmp_path, capsys, cell, fragment):
    path, line = _sto(tmp_path, cell)
    before = checksums(tmp_path)
    rc, _, err = run(["ik", path, "--out", tmp_path / "ik.mot"], capsys)
    assert_one_line_error(rc, err, f"o.sto:{line}", "torso_imu", fragment)
    assert checksums(tmp_path) == before


@pytest.mark.parametrize("option,value", [
    ("--sensor-to-opensim", "nan,0,0"), ("--sensor-to-opensim", "inf,0,0"),
    ("--sensor-to-opensim", "1,2"), ("--calibration-window", "0:nan"),
    ("--calibration-window", "-inf:2"),
])
def test_non_finite_rotation_or_window(tmp_path, capsys, option, value):
    path, _ = _sto(tmp_path)
    before = checksums(tmp_path)
    rc, _, err = run(["ik", path, "--out", tmp_path / "ik.mot", option, value], capsys)
    assert_one_line_error(rc, err, option)
    assert checksums(tmp_path) == before
