"""Rotations and quaternions (w-first): conversions, means, axes, tilt from gravity.

Frames with an up axis name it explicitly (``up_axis="z"``: the sensors' Earth frame; ``"y"``:
OpenSim ground): :func:`up_vector` and :func:`tilt_from_gravity` take it, as the IMU
primitives of :mod:`biofatigue.core.imu` do.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from biofatigue.errors import ValidationError


def to_rotation(q: np.ndarray) -> Rotation:
    """scipy Rotation from w-first quaternions ``(..., 4)``."""
    return Rotation.from_quat(np.asarray(q, dtype=float).reshape(-1, 4), scalar_first=True)


def to_quaternion(r: Rotation) -> np.ndarray:
    """w-first quaternions ``(N, 4)`` of ``r``, with w >= 0 (one hemisphere)."""
    q = np.atleast_2d(r.as_quat(scalar_first=True))
    q[q[:, 0] < 0] *= -1.0
    return q


def mean_quaternion(q: np.ndarray) -> np.ndarray:
    """Mean orientation of quaternions ``(N, 4)`` (w-first), sign-invariant.

    The eigenvector of the largest eigenvalue of ``sum q q^T`` (Markley et al. 2007), which
    minimises the summed squared chordal distance; robust to q/-q flips. Non-finite rows are
    ignored.

    Parameters
    ----------
    q
        (N, 4) w-first quaternions (anything reshapeable to that); they need not be unit length.

    Returns
    -------
    ndarray
        (4,) unit mean quaternion, w-first, with w >= 0.

    Raises
    ------
    ValidationError
        No row of ``q`` is finite.
    """
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    q = q[np.all(np.isfinite(q), axis=1)]
    if len(q) == 0:
        raise ValidationError("no finite quaternion to average", expected=">= 1 finite sample",
                              actual=0)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    m = q.T @ q
    w, v = np.linalg.eigh(m)
    out = v[:, np.argmax(w)]
    return out if out[0] >= 0 else -out


def euler_xyz_rotation(angles_rad: tuple[float, float, float] | np.ndarray) -> Rotation:
    """Body-fixed X-Y-Z rotation, as OpenSense's ``sensor_to_opensim_rotations`` means it."""
    return Rotation.from_euler("XYZ", np.asarray(angles_rad, dtype=float))


def twist_angle_rad(q: np.ndarray, axis: str) -> np.ndarray:
    """Twist about the coordinate axis ``'x' | 'y' | 'z'`` of w-first quaternions ``(..., 4)``
    (the swing-twist decomposition): ``2 atan2(q_axis, w)``, in [-pi, pi] for ``w >= 0``
    (``to_quaternion``'s hemisphere), else up to 2 pi in magnitude (wrap it if needed)."""
    q = np.asarray(q, dtype=float)
    return 2.0 * np.arctan2(q[..., 1 + "xyz".index(axis)], q[..., 0])


def axis_vector(axis: str) -> np.ndarray:
    """Unit vector for ``'x' | 'y' | 'z' | '-x' | '-y' | '-z'``."""
    text = axis.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    name = text.lstrip("+-")
    if name not in ("x", "y", "z"):
        raise ValidationError("unknown sensor axis", column="base_heading_axis",
                              expected="x, y, z, -x, -y or -z", actual=axis)
    v = np.zeros(3)
    v["xyz".index(name)] = sign
    return v


def angular_velocity_from_quaternions(q: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """Body-frame angular velocity ``(T, 3)`` rad/s from orientations ``(T, 4)`` (central differences)."""
    r = to_rotation(q)
    n = len(r)
    out = np.zeros((n, 3))
    if n < 2:
        return out
    rel = (r[:-1].inv() * r[1:]).as_rotvec()  # body-frame increments
    dt = np.diff(time_s)[:, None]
    w = rel / dt
    out[1:-1] = 0.5 * (w[:-1] + w[1:])
    out[0], out[-1] = w[0], w[-1]
    return out


def align_vectors(a: np.ndarray, b: np.ndarray) -> Rotation:
    """Minimal rotation taking unit vector ``a`` to unit vector ``b``."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return Rotation.identity()
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * perp / np.linalg.norm(perp))
    return Rotation.from_rotvec(axis / s * math.atan2(s, c))


UP_AXES = ("y", "z")
#: z-up frame -> y-up frame, keeping x: -90 deg about x (z -> y, y -> -z)
_Z_UP_TO_Y_UP = Rotation.from_rotvec([-np.pi / 2, 0.0, 0.0])


def up_vector(up_axis: str) -> np.ndarray:
    """The unit up vector of a frame whose up axis is ``"y"`` or ``"z"``.

    Raises
    ------
    ValidationError
        Another axis name.
    """
    if up_axis not in UP_AXES:
        raise ValidationError("unknown up axis", column="up_axis", expected=" or ".join(UP_AXES),
                              actual=up_axis)
    v = np.zeros(3)
    v["xyz".index(up_axis)] = 1.0
    return v


def tilt_from_gravity(acc_m_s2: np.ndarray, *, up_axis: str) -> Rotation:
    """Sensor-to-frame rotation of heading 0 whose up axis matches an accelerometer reading.

    In a z-up frame ``R = Rz(0) Ry(pitch) Rx(roll)`` with ``roll = atan2(a_y, a_z)``,
    ``pitch = atan2(-a_x, hypot(a_y, a_z))``, so that ``R^T (0, 0, 1) = a / |a|`` and the
    sensor's x axis, projected on the horizontal plane, points along +x (heading 0). In a y-up frame
    it is the same rotation followed by the z-up -> y-up change of frame (-90 deg about x),
    which keeps x.

    Parameters
    ----------
    acc_m_s2
        (3,) specific force of a still sensor in the sensor frame (m/s^2).
    up_axis
        The frame's up axis, ``"z"`` or ``"y"``.

    Returns
    -------
    Rotation
        Sensor -> frame.

    Raises
    ------
    ValidationError
        An unknown ``up_axis``.
    """
    up_vector(up_axis)  # checks the name
    a = np.asarray(acc_m_s2, dtype=float)
    roll = np.arctan2(a[1], a[2])
    pitch = np.arctan2(-a[0], np.hypot(a[1], a[2]))
    r = Rotation.from_euler("ZYX", [0.0, pitch, roll])
    return r if up_axis == "z" else _Z_UP_TO_Y_UP * r
