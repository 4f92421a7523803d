"""Virtual Physilog IMUs on the model's ``<body>_imu`` frames.

Frames. OpenSim ground is y up (x forward at calibration, z right). A Physilog's Earth frame is
z up with an arbitrary heading. The generator uses ``R_EG`` (ground -> Earth, x_E = x_G,
y_E = -z_G, z_E = y_G, a +90 deg rotation about x) followed by a per-recording heading offset
``Rz(heading)`` about Earth z, shared by all sensors of that recording::

    R_ES(t) = Rz(heading) R_EG R_GF(t) R_FS

with ``R_GF`` the model IMU frame's orientation (OpenSim forward kinematics) and ``R_FS`` the
sensor's mounting misalignment on its frame. Signals, in the sensor frame:

- gyroscope: ``R_GS^T omega_G`` + constant bias + white noise (rad/s);
- accelerometer: specific force ``R_ES^T (a_E - g_E)``, ``g_E = (0, 0, -9.80665)`` (equivalently
  ``R_GS^T (a_G - g_G)``), + bias + white noise (m/s^2); at rest it reads +1 g along Earth up;
- quaternion (the device's own estimate): ``D(t) R_ES(t) N(t)``: slow Earth-frame drift ``D``
  (random walks of heading and tilt) and white noise ``N`` (small random rotations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from biofatigue.consts import GRAVITY_M_S2
from biofatigue.generator._config import SensorNoiseConfig
from biofatigue.generator._random import rng_for

#: OpenSim ground (y up) -> Physilog Earth frame (z up): +90 deg about x
R_EARTH_FROM_GROUND = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
GRAVITY_GROUND_M_S2 = np.array([0.0, -GRAVITY_M_S2, 0.0])


@dataclass
class SensorTruth:
    """What one virtual sensor really did (saved in truth) and what it wrote."""

    code: str
    label: str
    mounting_quat_wxyz: np.ndarray      # R_FS, frame -> sensor
    quat_true_wxyz: np.ndarray          # (T, 4) R_ES without noise or drift
    gyr_rad_s: np.ndarray               # (T, 3) measured (noisy)
    acc_m_s2: np.ndarray                # (T, 3) measured (noisy)
    quat_wxyz: np.ndarray               # (T, 4) measured (noise + drift)
    gyr_bias_rad_s: np.ndarray
    acc_bias_m_s2: np.ndarray


def random_rotation(rng: np.random.Generator, angle_range_deg: tuple[float, float]) -> Rotation:
    """A rotation about a uniformly random axis by an angle uniform in the range."""
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rng.uniform(*angle_range_deg))
    return Rotation.from_rotvec(axis * angle)


def _random_walk(rng, n: int, fs: float, sd_per_sqrt_min: float) -> np.ndarray:
    """(n,) random walk (rad) with the given spread per sqrt(minute), smoothed over ~1 s."""
    step = np.radians(sd_per_sqrt_min) * np.sqrt(1.0 / (60.0 * fs))
    w = np.cumsum(rng.standard_normal(n) * step)
    k = max(1, int(fs))
    kernel = np.ones(k) / k
    return np.convolve(np.pad(w, (k // 2, k - 1 - k // 2), mode="edge"), kernel, mode="valid")


def heading_offset_deg(seed: int, sub: str, visit: str) -> float:
    """The recording's Earth-frame heading offset (deg, shared by its 9 sensors)."""
    return float(np.round(rng_for(seed, sub, visit, "heading").uniform(0.0, 360.0), 4))


def simulate_sensor(seed: int, sub: str, visit: str, code: str, label: str, kin, fs: float,
                    heading_deg: float, noise: SensorNoiseConfig,
                    translation_acc_m_s2: np.ndarray) -> SensorTruth:
    """Signals of one sensor from its model frame's kinematics (pelvis at the origin).

    ``translation_acc_m_s2``: (T, 3) second derivative of the pelvis translation, added to the
    frame's acceleration (the translation moves every body alike).
    """
    rng = rng_for(seed, sub, visit, "sensor", code)
    mount = random_rotation(rng, noise.mounting_misalignment_deg)
    R_fs = mount.as_matrix()
    R_gs = kin.rotation @ R_fs                                     # (T, 3, 3)
    R_eg = Rotation.from_euler("z", heading_deg, degrees=True).as_matrix() @ R_EARTH_FROM_GROUND
    R_es = Rotation.from_matrix(R_eg @ R_gs)
    n = R_gs.shape[0]
    omega_s = np.einsum("tji,tj->ti", R_gs, kin.angular_velocity_rad_s)
    a_g = kin.linear_acceleration_m_s2 + translation_acc_m_s2
    f_s = np.einsum("tji,tj->ti", R_gs, a_g - GRAVITY_GROUND_M_S2)
    gyr_bias = rng.standard_normal(3) * np.radians(noise.gyro_bias_deg_s)
    acc_bias = rng.standard_normal(3) * noise.acc_bias_g * GRAVITY_M_S2
    gyr = omega_s + gyr_bias + rng.standard_normal((n, 3)) * np.radians(noise.gyro_noise_deg_s)
    acc = f_s + acc_bias + rng.standard_normal((n, 3)) * noise.acc_noise_g * GRAVITY_M_S2
    # the device's orientation estimate: Earth-frame drift on the left, white noise on the right
    yaw = _random_walk(rng, n, fs, noise.orientation_heading_drift_deg_per_sqrt_min)
    tilt = np.stack([_random_walk(rng, n, fs, noise.orientation_tilt_drift_deg_per_sqrt_min)
                     for _ in range(2)], axis=1)
    drift = Rotation.from_rotvec(np.column_stack([tilt, yaw]))
    white = Rotation.from_rotvec(rng.standard_normal((n, 3)) * np.radians(noise.orientation_noise_deg))
    q_meas = (drift * R_es * white).as_quat(scalar_first=True)
    q_true = R_es.as_quat(scalar_first=True)
    # one sign convention (w >= 0) for both, as a device would print them
    q_meas *= np.where(q_meas[:, :1] < 0, -1.0, 1.0)
    q_true *= np.where(q_true[:, :1] < 0, -1.0, 1.0)
    return SensorTruth(code=code, label=label, mounting_quat_wxyz=mount.as_quat(scalar_first=True),
                       quat_true_wxyz=q_true, gyr_rad_s=gyr, acc_m_s2=acc, quat_wxyz=q_meas,
                       gyr_bias_rad_s=gyr_bias, acc_bias_m_s2=acc_bias)
