"""Heading-canonical pelvis coordinates and generalized forces, one stance at a time.

Over-ground walking turns through 180 deg, so a trial's stances alternate between walking "out"
and "back". The pelvis is a free joint (``ground_pelvis``) whose rotations are applied in the
order pelvis_tilt about ground Z, pelvis_list about the new X, pelvis_rotation about the new Y
(body-fixed, i.e. intrinsic "ZXY": ``R = Rz(tilt) Rx(list) Ry(rotation)``, columns = pelvis axes
in ground), and whose translations pelvis_tx/ty/tz are along ground X/Y/Z. The heading is the
innermost rotation, so turning around flips the signs of tilt and list. This module removes the
heading of each stance:

* heading ``h``: the mean horizontal direction of the pelvis's forward (x) axis over the stance;
* orientation: ``R' = Ry(-h) R``, decomposed back into (tilt', list', rotation'), unwrapped;
* translation: ``(tx, tz) -> Ry(-h) (p - p_start)`` horizontally (``p_start`` = first frame),
  ``ty`` unchanged;
* forces: pelvis_tx/ty/tz forces rotate like vectors in ground (so do the pelvis's linear
  accelerations, :func:`turn_ground_vectors`); the rotational generalized
  forces are ``tau = E(q)^T M`` with ``M`` the moment in ground and ``E(q)`` the map from
  coordinate rates to the pelvis's angular velocity in ground, so
  ``tau' = E(q')^T Ry(-h) E(q)^{-T} tau``.

All other coordinates and forces are left unchanged. Pure array math; the convention is checked
against OpenSim's forward kinematics and inverse dynamics in ``tests/test_learn``.
"""

from __future__ import annotations

import numpy as np

from biofatigue import consts
from biofatigue.errors import ValidationError

#: Pelvis rotational coordinates in the order the joint applies them, and their axes.
PELVIS_ROTATION_COORDINATES: tuple[str, ...] = ("pelvis_tilt", "pelvis_list", "pelvis_rotation")
#: scipy Euler sequence of ``ground_pelvis`` (upper case = intrinsic, body-fixed axes).
PELVIS_EULER_SEQUENCE = "ZXY"
PELVIS_TRANSLATION_COORDINATES: tuple[str, ...] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
PELVIS_MOMENT_COLUMNS: tuple[str, ...] = tuple(consts.generalized_force_name(c)
                                                for c in PELVIS_ROTATION_COORDINATES)
PELVIS_FORCE_COLUMNS: tuple[str, ...] = tuple(consts.generalized_force_name(c)
                                               for c in PELVIS_TRANSLATION_COORDINATES)
_AXIS = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]),
         "Z": np.array([0.0, 0.0, 1.0])}


def rotation_about_vertical(angle_rad) -> np.ndarray:
    """(3, 3) rotation by ``angle_rad`` about ground Y (vertical); (..., 3, 3) for an array of
    angles."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros(np.shape(c) + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2] = c, s, 1.0, -s, c
    return out


def turn_ground_vectors(vectors: np.ndarray, heading_rad: float) -> np.ndarray:
    """(..., 3) ground-frame vectors (x, y, z) with ``heading_rad`` removed, as the pelvis forces."""
    return np.asarray(vectors, dtype=np.float64) @ rotation_about_vertical(-heading_rad).T


def pelvis_rotation_matrix(angles_rad: np.ndarray) -> np.ndarray:
    """(T, 3, 3) pelvis-to-ground rotations ``Rz(tilt) Rx(list) Ry(rotation)`` of (T, 3)
    (tilt, list, rotation) in radians; (..., 3, 3) of (..., 3) (a (3,) set gives (1, 3, 3)).

    Written out rather than through ``scipy.spatial.transform.Rotation`` (same matrices to
    rounding, checked in the tests): called once per stance, where scipy's per-call set-up
    costs more than the arithmetic.
    """
    a = np.atleast_2d(np.asarray(angles_rad, dtype=np.float64))
    ca, cb, cc = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sa, sb, sc = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    out = np.empty(a.shape[:-1] + (3, 3))
    out[..., 0, 0] = ca * cc - sa * sb * sc
    out[..., 0, 1] = -sa * cb
    out[..., 0, 2] = ca * sc + sa * sb * cc
    out[..., 1, 0] = sa * cc + ca * sb * sc
    out[..., 1, 1] = ca * cb
    out[..., 1, 2] = sa * sc - ca * sb * cc
    out[..., 2, 0] = -cb * sc
    out[..., 2, 1] = sb
    out[..., 2, 2] = cb * cc
    return out


def pelvis_angles(rotation: np.ndarray) -> np.ndarray:
    """(T, 3) (tilt, list, rotation) in radians of (T, 3, 3) rotations, unwrapped along T;
    (..., T, 3) of (..., T, 3, 3), each sequence unwrapped along its own T (a (3, 3) rotation
    gives (1, 3)).

    The inverse of :func:`pelvis_rotation_matrix` (list in [-90, 90] deg, tilt and rotation
    in (-180, 180] before unwrapping, as scipy's ``as_euler("ZXY")``); a pelvis listed by
    90 deg (gimbal lock) does not occur in walking.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.ndim == 2:
        r = r[None]
    angles = np.stack([np.arctan2(-r[..., 0, 1], r[..., 1, 1]),
                       np.arcsin(np.clip(r[..., 2, 1], -1.0, 1.0)),
                       np.arctan2(-r[..., 2, 0], r[..., 2, 2])], axis=-1)
    return np.unwrap(angles, axis=-2)


def angular_velocity_map(angles_rad: np.ndarray) -> np.ndarray:
    """(T, 3, 3) ``E(q)``: pelvis angular velocity in ground = ``E(q) @ q_dot`` (rad/s).

    Column i is the axis of the i-th rotation expressed in ground: the first axis as it is, the
    second after the first rotation, the third after the first two.
    """
    angles = np.atleast_2d(np.asarray(angles_rad, dtype=float))
    ca, sa = np.cos(angles[:, 0]), np.sin(angles[:, 0])
    cb, sb = np.cos(angles[:, 1]), np.sin(angles[:, 1])
    out = np.zeros((len(angles), 3, 3))
    out[:, 2, 0] = 1.0                                                  # Z
    out[:, 0, 1], out[:, 1, 1] = ca, sa                                 # Rz(tilt) X
    out[:, 0, 2], out[:, 1, 2], out[:, 2, 2] = -sa * cb, ca * cb, sb    # Rz Rx(list) Y
    return out


def pelvis_angular_acceleration(angles_rad: np.ndarray, rates: np.ndarray, accelerations: np.ndarray) -> np.ndarray:
    """(T, 3) angular acceleration of the pelvis in the pelvis frame, rad/s^2.

    From the (T, 3) (tilt, list, rotation) angles, their rates and accelerations:
    ``alpha = E q'' + q1' (w0 x e1) + q2' ((w0 + q1' e1) x e2)`` in ground (``e_i`` the columns of
    :func:`angular_velocity_map`, ``w0 = q0' Z``), turned into the pelvis frame. Turning the
    walking direction about the vertical leaves it unchanged.
    """
    q = np.atleast_2d(np.asarray(angles_rad, dtype=float))
    qd = np.atleast_2d(np.asarray(rates, dtype=float))
    qdd = np.atleast_2d(np.asarray(accelerations, dtype=float))
    e = angular_velocity_map(q)
    e1, e2 = e[:, :, 1], e[:, :, 2]
    w0 = qd[:, :1] * _AXIS[PELVIS_EULER_SEQUENCE[0]]
    alpha = (np.einsum("tij,tj->ti", e, qdd) + qd[:, 1:2] * np.cross(w0, e1)
             + qd[:, 2:3] * np.cross(w0 + qd[:, 1:2] * e1, e2))
    return np.einsum("tji,tj->ti", pelvis_rotation_matrix(q), alpha)


def stance_heading_rad(angles_rad: np.ndarray) -> float:
    """Heading of a stance: mean horizontal direction of the pelvis's forward axis, about +Y.

    0 = walking along +x; the heading ``h`` rotates +x into ``(cos h, 0, -sin h)``.
    """
    forward = pelvis_rotation_matrix(angles_rad)[:, :, 0]
    horizontal = forward[:, [0, 2]]
    norm = np.linalg.norm(horizontal, axis=1, keepdims=True)
    mean = (horizontal / np.maximum(norm, 1e-12)).mean(axis=0)
    if np.linalg.norm(mean) < 1e-9:
        raise ValidationError("stance heading undefined: the pelvis turns all the way round",
                              expected="a stance with a mean walking direction",
                              actual="mean forward direction of zero length")
    return float(np.arctan2(-mean[1], mean[0]))


def _indices(columns, names, what: str) -> list[int] | None:
    found = [c for c in names if c in columns]
    if not found:
        return None
    if len(found) != len(names):
        raise ValidationError(f"heading canonicalisation needs all pelvis {what}",
                              column=[c for c in names if c not in columns][0],
                              expected=list(names), actual=found)
    return [list(columns).index(c) for c in names]


def canonical_heading(q: np.ndarray, q_columns, tau: np.ndarray | None = None,
                      t_columns=(), *, heading_rad: float | None = None
                      ) -> tuple[np.ndarray, np.ndarray | None, float]:
    """Remove one stance's heading from its coordinates and generalized forces.

    Parameters
    ----------
    q
        (F, len(q_columns)) coordinates: angles in DEGREES, translations in m. Must hold the
        three pelvis rotations and the three pelvis translations.
    q_columns
        Column names of ``q`` (model coordinate names).
    tau
        (F, len(t_columns)) generalized forces (N m per rad, N) on the same frames, or None.
        The pelvis moments are transformed when all three are present, the pelvis forces when
        all three are present; other columns pass through.
    t_columns
        Column names of ``tau`` (OpenSim ID names, e.g. ``pelvis_tilt_moment``).
    heading_rad
        Heading to remove; default :func:`stance_heading_rad` of this stance.

    Returns
    -------
    q_canonical, tau_canonical, heading_rad
        New arrays (inputs are not modified) and the heading removed.
    """
    q = np.array(q, dtype=np.float64)
    rot_i = _indices(q_columns, PELVIS_ROTATION_COORDINATES, "rotations")
    tr_i = _indices(q_columns, PELVIS_TRANSLATION_COORDINATES, "translations")
    if rot_i is None or tr_i is None:
        raise ValidationError("heading canonicalisation needs the pelvis coordinates",
                              expected=list(PELVIS_ROTATION_COORDINATES + PELVIS_TRANSLATION_COORDINATES),
                              actual=list(q_columns))
    angles = np.deg2rad(q[:, rot_i])
    h = stance_heading_rad(angles) if heading_rad is None else float(heading_rad)
    turn = rotation_about_vertical(-h)
    new_angles = pelvis_angles(turn @ pelvis_rotation_matrix(angles))
    p = q[:, tr_i]
    new_p = (p - p[0]) @ turn.T
    new_p[:, 1] = p[:, 1]  # height stays absolute
    out_q = q.copy()
    out_q[:, rot_i] = np.rad2deg(new_angles)
    out_q[:, tr_i] = new_p
    if tau is None:
        return out_q, None, h
    out_t = np.array(tau, dtype=np.float64)
    m_i = _indices(t_columns, PELVIS_MOMENT_COLUMNS, "moments")
    if m_i is not None:
        e_old = angular_velocity_map(angles)
        e_new = angular_velocity_map(new_angles)
        moment = np.linalg.solve(np.transpose(e_old, (0, 2, 1)), out_t[:, m_i, None])[:, :, 0]
        out_t[:, m_i] = np.einsum("fji,fj->fi", e_new, moment @ turn.T)
    f_i = _indices(t_columns, PELVIS_FORCE_COLUMNS, "forces")
    if f_i is not None:
        out_t[:, f_i] = turn_ground_vectors(out_t[:, f_i], h)
    return out_q, out_t, h
