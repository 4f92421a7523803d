"""Gait events on real treadmill walking (../shared/real/tripod) vs the Zebris pressure plate.

Issue 13, point 2 (open): stance times are short of the plate's on every run. The figures per
run and foot come from ``benchmarks/bench_real_events.py``; this test is the goal (median stance
within 20 ms of the plate, median stride within 10 ms) and is expected to fail until the detector
is fixed (strict: it starts failing loudly the day it passes).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


def _figures(tripod_dir):
    from bench_real_events import measure

    from biofatigue.events import ImuEventConfig

    return measure(tripod_dir, ImuEventConfig())


def test_real_strides_detected_on_every_run_and_foot(tripod_dir):
    table = _figures(tripod_dir)
    assert len(table) == 4 and (table["strides"] > 80).all()
    # stride times within 20 ms of the plate already (the 10 ms goal is in the test below)
    assert ((table["stride_s"] - table["stride_plate_s"]).abs() < 0.020).all(), table


@pytest.mark.xfail(strict=True, reason="issue 13 point 2 open: stance 84-102 ms short of the plate")
def test_stance_and_stride_match_pressure_plate_on_every_run(tripod_dir):
    table = _figures(tripod_dir)
    assert (table["stance_minus_plate_ms"].abs() <= 20.0).all(), table
    assert ((table["stride_s"] - table["stride_plate_s"]).abs() <= 0.010).all(), table
