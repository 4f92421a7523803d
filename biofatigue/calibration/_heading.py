"""Heading (rotation about the vertical) between the sensors' Earth frame and OpenSim ground.

All functions work in the y-up frame reached after the sensor-to-OpenSim rotation; the heading
correction they return is a rotation about ground y that makes ground x point "forward".
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from biofatigue.core.imu import still_mask_smoothed, zupt_trajectory
from biofatigue.core.rotations import axis_vector, to_rotation
from biofatigue.errors import ValidationError

_UP = np.array([0.0, 1.0, 0.0])


def heading_of_vector(v: np.ndarray) -> float:
    """Angle (rad) about +y from ground x to the horizontal projection of ``v``.

    Parameters
    ----------
    v
        (3,) vector in the y-up ground frame.

    Returns
    -------
    float
        The angle (rad), in [-pi, pi].

    Raises
    ------
    ValidationError
        ``v`` has no horizontal component (vertical or zero).
    """
    v = np.asarray(v, dtype=float)
    horiz = v - _UP * v[1]
    if np.linalg.norm(horiz) < 1e-9:
        raise ValidationError("the heading axis is vertical: no horizontal direction to align",
                              expected="an axis with a horizontal component", actual=v.tolist())
    # a rotation by +a about y maps x to (cos a, 0, -sin a)
    return float(np.arctan2(-horiz[2], horiz[0]))


def correction_for_heading(heading_rad: float) -> Rotation:
    """The rotation about ground y that brings a direction of heading ``heading_rad`` onto x.

    Parameters
    ----------
    heading_rad
        Heading (rad) about ground +y, measured from ground x (as :func:`heading_of_vector` gives).

    Returns
    -------
    Rotation
        The rotation by ``-heading_rad`` about ground y.
    """
    return Rotation.from_rotvec([0.0, -heading_rad, 0.0])


def heading_from_base_axis(base_quaternion: np.ndarray, axis: str) -> float:
    """Heading (rad) of a base sensor's ``axis``, projected onto the horizontal plane.

    Unlike OpenSim's ``computeHeadingCorrection`` the axis is projected before its angle is
    taken, so a pitched or rolled base sensor does not bias the heading (OpenSim's does not project:
    a 10/20/30 deg pitch of the axis gives 1.5/5.5/11.4 deg heading error).

    Parameters
    ----------
    base_quaternion
        w-first orientation of the base sensor in the y-up frame, (4,) or (N, 4) (the first is used).
    axis
        The sensor axis taken as forward: ``x``, ``y``, ``z``, ``-x``, ``-y`` or ``-z``.

    Returns
    -------
    float
        Heading (rad) about +y from ground x.

    Raises
    ------
    ValidationError
        An unknown ``axis``, or one that points vertically (no horizontal component).
    """
    forward = to_rotation(base_quaternion)[0].apply(axis_vector(axis))
    return heading_of_vector(forward)


def walking_heading(time_s: np.ndarray, foot_quaternions: np.ndarray, foot_acc_m_s2: np.ndarray,
                    foot_gyro_rad_s: np.ndarray, start_index: int, *, duration_s: float,
                    gyro_threshold_rad_s: float, acc_tolerance_m_s2: float, smoothing_s: float,
                    max_turn_deg: float, min_stride_m: float) -> tuple[float, dict]:
    """Heading (rad) of the direction of travel over the first straight walk after ``start_index``.

    For each foot sensor (quaternions already in the y-up frame) the trajectory is reconstructed
    with zero-velocity updates; the horizontal displacements between consecutive stance phases
    are strides. Strides are used from the first one on until the walk turns by more than
    ``max_turn_deg`` or ``duration_s`` has passed; the heading is that of their summed
    displacement over both feet.

    Parameters
    ----------
    time_s
        (T,) sample times (s); the rate is taken from their median step.
    foot_quaternions
        (T, F, 4) w-first orientations of the F foot sensors in the y-up frame.
    foot_acc_m_s2
        (T, F, 3) specific force of the foot sensors in their frames (m/s^2).
    foot_gyro_rad_s
        (T, F, 3) angular rates of the foot sensors (rad/s).
    start_index
        First sample of the walk (the end of the static window).
    duration_s
        Longest stretch after ``start_index`` that is used (s).
    gyro_threshold_rad_s
        Angular-rate threshold of the stance detector (rad/s); raised per foot to 1.2 times the
        20th percentile of the rate norm where that is higher.
    acc_tolerance_m_s2
        Largest deviation of the specific-force norm from g on stance samples (m/s^2).
    smoothing_s
        Moving-average window of the stance detector (s).
    max_turn_deg
        A stride whose direction differs from the first stride's by more than this ends the walk (deg).
    min_stride_m
        Shorter horizontal displacements between stance phases are skipped (m).

    Returns
    -------
    heading, info
        The heading (rad) about +y from ground x, and ``{"strides": number of strides used,
        "distance_m": length of their summed displacement (m)}``.

    Raises
    ------
    ValidationError
        No stride of at least ``min_stride_m`` was found.
    """
    fs = 1.0 / np.median(np.diff(time_s))
    stop = min(len(time_s), start_index + int(round(duration_s * fs)))
    sl = slice(start_index, stop)
    total = np.zeros(3)
    strides_used = 0
    for j in range(foot_quaternions.shape[1]):
        q, f, w = foot_quaternions[sl, j], foot_acc_m_s2[sl, j], foot_gyro_rad_s[sl, j]
        gn, fn = np.linalg.norm(w, axis=1), np.linalg.norm(f, axis=1)
        thr = max(gyro_threshold_rad_s, float(np.percentile(gn, 20)) * 1.2)
        stance = still_mask_smoothed(gn, fn, fs, thr, acc_tolerance_m_s2, smoothing_s)
        stance[0] = True  # the walk starts from the static window
        _, p = zupt_trajectory(f, to_rotation(q), stance, sampling_rate_hz=fs, up_axis="y")
        # stance phases -> mean position of each
        edges = np.flatnonzero(np.diff(np.concatenate([[0], stance.astype(int), [0]])))
        centres = [p[a:b].mean(axis=0) for a, b in zip(edges[::2], edges[1::2])]
        first_dir = None
        for c0, c1 in zip(centres[:-1], centres[1:]):
            d = c1 - c0
            d[1] = 0.0
            if np.linalg.norm(d) < min_stride_m:
                continue
            if first_dir is None:
                first_dir = d / np.linalg.norm(d)
            cosang = float(np.dot(first_dir, d) / np.linalg.norm(d))
            if np.degrees(np.arccos(np.clip(cosang, -1, 1))) > max_turn_deg:
                break
            total += d
            strides_used += 1
    if strides_used == 0:
        raise ValidationError(
            "no stride found to estimate the walking direction after the static window",
            expected=f"foot strides >= {min_stride_m} m within {duration_s} s",
            actual="none", column="heading")
    return heading_of_vector(total), {"strides": strides_used,
                                      "distance_m": float(np.linalg.norm(total))}
