"""Virtual IMU signals are consistent with each other and with the true motion."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biofatigue.datasets import read_physilog
from biofatigue.io import read_orientations

FS = 128.0
G = 9.80665
CASES = [("SA", "pelvis_imu"), ("LF", "calcn_l_imu"), ("RL", "tibia_r_imu"), ("RW", "hand_r_imu")]


@pytest.fixture(scope="module")
def truth(tiny_root):
    tdir = tiny_root / "truth" / "sub_01"
    return (read_orientations(tdir / "st_sensor_orientations.sto"),
            json.loads((tdir / "st_sensors.json").read_text()))


def _integrate(r0: Rotation, gyr: np.ndarray, starts: np.ndarray, n: int) -> Rotation:
    """Body-frame gyroscope integration over ``n`` samples from each start (trapezoidal rate,
    exponential map), all windows at once."""
    r = r0
    for k in range(n):
        r = r * Rotation.from_rotvec(0.5 * (gyr[starts + k] + gyr[starts + k + 1]) / FS)
    return r


@pytest.mark.parametrize("code,label", CASES)
def test_gyroscope_integrates_to_the_orientations(tiny_root, truth, code, label):
    orient, sensors = truth
    rec = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_01" / f"{code}.csv")
    r_true = Rotation.from_quat(orient.quaternions[:, orient.labels.index(label)], scalar_first=True)
    r_meas = Rotation.from_quat(rec.quaternions, scalar_first=True)
    bias = np.asarray(sensors["sensors"][code]["gyro_bias_rad_s"])
    starts = np.arange(5 * 128, rec.n_samples - 129, 37)
    # bias removed, from the true orientation: only gyro white noise and integration error
    r = _integrate(r_true[starts], rec.gyr_rad_s - bias, starts, 128)
    clean = np.degrees((r.inv() * r_true[starts + 128]).magnitude())
    # as a user would: raw gyro from the device's own quaternion
    r = _integrate(r_meas[starts], rec.gyr_rad_s, starts, 128)
    noisy = np.degrees((r.inv() * r_meas[starts + 128]).magnitude())
    noise = sensors["noise"]
    # white gyro noise over 1 s: sigma * sqrt(3 / fs) ~ 0.06 deg; integration error < 0.2 deg
    assert np.percentile(clean, 95) < 0.35, clean.max()
    # the device quaternions add white noise (both ends) and drift, the gyro a constant bias
    bound = 3.5 * np.sqrt(6) * noise["orientation_noise_deg"] + np.degrees(np.linalg.norm(bias)) + 0.3
    assert np.median(noisy) < bound and np.percentile(noisy, 95) < 1.6 * bound


@pytest.mark.parametrize("code,label", CASES)
def test_device_quaternions_match_truth_within_noise(tiny_root, truth, code, label):
    orient, sensors = truth
    rec = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_01" / f"{code}.csv")
    np.testing.assert_allclose(orient.time_s, rec.time_s, atol=1e-5)
    r_true = Rotation.from_quat(orient.quaternions[:, orient.labels.index(label)], scalar_first=True)
    err = np.degrees((r_true.inv() * Rotation.from_quat(rec.quaternions, scalar_first=True)).magnitude())
    sigma = sensors["noise"]["orientation_noise_deg"]
    assert np.median(err) < 3 * sigma * np.sqrt(3) + 0.5     # white noise + small drift
    assert err.max() < 5.0                                     # drift stays slow


@pytest.mark.parametrize("code,label", CASES)
def test_accelerometer_reads_one_g_up_at_rest(tiny_root, truth, code, label):
    orient, sensors = truth
    rec = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_01" / f"{code}.csv")
    bias = np.asarray(sensors["sensors"][code]["acc_bias_m_s2"])
    static = slice(0, 3 * 128)
    acc = rec.acc_m_s2[static]
    assert np.linalg.norm(acc, axis=1).mean() / G == pytest.approx(1.0, abs=0.03)
    # specific force R^T (a - g) with g = (0, 0, -g) in the z-up Earth frame: +1 g up at rest
    r = Rotation.from_quat(orient.quaternions[static, orient.labels.index(label)], scalar_first=True)
    up = r.apply(acc - bias).mean(axis=0)
    np.testing.assert_allclose(up, [0.0, 0.0, G], atol=0.05)
    # one heading offset per recording: the truth's Earth frame is OpenSim ground turned about z
    assert 0.0 <= sensors["heading_offset_deg"] < 360.0


def test_accelerometer_matches_orientation_change_while_walking(tiny_root, truth):
    """Gravity seen by the pelvis sensor follows its orientation (tilt) during the walk."""
    orient, sensors = truth
    rec = read_physilog(tiny_root / "raw" / "OG_st_raw" / "sub_01" / "SA.csv")
    r = Rotation.from_quat(orient.quaternions[:, orient.labels.index("pelvis_imu")], scalar_first=True)
    bias = np.asarray(sensors["sensors"]["SA"]["acc_bias_m_s2"])
    f_earth = r.apply(rec.acc_m_s2 - bias)
    # over whole strides the pelvis' mean acceleration is ~0: the Earth-frame specific force averages to +g
    walk = slice(8 * 128, 18 * 128)
    np.testing.assert_allclose(f_earth[walk].mean(axis=0), [0, 0, G], atol=0.35)
    # and it does vary (walking accelerations of a few m/s^2)
    assert np.std(f_earth[walk, 2]) > 0.5
