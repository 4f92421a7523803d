"""Knee angle without a thigh sensor: the relative-acceleration method.

The vector from the hip centre to the tibia origin, ``d = p_tib - p_hip``, depends only on the
shank orientation and the knee angle q: ``d = -R_tibia H(q)``, with ``H(q)`` the hip centre in the
tibia frame, tabulated from the model's own knee (its coupled rotations and translations) by
OpenSim forward kinematics. Its second derivative is measured by the accelerometers: the shank
sensor's acceleration moved to the tibia origin minus the sacrum sensor's acceleration moved to
the hip centre (lever-arm terms from the gyroscopes); gravity cancels. q(t) is fitted over the
whole trial per leg by sparse Gauss-Newton least squares on that residual, with a smoothness
prior on q'' and q = default on the static window. The thigh orientation then follows from the
shank orientation and q (``R_femur = R_tibia R_FT(q)^T``) and is given to IK as a virtual
``femur_*_imu`` orientation.

Assumption: the sensor positions on the bodies are known from the model's ``<body>_imu`` frame
positions (calibration finds only their orientations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline, PPoly, make_interp_spline
from scipy.linalg import solveh_banded
from scipy.sparse.linalg import spsolve
from scipy.spatial.transform import Rotation
from scipy.optimize import minimize_scalar

from biofatigue._opensim import opensim
from biofatigue.errors import ValidationError
from biofatigue.model import BatchKinematics


@dataclass
class KneeGeometry:
    """The model's knee, tabulated over the knee angle.

    Attributes
    ----------
    side
        ``r`` or ``l`` (for messages).
    coordinate
        The knee coordinate's name.
    default_rad, range_rad
        Its default value and range.
    hip_in_pelvis_m
        Hip centre in the pelvis body frame.
    femur_body, tibia_body, pelvis_body
        Body names.
    """

    side: str
    coordinate: str
    default_rad: float
    range_rad: tuple[float, float]
    hip_in_pelvis_m: np.ndarray
    femur_body: str
    tibia_body: str
    pelvis_body: str
    _h: object
    _r: object
    #: ``_h`` as piecewise polynomials: value and derivatives from one interval search
    _h_pp: object = None

    def hip_in_tibia(self, q: np.ndarray) -> np.ndarray:
        """H(q): hip centre in the tibia frame, (N, 3)."""
        return self._h(self._clip(q))

    def hip_in_tibia_dq(self, q: np.ndarray) -> np.ndarray:
        """dH/dq, (N, 3)."""
        return self._h(self._clip(q), 1)

    def tibia_in_femur(self, q: np.ndarray) -> Rotation:
        """R_FT(q): rotation from tibia to femur coordinates."""
        rv = self._r(self._clip(q))
        return Rotation.from_rotvec(rv)

    def _clip(self, q: np.ndarray) -> np.ndarray:
        lo, hi = self._h.t[0], self._h.t[-1]
        return np.clip(np.asarray(q, dtype=float), lo, hi)


def _base_body(frame) -> str:
    return frame.findBaseFrame().getName()


def knee_geometry(model, tibia_body: str, *, step_deg: float = 0.5, margin_deg: float = 10.0,
                  kinematics: BatchKinematics | None = None) -> KneeGeometry:
    """Tabulate the knee of ``tibia_body`` (its parent joint) from the model by FK.

    The table is computed for the whole grid at once by batched forward kinematics
    (:class:`biofatigue.model.BatchKinematics`: the model's own joints and couplers, poses within
    1e-9 of OpenSim's), or point by point by OpenSim when the model has a joint that
    ``BatchKinematics`` cannot evaluate.

    Parameters
    ----------
    model
        An ``opensim.Model``.
    tibia_body
        The shank body (e.g. ``tibia_r``); the joint that moves it is the knee.
    step_deg
        Step of the knee-angle table (deg).
    margin_deg
        How far the table extends beyond the knee coordinate's range on each side (deg).
    kinematics
        ``BatchKinematics`` of ``model`` when the caller has one (both knees of a model share
        it); built here otherwise.

    Returns
    -------
    KneeGeometry

    Raises
    ------
    ValidationError
        No joint moves the shank or the thigh body, or the knee has not exactly one independent
        coordinate.
    """
    osim = opensim()
    joints = model.getJointSet()
    knee = hip = None
    for i in range(joints.getSize()):
        j = joints.get(i)
        if _base_body(j.getChildFrame()) == tibia_body:
            knee = j
    if knee is None:
        raise ValidationError("no joint moves this shank body", column=tibia_body)
    femur = _base_body(knee.getParentFrame())
    for i in range(joints.getSize()):
        j = joints.get(i)
        if _base_body(j.getChildFrame()) == femur:
            hip = j
    if hip is None:
        raise ValidationError("no joint moves the thigh body", column=femur)
    pelvis = _base_body(hip.getParentFrame())
    cset = model.getCoordinateSet()
    # the knee's independent coordinate(s): those not set by a coupler constraint
    dependents = {}
    cons = model.getConstraintSet()
    for i in range(cons.getSize()):
        cc = osim.CoordinateCouplerConstraint.safeDownCast(cons.get(i))
        if cc is not None and cc.get_isEnforced():
            names = cc.getIndependentCoordinateNames()
            dependents[cc.getDependentCoordinateName()] = (
                [names.get(k) for k in range(names.getSize())], cc.getFunction())
    free = [knee.get_coordinates(k).getName() for k in range(knee.numCoordinates())]
    free = [c for c in free if c not in dependents]
    if len(free) != 1:
        raise ValidationError("the thigh-less method needs a one-degree-of-freedom knee",
                              column=knee.getName(), expected="1 independent coordinate",
                              actual=free)
    coord = cset.get(free[0])
    lo, hi = coord.getRangeMin(), coord.getRangeMax()
    grid = np.arange(lo - np.radians(margin_deg), hi + np.radians(margin_deg) + 1e-12, np.radians(step_deg))
    hip_child = hip.getChildFrame()
    bodies = model.getBodySet()
    coupled = [(cset.get(d), ind, f) for d, (ind, f) in dependents.items() if free[0] in ind]
    try:
        kin = kinematics if kinematics is not None else BatchKinematics.from_model(model)
        h, rv = _knee_table(kin, free[0], tibia_body, femur, grid)
        hip_in_pelvis = kin.joint_of(femur).parent_offset[1].copy()  # the hip's parent frame origin
    except ValidationError:  # a joint batched FK cannot evaluate: OpenSim, one knee angle at a time
        state = model.initSystem()
        h, rv = _knee_table_opensim(model, state, coord, coupled, hip_child, bodies.get(tibia_body),
                                    bodies.get(femur), grid)
        model.realizePosition(state)
        hp = hip.getParentFrame().findStationLocationInAnotherFrame(state, osim.Vec3(0.0), bodies.get(pelvis))
        hip_in_pelvis = np.array([hp.get(0), hp.get(1), hp.get(2)])
    return KneeGeometry(
        side=tibia_body.rsplit("_", 1)[-1], coordinate=free[0], default_rad=coord.getDefaultValue(),
        range_rad=(lo, hi), hip_in_pelvis_m=hip_in_pelvis,
        femur_body=femur, tibia_body=tibia_body, pelvis_body=pelvis,
        _h=(h_spline := make_interp_spline(grid, h, k=5)), _r=make_interp_spline(grid, rv, k=3),
        _h_pp=_ppoly(h_spline))


def _knee_table(kin: BatchKinematics, knee: str, tibia: str, femur: str, grid: np.ndarray):
    """H(q) (the hip joint's child frame origin in the tibia frame) and the rotation vectors of
    R_FT(q) over the knee-angle grid, by batched FK: the knee coordinate on the grid, the
    coordinates coupled to it from their couplers, every other coordinate at its default."""
    i = kin.coordinate_names.index(knee)
    q = np.tile(kin.default_values, (len(grid), 1))
    q[:, i] = grid
    for c in kin.couplers:
        if c.independent == i:
            q[:, c.dependent] = c.scale * c.function.value(grid)
    pose = kin.body_transforms(q, [tibia, femur])
    (r_t, p_t), (r_f, p_f) = pose[tibia], pose[femur]
    p_hip = p_f + r_f @ kin.joint_of(femur).child_offset[1]
    h = np.einsum("tji,tj->ti", r_t, p_hip - p_t)
    rv = Rotation.from_matrix(np.swapaxes(r_f, 1, 2) @ r_t).as_rotvec()
    return h, rv


def _knee_table_opensim(model, state, coord, coupled, hip_child, tib, fem, grid: np.ndarray):
    """:func:`_knee_table` by OpenSim forward kinematics, one knee angle at a time."""
    osim = opensim()
    h = np.empty((len(grid), 3))
    quat = np.empty((len(grid), 4))
    for k, q in enumerate(grid):
        coord.setValue(state, float(q), False)
        for dep, ind, f in coupled:
            dep.setValue(state, float(f.calcValue(osim.Vector([float(q)]))), False)
        model.realizePosition(state)
        p = hip_child.findStationLocationInAnotherFrame(state, osim.Vec3(0.0), tib)
        h[k] = (p.get(0), p.get(1), p.get(2))
        x_ft = tib.findTransformBetween(state, fem)  # keep the parent alive (SWIG lifetimes)
        r_ft = x_ft.R()
        qt = r_ft.convertRotationToQuaternion()
        quat[k] = (qt.get(0), qt.get(1), qt.get(2), qt.get(3))
    coord.setValue(state, coord.getDefaultValue(), False)
    return h, Rotation.from_quat(quat, scalar_first=True).as_rotvec()  # one conversion for the grid


def _band_add(band: np.ndarray, a: int, b: int, values: np.ndarray) -> None:
    """Add ``values[k]`` to the symmetric matrix entry (k + a, k + b), b >= a, stored in
    ``scipy.linalg.solveh_banded`` upper form with two super-diagonals."""
    m = len(values)
    band[2 - (b - a), b:b + m] += values


def _band_matrix(band: np.ndarray) -> sp.csr_matrix:
    n = band.shape[1]
    d0, d1, d2 = band[2], band[1, 1:], band[0, 2:]
    return sp.diags([d2, d1, d0, d1, d2], [-2, -1, 0, 1, 2], shape=(n, n)).tocsr()


@dataclass
class ShankMeasurement:
    """What the fit needs, all in the tibia frame: angular rate, its derivative, and d''.

    ``relative_m_s2`` is the measured acceleration of the tibia origin minus that of the hip
    centre (gravity cancels).
    """

    omega_rad_s: np.ndarray
    alpha_rad_s2: np.ndarray
    relative_m_s2: np.ndarray


def _point_acc_in_body(f_body: np.ndarray, w: np.ndarray, a_w: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """Specific force at a point ``lever`` from the sensor (all in body coordinates)."""
    r = np.tile(np.asarray(lever, dtype=float), (len(w), 1))
    return f_body + np.cross(a_w, r) + np.cross(w, np.cross(w, r))


def shank_measurement(geometry: KneeGeometry, *, pelvis_rot: Rotation, pelvis_mount: Rotation,
                      pelvis_acc: np.ndarray, pelvis_gyro: np.ndarray, pelvis_sensor_pos_m: np.ndarray,
                      shank_rot: Rotation, shank_mount: Rotation, shank_acc: np.ndarray,
                      shank_gyro: np.ndarray, shank_sensor_pos_m: np.ndarray, dt: float) -> ShankMeasurement:
    """Measured relative acceleration and shank angular motion, in the tibia frame.

    ``*_rot`` are the bodies' orientations in ground (only the pelvis-to-tibia relative
    rotation is used, never differentiated); ``*_mount`` the calibrated sensor-to-body
    rotations; ``*_sensor_pos_m`` the sensor positions in their bodies.

    Parameters
    ----------
    geometry
        The knee (:func:`knee_geometry`), for the hip centre in the pelvis.
    pelvis_rot
        Orientations (T samples) of the pelvis body in ground.
    pelvis_mount
        Sensor-to-body rotation of the pelvis sensor.
    pelvis_acc
        (T, 3) specific force of the pelvis sensor in its frame (m/s^2).
    pelvis_gyro
        (T, 3) angular rate of the pelvis sensor in its frame (rad/s).
    pelvis_sensor_pos_m
        (3,) pelvis sensor position in the pelvis body (m).
    shank_rot
        Orientations (T samples) of the tibia body in ground.
    shank_mount
        Sensor-to-body rotation of the shank sensor.
    shank_acc
        (T, 3) specific force of the shank sensor in its frame (m/s^2).
    shank_gyro
        (T, 3) angular rate of the shank sensor in its frame (rad/s).
    shank_sensor_pos_m
        (3,) shank sensor position in the tibia body (m).
    dt
        Sample interval (s), for the angular accelerations.

    Returns
    -------
    ShankMeasurement
        (T, 3) each: tibia angular rate (rad/s), its derivative (rad/s^2) and the relative
        acceleration (m/s^2), in the tibia frame.
    """
    w_t = shank_mount.apply(shank_gyro)
    a_t = np.gradient(w_t, dt, axis=0)
    acc_tib = _point_acc_in_body(shank_mount.apply(shank_acc), w_t, a_t, -np.asarray(shank_sensor_pos_m))
    w_p = pelvis_mount.apply(pelvis_gyro)
    a_p = np.gradient(w_p, dt, axis=0)
    acc_hip = _point_acc_in_body(pelvis_mount.apply(pelvis_acc), w_p, a_p,
                                 geometry.hip_in_pelvis_m - np.asarray(pelvis_sensor_pos_m))
    rel = (shank_rot.inv() * pelvis_rot).apply(acc_hip)
    return ShankMeasurement(w_t, a_t, acc_tib - rel)


class HeadingShiftedMeasurement:
    """:func:`shank_measurement` for shank orientations turned about the vertical, computed once.

    Only the sacrum sensor's hip-centre acceleration, moved into the tibia frame, depends on a
    shank heading offset ``delta`` (the shank orientations rotated by ``-delta`` about ground
    vertical): ``R_tibia^T H(delta) R_pelvis a_hip``. Everything else (the shank's angular rate
    and its derivative, the tibia-origin acceleration, ``R_pelvis a_hip`` in ground) is computed
    once, so each heading costs one rotation about y and one rotation into the tibia frame.

    Parameters
    ----------
    geometry, pelvis_rot, pelvis_mount, pelvis_acc, pelvis_gyro, pelvis_sensor_pos_m,
    shank_rot, shank_mount, shank_acc, shank_gyro, shank_sensor_pos_m, dt
        As :func:`shank_measurement` (``shank_rot``: the uncorrected shank orientations).

    Examples
    --------
    >>> meas = HeadingShiftedMeasurement(geo, **signals)(np.radians(3.0))  # doctest: +SKIP
    """

    def __init__(self, geometry: KneeGeometry, *, pelvis_rot: Rotation, pelvis_mount: Rotation,
                 pelvis_acc: np.ndarray, pelvis_gyro: np.ndarray, pelvis_sensor_pos_m: np.ndarray,
                 shank_rot: Rotation, shank_mount: Rotation, shank_acc: np.ndarray,
                 shank_gyro: np.ndarray, shank_sensor_pos_m: np.ndarray, dt: float) -> None:
        w_t = shank_mount.apply(shank_gyro)
        a_t = np.gradient(w_t, dt, axis=0)
        self.omega_rad_s, self.alpha_rad_s2 = w_t, a_t
        self.tibia_m_s2 = _point_acc_in_body(shank_mount.apply(shank_acc), w_t, a_t,
                                             -np.asarray(shank_sensor_pos_m))
        w_p = pelvis_mount.apply(pelvis_gyro)
        a_p = np.gradient(w_p, dt, axis=0)
        acc_hip = _point_acc_in_body(pelvis_mount.apply(pelvis_acc), w_p, a_p,
                                     geometry.hip_in_pelvis_m - np.asarray(pelvis_sensor_pos_m))
        self.hip_ground_m_s2 = pelvis_rot.apply(acc_hip)
        self.ground_to_tibia = np.swapaxes(shank_rot.as_matrix(), 1, 2)

    def __call__(self, delta_rad: float) -> ShankMeasurement:
        """The measurement with the shank orientations rotated by ``-delta_rad`` about y."""
        c, s = np.cos(delta_rad), np.sin(delta_rad)
        g = self.hip_ground_m_s2
        turned = np.stack([c * g[:, 0] + s * g[:, 2], g[:, 1], c * g[:, 2] - s * g[:, 0]], axis=1)
        rel = np.einsum("tij,tj->ti", self.ground_to_tibia, turned)
        return ShankMeasurement(self.omega_rad_s, self.alpha_rad_s2, self.tibia_m_s2 - rel)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross's axis handling costs more than the
    arithmetic at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _ppoly(spline: BSpline) -> PPoly:
    """The piecewise-polynomial form of a vector-valued B-spline (scipy converts one column
    at a time; the columns share the breakpoints)."""
    cols = [PPoly.from_spline(BSpline(spline.t, spline.c[:, j], spline.k)) for j in range(spline.c.shape[1])]
    return PPoly(np.stack([c.c for c in cols], axis=-1), cols[0].x)


def _value_and_derivatives(pp: PPoly, x: np.ndarray, n: int) -> list[np.ndarray]:
    """A spline's value and first ``n`` derivatives at ``x`` (inside its breakpoints) from one
    interval search, by Horner's rule on its piecewise-polynomial form (the B-spline's own
    polynomials, to rounding).

    All derivatives come from one Horner pass (repeated synthetic division: ``p_j`` holds the
    j-th derivative over j!), about half the arithmetic of one pass per derivative. The pass
    runs on (3, N) blocks, each component's N values contiguous (on (N, 3) blocks numpy's
    loops run over three values at a time, ~1.6x slower); the results are (N, 3) views of them.
    """
    brk = pp.x
    c = np.ascontiguousarray(np.moveaxis(pp.c, 2, 1))  # (order + 1, 3, intervals): small
    i = np.clip(np.searchsorted(brk, x, side="right") - 1, 0, c.shape[2] - 1)
    dx = x - brk[i]
    # (order + 1, 3, N), highest power first
    coef = np.take(c, i, axis=2)
    p = [coef[0].copy()] + [None] * n   # p[j] stays zero (None) until coefficient j is reached
    for m in range(1, coef.shape[0]):
        for j in range(min(m, n), 0, -1):
            if p[j] is None:
                p[j] = p[j - 1].copy()
            else:
                p[j] *= dx
                p[j] += p[j - 1]
        p[0] *= dx
        p[0] += coef[m]
    out, fac = [], 1.0
    for j in range(n + 1):
        fac *= max(j, 1)
        v = np.zeros_like(p[0]) if p[j] is None else p[j]
        out.append((v * fac if j > 1 else v).T)
    return out


def _rotation_terms(meas: ShankMeasurement, sl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns (each (3, N), component-major) of ``Omega = [alpha]x + [w]x [w]x`` per sample:
    ``Omega v`` is ``alpha x v + w x (w x v)``, the same for every knee trajectory, so a fit
    builds it once and applies it as three column products (three cross products per
    application otherwise)."""
    w, a = meas.omega_rad_s[sl], meas.alpha_rad_s2[sl]
    om = w[:, :, None] * w[:, None, :]
    om -= np.einsum("ti,ti->t", w, w)[:, None, None] * np.eye(3)
    om[:, 0, 1] -= a[:, 2]
    om[:, 0, 2] += a[:, 1]
    om[:, 1, 0] += a[:, 2]
    om[:, 1, 2] -= a[:, 0]
    om[:, 2, 0] -= a[:, 1]
    om[:, 2, 1] += a[:, 0]
    return tuple(np.ascontiguousarray(om[:, :, k].T) for k in range(3))


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (3, N) component-major arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def _model_acceleration(geometry: KneeGeometry, meas: ShankMeasurement, q, qd, qdd, sl, omega=None):
    """d'' in the tibia frame for d = -R H(q), and its partial derivatives, each (N, 3);
    ``omega``: the columns from :func:`_rotation_terms` of the same ``meas`` and ``sl`` (built
    when None).

    Computed component-major, (3, N) (each component's N values contiguous: numpy's loops over
    (N, 3) arrays times (N, 1) factors run three values at a time, several times slower), and
    returned as (N, 3) views.
    """
    qc = geometry._clip(q)
    h, h1, h2, h3 = (v.T for v in _value_and_derivatives(geometry._h_pp, qc, 3))  # (3, N)
    w = meas.omega_rad_s[sl].T
    o0, o1, o2 = _rotation_terms(meas, sl) if omega is None else omega
    w_h1 = _cross_rows(w, h1)
    d = -(o0 * h[0] + o1 * h[1] + o2 * h[2] + 2 * w_h1 * qd + h2 * qd**2 + h1 * qdd)
    dq = -(o0 * h1[0] + o1 * h1[1] + o2 * h1[2] + 2 * _cross_rows(w, h2) * qd + h3 * qd**2 + h2 * qdd)
    dqd = -(2 * w_h1 + 2 * h2 * qd)
    dqdd = -h1
    return d.T, dq.T, dqd.T, dqdd.T


def fit_knee_angle(geometry: KneeGeometry, meas: ShankMeasurement, dt: float, *,
                   anchor: np.ndarray | None, valid: np.ndarray | None = None,
                   accel_sigma_m_s2: float = 0.5, qdd_sigma_rad_s2: float = 150.0,
                   anchor_sigma_rad: float = np.radians(1.0), iterations: int = 30,
                   tolerance_rad: float = 1e-7, q0: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Fit the knee angle q(t) (rad) to the measured relative acceleration.

    Minimises ``sum |d''(q) - m|^2 / sa^2 + |D2 q / dt^2|^2 / sq^2 + sum_anchor (q - q0)^2 / s0^2``
    by damped Gauss-Newton on sparse normal equations. d'' is written analytically in the tibia
    frame (``-(alpha x H + w x (w x H) + 2 w x H' q' + H'' q'^2 + H' q'')``, with w and alpha from
    the shank gyroscope and q', q'' central differences), so orientations are never
    differentiated.

    Parameters
    ----------
    anchor
        (T,) bool: samples where q is held at the model default (the static window).
    valid
        (T,) bool: samples whose measurement is usable (others are bridged by the prior).
    q0
        Starting trajectory (default: 20 deg of flexion, the default on the anchor).

    Returns
    -------
    q, info
        (T,) knee angle in rad; iterations, convergence, RMS residual (m/s^2).
    """
    n = len(meas.relative_m_s2)
    if n < 5:
        raise ValidationError("trial too short for the thigh-less fit", expected=">= 5 samples", actual=n)
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, bool)
    finite = np.all(np.isfinite(meas.relative_m_s2), axis=1) & np.all(np.isfinite(meas.omega_rad_s), axis=1) \
        & np.all(np.isfinite(meas.alpha_rad_s2), axis=1)
    ok = (valid & finite)[1:-1]
    meas = ShankMeasurement(*(np.where(finite[:, None], x, 0.0) for x in
                              (meas.omega_rad_s, meas.alpha_rad_s2, meas.relative_m_s2)))
    sl = slice(1, n - 1)
    m = meas.relative_m_s2[sl]
    w_meas = np.where(ok, 1.0 / accel_sigma_m_s2, 0.0)
    anchor = np.zeros(n, bool) if anchor is None else np.asarray(anchor, bool)
    ai = np.flatnonzero(anchor)
    if q0 is None:
        q = np.full(n, geometry.default_rad + np.radians(20.0))
        q[anchor] = geometry.default_rad
    else:
        q = np.asarray(q0, dtype=float).copy()

    omega = _rotation_terms(meas, sl)  # independent of q: once per fit
    ps = 1.0 / dt**2 / qdd_sigma_rad_s2

    def residual(qv):
        qd = (qv[2:] - qv[:-2]) / (2 * dt)
        qdd = (qv[2:] - 2 * qv[1:-1] + qv[:-2]) / dt**2
        d, dq, dqd, dqdd = _model_acceleration(geometry, meas, qv[1:-1], qd, qdd, sl, omega)
        r1 = (w_meas[:, None] * (d - m)).ravel()
        # the prior's residuals D2 q / dt^2 / sq, the products a sparse second-difference
        # matrix would form, in its order (without its per-call overhead)
        prior = ps * qv[:-2] + (-2.0 * ps) * qv[1:-1] + ps * qv[2:]
        r = np.concatenate([r1, prior, (qv[ai] - geometry.default_rad) / anchor_sigma_rad])
        return r, (dq, dqd, dqdd)

    # The normal equations are pentadiagonal (each residual touches q[k-1..k+1]): they are
    # accumulated and solved in banded form (O(n)), the same matrices as J^T J of the stacked
    # sparse Jacobian.
    base_band = np.zeros((3, n))
    for a, b, v in ((0, 0, 1.0), (1, 1, 4.0), (2, 2, 1.0), (0, 1, -2.0), (1, 2, -2.0), (0, 2, 1.0)):
        _band_add(base_band, a, b, np.full(n - 2, v * ps**2))
    base_band[2, ai] += 1.0 / anchor_sigma_rad**2

    def normal_equations(parts, r):
        # component-major, (3, N): the partials are views of such arrays (_model_acceleration)
        dq, dqd, dqdd = (v.T for v in parts)
        c = (w_meas * (-dqd / (2 * dt) + dqdd / dt**2), w_meas * (dq - 2 * dqdd / dt**2),
             w_meas * (dqd / (2 * dt) + dqdd / dt**2))
        band = base_band.copy()
        for a in range(3):
            for b in range(a, 3):
                _band_add(band, a, b, np.einsum("ji,ji->i", c[a], c[b]))
        r1 = r[: 3 * (n - 2)].reshape(-1, 3).T
        rp = r[3 * (n - 2): 3 * (n - 2) + n - 2]
        g = np.zeros(n)
        for a, pa in enumerate((1.0, -2.0, 1.0)):
            g[a:n - 2 + a] += np.einsum("ji,ji->i", c[a], r1) + pa * ps * rp
        g[ai] += r[3 * (n - 2) + n - 2:] / anchor_sigma_rad
        return band, g

    r, parts = residual(q)
    cost = float(r @ r)
    mu = 1e-4
    info: dict = {"iterations": 0, "converged": False}
    for it in range(iterations):
        band, g = normal_equations(parts, r)
        while True:
            damped = band.copy()
            damped[2] = band[2] * (1.0 + mu) + mu * 1e-12
            try:
                step = solveh_banded(damped, -g, check_finite=False)
            except np.linalg.LinAlgError:  # not positive definite numerically: general solver
                step = spsolve(_band_matrix(damped).tocsc(), -g)
            r_new, parts_new = residual(q + step)
            c_new = float(r_new @ r_new)
            if c_new <= cost or mu > 1e8:
                break
            mu *= 10.0
        info["iterations"] = it + 1
        if c_new <= cost:
            q, r, parts, cost = q + step, r_new, parts_new, c_new
            mu = max(mu / 10.0, 1e-9)
        if np.max(np.abs(step)) < tolerance_rad:
            info["converged"] = True
            break
    res = r[: 3 * (n - 2)].reshape(-1, 3)[ok] * accel_sigma_m_s2
    info["rms_residual_m_s2"] = float(np.sqrt(np.mean(np.sum(res**2, axis=1)))) if len(res) else float("nan")
    info["cost"] = cost
    return q, info


def heading_rotation(delta_rad: float) -> Rotation:
    """Rotation by ``delta_rad`` about ground vertical (y)."""
    return Rotation.from_rotvec([0.0, float(delta_rad), 0.0])


def relative_heading(fit, search_rad: float, tolerance_rad: float = np.radians(0.2)) -> tuple[float, dict]:
    """Heading of the shank sensor's Earth frame relative to the sacrum sensor's.

    ``fit(delta)`` fits the knee with the shank orientation rotated by ``-delta`` about the
    vertical and returns the fit's cost; the delta of least cost in ``[-search_rad, search_rad]``
    is found by bounded scalar minimisation (the cost is smooth and single-valleyed near truth).
    """
    res = minimize_scalar(fit, bounds=(-search_rad, search_rad), method="bounded",
                          options={"xatol": tolerance_rad})
    return float(res.x), {"evaluations": int(res.nfev), "cost": float(res.fun)}


def thigh_orientation(geometry: KneeGeometry, shank_rot: Rotation, q: np.ndarray) -> Rotation:
    """Femur orientation in ground implied by the shank orientation and knee angle q.

    Parameters
    ----------
    geometry
        The knee (:func:`knee_geometry`).
    shank_rot
        Tibia orientations in ground.
    q
        Knee angles (rad).

    Returns
    -------
    Rotation
        Femur orientations in ground.
    """
    # R_tibia R_FT^T as one quaternion product in numpy (scipy's composition of stacks costs
    # ~30x more at 10^4 samples); scalar-last, as scipy stores them
    p = shank_rot.as_quat()
    c = geometry.tibia_in_femur(q).as_quat()
    c[:, :3] *= -1.0  # the inverse of a unit quaternion: its conjugate
    pv, cv = p[:, :3], c[:, :3]
    out = np.empty_like(p)
    out[:, 3] = p[:, 3] * c[:, 3] - np.einsum("ti,ti->t", pv, cv)
    out[:, :3] = p[:, 3, None] * cv + c[:, 3, None] * pv + _cross(pv, cv)
    return Rotation.from_quat(out)
