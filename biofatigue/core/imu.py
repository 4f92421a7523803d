"""IMU primitives: stillness, gyroscope integration, foot orientation and zero-velocity updates.

Two frames meet here, and every function says which it works in: the sensors' Earth frame
(z up: the event detector's foot orientation and trajectory) and OpenSim ground (y up: the
calibration's walking-direction heading, after the sensor-to-OpenSim rotation).

One zero-velocity-updated integrator, :func:`zupt_trajectory`, serves both: the event
detector's stride lengths (world z up) and the calibration's walking direction (OpenSim ground,
y up); the caller names the up axis.

Foot orientation and trajectory from a foot IMU (zero-velocity updates in stance):

Orientation: the device's own quaternions where the file has them, else the gyroscope integrated
in time. Either way the tilt is re-anchored in every stance phase (the accelerometer then measures
gravity only), and the correction is spread linearly in time between stance phases; the heading
is unobservable without a magnetometer and is left as integrated (it only matters relative to
itself: stride lengths are horizontal distances, turns are heading changes).
Position: gravity-removed acceleration in the world frame, integrated once per swing from zero
velocity at the end of one stance; the velocity left at the start of the next stance (drift) is
removed linearly over that swing, and integrated again for position. Stance velocity is zero.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation, Slerp

from biofatigue.consts import GRAVITY_M_S2
from biofatigue.errors import ValidationError
from biofatigue.core.rotations import align_vectors, tilt_from_gravity, up_vector
from biofatigue.core.signal import runs

UP = np.array([0.0, 0.0, 1.0])


def integrate_gyroscope(gyr_rad_s: np.ndarray, dt_s: float, q0_wxyz: np.ndarray) -> np.ndarray:
    """Integrate body-frame angular rate into w-first quaternions (sensor -> world).

    Uses the exact rotation of each sample interval (rate held constant over ``dt_s``).
    """
    n = len(gyr_rad_s)
    out = np.empty((n, 4))
    w, x, y, z = (float(v) for v in q0_wxyz)
    out[0] = (w, x, y, z)
    g = np.asarray(gyr_rad_s, dtype=float)
    for k in range(n - 1):
        # average of the two samples: second-order accurate in time
        gx = 0.5 * (g[k, 0] + g[k + 1, 0]) * dt_s
        gy = 0.5 * (g[k, 1] + g[k + 1, 1]) * dt_s
        gz = 0.5 * (g[k, 2] + g[k + 1, 2]) * dt_s
        ang = math.sqrt(gx * gx + gy * gy + gz * gz)
        if ang > 1e-12:
            s = math.sin(0.5 * ang) / ang
            dw, dx, dy, dz = math.cos(0.5 * ang), gx * s, gy * s, gz * s
        else:
            dw, dx, dy, dz = 1.0, 0.5 * gx, 0.5 * gy, 0.5 * gz
        w, x, y, z = (w * dw - x * dx - y * dy - z * dz,
                      w * dx + x * dw + y * dz - z * dy,
                      w * dy - x * dz + y * dw + z * dx,
                      w * dz + x * dy - y * dx + z * dw)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        out[k + 1] = (w, x, y, z)
    return out


def foot_orientation(gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, sampling_rate_hz: float,
                     stance_starts: np.ndarray, stance_stops: np.ndarray,
                     quat_wxyz: np.ndarray | None = None) -> Rotation:
    """Sensor-to-world orientation (world z up) with the tilt re-anchored in every stance.

    Parameters
    ----------
    gyr_rad_s, acc_m_s2
        (T, 3) sensor-frame angular rate and specific force.
    sampling_rate_hz
        Sample rate.
    stance_starts, stance_stops
        Half-open stance (zero-velocity) intervals, at least one.
    quat_wxyz
        (T, 4) device orientation (w-first) if available; its world frame may have any up
        direction: the stance-phase accelerometer defines up.
    """
    n = len(gyr_rad_s)
    mids = ((stance_starts + stance_stops) // 2).astype(int)
    acc_means = np.array([acc_m_s2[a:b].mean(axis=0) for a, b in zip(stance_starts, stance_stops)])
    if quat_wxyz is None:
        q0 = tilt_from_gravity(acc_means[0], up_axis="z").as_quat(scalar_first=True)
        # start the integration at the first stance so the first anchor needs no correction
        back = integrate_gyroscope(gyr_rad_s[: mids[0] + 1][::-1] * -1.0, 1.0 / sampling_rate_hz,
                                   q0)[::-1]
        fwd = integrate_gyroscope(gyr_rad_s[mids[0]:], 1.0 / sampling_rate_hz, q0)
        base_q = np.concatenate([back[:-1], fwd])
        base = Rotation.from_quat(base_q, scalar_first=True)
    else:
        base = Rotation.from_quat(np.asarray(quat_wxyz, dtype=float), scalar_first=True)
    # world-frame correction at each stance: measured up -> UP
    corrections = []
    for m, a in zip(mids, acc_means):
        up_measured = base[m].apply(a)
        corrections.append(align_vectors(up_measured / np.linalg.norm(up_measured), UP))
    corr = Rotation.concatenate(corrections)
    if len(mids) == 1:
        c_all = Rotation.concatenate([corr[0]] * n) if n > 1 else corr
    else:
        t = np.clip(np.arange(n), mids[0], mids[-1]).astype(float)
        c_all = Slerp(mids.astype(float), corr)(t)
    return c_all * base


def zupt_trajectory(acc_m_s2: np.ndarray, orientation: Rotation, stance: np.ndarray, *,
                    sampling_rate_hz: float, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and position of a sensor by zero-velocity-updated double integration.

    The specific force is rotated to the world frame and gravity (along ``up_axis``) removed.
    Each swing (a run of non-stance samples) is integrated (trapezoid, fixed sample interval)
    from zero velocity at the last stance sample before it up to the first stance sample after
    it; the velocity reached there (drift) is removed linearly over the swing, so that it is zero
    at both stance samples. A swing at the start or the end of the recording is not de-drifted.
    Stance velocity is zero; position is the trapezoidal integral of the velocity.

    Parameters
    ----------
    acc_m_s2
        (T, 3) specific force in the sensor frame (m/s^2).
    orientation
        T sensor-to-world rotations.
    stance
        (T,) booleans, True on stance (zero-velocity) samples.
    sampling_rate_hz
        Sampling rate (Hz).
    up_axis
        The world frame's up axis: ``"z"`` (the sensors' Earth frame) or ``"y"`` (OpenSim ground).

    Returns
    -------
    velocity_m_s, position_m
        (T, 3) each, in the world frame; position starts at the origin and is constant in stance.
    """
    dt = 1.0 / sampling_rate_hz
    stance = np.asarray(stance, dtype=bool)
    n = len(acc_m_s2)
    a_world = orientation.apply(acc_m_s2) - GRAVITY_M_S2 * up_vector(up_axis)
    vel = np.zeros((n, 3))
    starts, stops = runs(~stance)
    for a, b in zip(starts, stops):
        # moving from the last stance sample (a-1, v=0) to the next stance sample (b, v=0)
        lo, hi = max(a - 1, 0), min(b, n - 1)
        if hi <= lo:
            continue
        seg = a_world[lo:hi + 1]
        v = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (seg[1:] + seg[:-1]) * dt, axis=0)])
        if b < n and a > 0:  # drift removal only where both ends are stance
            frac = np.linspace(0.0, 1.0, len(v))[:, None]
            v = v - frac * v[-1]
        vel[lo:hi + 1] = v
    vel[stance] = 0.0
    pos = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    return vel, pos


def vertical_heading(gyr_rad_s: np.ndarray, orientation: Rotation, sampling_rate_hz: float) -> np.ndarray:
    """Heading (rad) by integrating the world-vertical component of the angular rate."""
    w_world = orientation.apply(gyr_rad_s)
    wz = w_world[:, 2]
    dt = 1.0 / sampling_rate_hz
    return np.concatenate([[0.0], np.cumsum(0.5 * (wz[1:] + wz[:-1]) * dt)])


def heading_from_quaternions(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unwrapped heading (rad) of a sensor from its orientation (sensor -> Earth, z up).

    The heading is the integral of the world-vertical part of the rotation between samples,
    so it does not depend on how the sensor is mounted (e.g. a sacrum sensor's heading for
    turn detection: pass it to ``ImuEventDetector.run(..., heading_rad=...)``).

    Parameters
    ----------
    quat_wxyz
        (T, 4) w-first sensor-to-Earth orientations (z up).

    Returns
    -------
    ndarray
        (T,) unwrapped heading (rad), 0 at the first sample.
    """
    r = Rotation.from_quat(np.asarray(quat_wxyz, dtype=float), scalar_first=True)
    steps = (r[1:] * r[:-1].inv()).as_rotvec()     # world-frame rotation of each interval
    return np.concatenate([[0.0], np.cumsum(steps[:, 2])])


def still_mask_smoothed(gyro_norm_rad_s: np.ndarray, acc_norm_m_s2: np.ndarray, sampling_rate_hz: float,
                gyro_threshold_rad_s: float, acc_tolerance_m_s2: float,
                smoothing_s: float) -> np.ndarray:
    """Samples where a sensor is still: smoothed angular rate and |specific force - g| both low.

    Parameters
    ----------
    gyro_norm_rad_s, acc_norm_m_s2
        (T,) norms of the angular rate (rad/s) and of the specific force (m/s^2).
    sampling_rate_hz
        Sampling rate (Hz).
    gyro_threshold_rad_s, acc_tolerance_m_s2
        Largest smoothed angular rate (rad/s) and deviation of the specific force from g (m/s^2).
    smoothing_s
        Moving-average window (s) applied to both before the thresholds.

    Returns
    -------
    ndarray
        (T,) booleans, True where still.
    """
    k = max(1, int(round(smoothing_s * sampling_rate_hz)))
    w = uniform_filter1d(gyro_norm_rad_s, k, mode="nearest")
    a = uniform_filter1d(np.abs(acc_norm_m_s2 - GRAVITY_M_S2), k, mode="nearest")
    return (w < gyro_threshold_rad_s) & (a < acc_tolerance_m_s2)


def still_mask(gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, max_gyro_rad_s: float,
               max_acc_deviation_rel: float) -> np.ndarray:
    """Samples where a sensor is still, sample by sample (no smoothing).

    Parameters
    ----------
    gyr_rad_s, acc_m_s2
        (T, 3) angular rate (rad/s) and specific force (m/s^2).
    max_gyro_rad_s
        Largest angular-rate norm of a still sample (rad/s).
    max_acc_deviation_rel
        Largest relative deviation of the specific-force norm from g.

    Returns
    -------
    ndarray
        (T,) booleans, True where still.
    """
    return (np.linalg.norm(gyr_rad_s, axis=1) < max_gyro_rad_s) & (
        np.abs(np.linalg.norm(acc_m_s2, axis=1) / GRAVITY_M_S2 - 1.0) < max_acc_deviation_rel)


def check_sensor_signals(n_frames: int, labels: list[str], **signals: np.ndarray | None) -> None:
    """Each given (T, S, 3) sensor signal (``gyro_rad_s=...``) matches the orientation table.

    Raises
    ------
    ValidationError
        A signal whose shape is not ``(n_frames, len(labels), 3)``.
    """
    expected = (n_frames, len(labels), 3)
    for name, arr in signals.items():
        if arr is not None and np.shape(arr) != expected:
            raise ValidationError("sensor signals do not match the orientation table",
                                  column=name, expected=expected, actual=np.shape(arr))
