"""Issue 14.2 and 14.8 for ``biofatigue id``: the angle unit is decided explicitly and recorded;
--lowpass-hz 0 is refused ('none' is the spelling of no filter); a motion without the model's
free coordinates is refused."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import assert_one_line_error, checksums, run, write_mot


def _pendulum(path: Path) -> Path:
    from biofatigue._opensim import opensim

    osim = opensim()
    model = osim.Model()
    model.setName("pendulum")
    model.setGravity(osim.Vec3(0, -9.81, 0))
    bob = osim.Body("bob", 2.5, osim.Vec3(0, -0.6, 0), osim.Inertia(0.04, 0.04, 0.04))
    model.addBody(bob)
    pin = osim.PinJoint("pin", model.getGround(), osim.Vec3(0), osim.Vec3(0), bob, osim.Vec3(0),
                        osim.Vec3(0))
    pin.updCoordinate().setName("swing")
    model.addJoint(pin)
    model.finalizeConnections()
    model.printToXML(str(path))
    return path


def _swing(path: Path, in_degrees: str | None) -> Path:
    t = np.arange(0, 1.0, 0.01)
    q = 20.0 * np.sin(2 * math.pi * t)  # degrees
    return write_mot(path, {"swing": q.tolist()}, t.tolist(), in_degrees=in_degrees)


def test_header_without_in_degrees_is_refused(tmp_path, capsys):
    mot = _swing(tmp_path / "ik.mot", None)
    before = checksums(tmp_path)
    rc, _, err = run(["id", mot, "--out", tmp_path / "id.sto"], capsys)
    assert_one_line_error(rc, err, "ik.mot", "inDegrees", "--in-degrees")
    assert checksums(tmp_path) == before


def test_in_degrees_option_decides_and_is_recorded(tmp_path, capsys):
    model = _pendulum(tmp_path / "p.osim")
    mot = _swing(tmp_path / "ik.mot", None)
    rc, _, err = run(["id", mot, "--model", model, "--out", tmp_path / "deg.sto", "--in-degrees", "yes"],
                     capsys)
    assert rc == 0, err
    record = json.loads((tmp_path / "deg.sto.run.json").read_text())["config"]
    assert record["in_degrees"] is True and record["in_degrees_from"] == "--in-degrees"
    rc, _, err = run(["id", mot, "--model", model, "--out", tmp_path / "rad.sto", "--in-degrees", "no"],
                     capsys)
    assert rc == 0, err
    from biofatigue.io import read_table

    deg = read_table(tmp_path / "deg.sto").data["swing_moment"].abs().max()
    rad = read_table(tmp_path / "rad.sto").data["swing_moment"].abs().max()
    assert deg < 20 < rad  # 20 deg amplitude: ~ m g l sin(20 deg); read as radians: far more


def test_in_degrees_contradicting_the_header_is_refused(tmp_path, capsys):
    mot = _swing(tmp_path / "ik.mot", "yes")
    rc, _, err = run(["id", mot, "--out", tmp_path / "id.sto", "--in-degrees", "no"], capsys)
    assert_one_line_error(rc, err, "ik.mot", "contradicts")


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf", "off", "abc"])
def test_lowpass_must_be_positive_or_none(tmp_path, capsys, value):
    mot = _swing(tmp_path / "ik.mot", "yes")
    rc, _, err = run(["id", mot, "--out", tmp_path / "id.sto", "--lowpass-hz", value], capsys)
    assert_one_line_error(rc, err, "--lowpass-hz", "'none'")
    assert not (tmp_path / "id.sto").exists()


def test_lowpass_none_is_no_filter(tmp_path, capsys):
    model = _pendulum(tmp_path / "p.osim")
    mot = _swing(tmp_path / "ik.mot", "yes")
    rc, _, err = run(["id", mot, "--model", model, "--out", tmp_path / "id.sto", "--lowpass-hz", "none"],
                     capsys)
    assert rc == 0, err
    assert json.loads((tmp_path / "id.sto.run.json").read_text())["config"]["stage"]["lowpass_hz"] is None


def test_motion_lacking_free_coordinates_is_refused(tmp_path, capsys):
    t = np.arange(0, 1.0, 0.01)
    mot = write_mot(tmp_path / "ik.mot", {"knee_angle_r": (10 * np.sin(t)).tolist()}, t.tolist())
    before = checksums(tmp_path)
    rc, _, err = run(["id", mot, "--out", tmp_path / "id.sto"], capsys)
    assert_one_line_error(rc, err, "ik.mot", "lacks gait coordinates", "missing")
    assert checksums(tmp_path) == before


def test_motion_with_the_gait_coordinates_but_no_arms_runs(tmp_path, capsys):
    from biofatigue.consts import DEFAULT_MOTION_COORDINATES

    t = np.arange(0, 0.3, 0.01)
    cols = {c: (0.0 * t + (0.9 if c == "pelvis_ty" else 0.0) + 5 * np.sin(t)).tolist()
            for c in DEFAULT_MOTION_COORDINATES}
    mot = write_mot(tmp_path / "ik.mot", cols, t.tolist())
    rc, _, err = run(["id", mot, "--out", tmp_path / "id.sto"], capsys)
    assert rc == 0, err
    from biofatigue.io import read_table

    assert "arm_flex_r" in read_table(tmp_path / "id.sto").header  # noted, as before
