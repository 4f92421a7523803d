"""Generated files parse with biofatigue.datasets and match the Physilog / interim layout exactly."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from biofatigue.consts import SENSOR_CODES, STRIDE_COLUMNS
from biofatigue.datasets import read_interim, read_physilog, read_subject_info
from biofatigue.io import read_table
from biofatigue.generator import SUBJECT_INFO_COLUMNS

GROUP_ROW = ("Time [128 hz],Gyro [128 hz],,,Accel [128 hz],,,Baro [1 hz],,Event [128 hz],"
             "Quaternion [128 hz],,,,")
NAMES_ROW = ("Time,Gyro X,Gyro Y,Gyro Z,Accel X,Accel Y,Accel Z,Pressure,Temperature,"
             "Quat W,Quat X,Quat Y,Quat Z,")
UNITS_ROW = "[s],[deg/s],[deg/s],[deg/s],[g],[g],[g],[mBar],[degree C],[],[],[],[],"


def _segments(root, sub="sub_01", visit="st"):
    return json.loads((root / "truth" / sub / f"{visit}_segments.json").read_text())["segments"]


def test_tree_layout(tiny_root, tiny_config):
    for sub in tiny_config.subjects:
        for code in SENSOR_CODES:
            assert (tiny_root / "raw" / "OG_st_raw" / sub / f"{code}.csv").is_file()
            for cond in ("control", "fatigue", "sit_to_stand"):
                assert (tiny_root / "interim" / f"OG_st_{cond}" / sub / f"{code}.csv").is_file()
        assert (tiny_root / "truth" / sub / "model.osim").is_file()
    assert not (tiny_root / "raw" / "OG_dt_raw").exists()
    for name in ("README.md", "run.json", "config.json"):
        assert (tiny_root / "truth" / name).is_file()


def test_raw_header_and_rows_plain_csv(tiny_root):
    path = tiny_root / "raw" / "OG_st_raw" / "sub_01" / "LF.csv"
    lines = path.read_text().split("\n")
    assert lines[0] == "Gait Up - Physilog data export"
    assert lines[1] == "Created on: 2022-01-01 09:00:00"
    n = int(lines[2].removeprefix("Total data points: "))
    assert lines[3] == ""
    assert lines[4] == GROUP_ROW
    assert lines[5] == NAMES_ROW
    assert lines[6] == UNITS_ROW
    data = [r for r in csv.reader(lines[7:]) if r]
    assert len(data) == n
    for row in data[:50] + data[-50:]:
        assert len(row) == 14 and row[-1] == ""           # trailing comma
        assert row[7] == "" and row[8] == ""              # no pressure / temperature
        q = np.array([float(v) for v in row[9:13]])
        assert abs(np.linalg.norm(q) - 1.0) < 1e-5
    t = np.array([float(r[0]) for r in data])
    assert t[0] == pytest.approx(1 / 128, abs=1e-5)
    assert np.allclose(np.diff(t), 1 / 128, atol=2e-5)


def test_raw_parses_with_reader(tiny_root):
    rec = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_02" / "SA.csv")
    assert rec.sampling_rate_hz == 128
    assert rec.has_quaternions
    assert rec.n_samples > 128 * 30
    assert np.all(np.isfinite(rec.gyr_rad_s)) and np.all(np.isfinite(rec.acc_m_s2))


def test_interim_plain_csv_and_reader(tiny_root):
    segs = _segments(tiny_root)
    raw = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_01" / "RL.csv")
    for cond in ("control", "fatigue", "sit_to_stand"):
        path = tiny_root / "interim" / f"OG_st_{cond}" / "sub_01" / "RL.csv"
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == ["", "timestamp", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"]
        idx = np.array([int(r[0]) for r in rows[1:]])
        assert idx[0] == segs[cond]["start_sample"] and idx[-1] == segs[cond]["stop_sample"] - 1
        assert np.all(np.diff(idx) == 1)
        rec = read_interim(path)
        # timestamps and samples are the raw recording's
        np.testing.assert_allclose(rec.time_s, raw.time_s[idx], atol=1e-5)
        np.testing.assert_allclose(rec.gyr_rad_s, raw.gyr_rad_s[idx], atol=1e-6)
        np.testing.assert_allclose(rec.acc_m_s2, raw.acc_m_s2[idx], atol=1e-4)


def test_segments_start_with_static_standing(tiny_root):
    segs = _segments(tiny_root)
    for cond in ("control", "fatigue", "sit_to_stand"):
        rec = read_interim(tiny_root / "interim" / f"OG_st_{cond}" / "sub_01" / "LL.csv")
        n3 = 3 * 128
        gyr = np.degrees(np.linalg.norm(rec.gyr_rad_s[:n3], axis=1))
        acc = np.linalg.norm(rec.acc_m_s2[:n3], axis=1) / 9.80665
        assert gyr.max() < 3.0, cond          # noise and bias only
        assert np.all(np.abs(acc - 1.0) < 0.04), cond
        w = segs[cond]["static_window_s"]
        assert w[1] - w[0] >= 3.0
        # the walk that follows does move
    rec = read_interim(tiny_root / "interim" / "OG_st_control" / "sub_01" / "LF.csv")
    assert np.degrees(np.abs(rec.gyr_rad_s[-8 * 128:])).max() > 150


def test_subject_info(tiny_root, tiny_config):
    path = tiny_root / "raw" / "subject_info.csv"
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == SUBJECT_INFO_COLUMNS
    info = read_subject_info(path)
    assert list(info.index) == list(tiny_config.subjects)
    assert info["height(cm)"].between(150, 200).all()
    assert info["weight(kg)"].between(40, 120).all()
    assert (info["leg_length(cm)"] / info["height(cm)"]).between(0.48, 0.58).all()
    assert (info["st_lac_fatigue"] > info["st_lac_baseline1"]).all()
    assert (info["st_HR_fatigue"] > info["st_HR_baseline"]).all()
    assert info["st_borg_scale"].between(6, 20).all()


def test_truth_tables(tiny_root):
    tdir = tiny_root / "truth" / "sub_01"
    segs = _segments(tiny_root)
    rec = read_interim(tiny_root / "interim" / "OG_st_fatigue" / "sub_01" / "SA.csv")
    mot = read_table(tdir / "st_fatigue_coordinates.mot")
    assert mot.in_degrees is True
    np.testing.assert_allclose(mot.data.index.to_numpy(), rec.time_s, atol=1e-5)  # same time base
    assert "pelvis_rotation" in mot.data and "pelvis_tx" in mot.data
    # 180 deg turns are in the truth
    assert np.ptp(mot.data["pelvis_rotation"]) > 170
    with open(tdir / "st_fatigue_right_foot_strides.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header[:len(STRIDE_COLUMNS)]) == STRIDE_COLUMNS
    tq = read_table(tdir / "st_fatigue_torques.sto")
    assert "hip_flexion_r_moment" in tq.data and "pelvis_ty_force" in tq.data
    assert "no external loads" in tq.header.lower()
    assert len(tq.data) == segs["fatigue"]["stop_sample"] - segs["fatigue"]["start_sample"]
    mass = json.loads((tdir / "subject.json").read_text())["mass_kg"]
    # without external loads the pelvis residual carries the body weight
    assert tq.data["pelvis_ty_force"].mean() == pytest.approx(mass * 9.80665, rel=0.15)
    sensors = json.loads((tdir / "st_sensors.json").read_text())
    for code in SENSOR_CODES:
        rv = np.asarray(sensors["sensors"][code]["mounting_rotvec_deg"])
        assert 3.0 - 1e-6 <= np.linalg.norm(rv) <= 15.0 + 1e-6
    assert 0 <= sensors["heading_offset_deg"] < 360
