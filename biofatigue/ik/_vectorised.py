"""Vectorised orientation IK: OpenSim's IMU IK problem solved for all frames at once with numpy.

The problem is the one OpenSim's ``InverseKinematicsSolver`` with an ``OrientationsReference``
solves per frame (Simbody's ``OrientationSensors`` goal): minimise ``sum_i w_i a_i^2`` over the
model's free coordinates, ``a_i`` the angle between sensor i's model frame (``R_GB(q) R_BS``) and
its observed orientation, with the coordinates' ranges as bounds where they are clamped. Locked
coordinates stay at their defaults and coupled coordinates follow their
CoordinateCouplerConstraint exactly (OpenSim holds both with a penalty, within ~1e-3 deg).
Coordinates on no sensor's path and translations (which orientations do not see) stay at their
defaults.

Every joint comes from the model through :class:`biofatigue.model.BatchKinematics` (frames,
axes, functions, couplers), so any model it can read works. Method, per frame but vectorised
over frames:

1. Start: the model's default pose; joints down the tree are then solved one at a time against
   the sensors below them, with the already solved parent coordinates: a joint of three
   rotations about orthogonal axes, each a linear function of its own coordinate (pelvis, hips,
   lumbar in Rajagopal models) in closed form (an Euler decomposition of the sensor's implied
   relative rotation); any other joint (the knee with its coupled rotations against the shank
   sensor, then the ankle and the subtalar against the foot sensor) by a few damped
   Gauss-Newton steps on its own coordinates, joints of one generation (both knees) together.
2. Levenberg-Marquardt on all free coordinates jointly (the sensors of a chain interact: a
   one-coordinate knee cannot follow the shank sensor exactly, so the hip is pulled by both the
   thigh and the shank sensor), with the exact Jacobian of the rotation-vector residuals
   (``-J_l^-1(r) R_GS^T w_q``, ``w_q`` the partial angular velocity of coordinate q), bounds by
   projection with an active set, until every frame's step is below 1e-5 rad (convergence is
   quadratic: that last step leaves ~1e-10 rad); a frame still moving after 60 iterations is
   kept and counted in the IK report (``unconverged_frames``).
3. Coordinates with a range wider than one turn (``pelvis_rotation`` widened for turns) are
   unwrapped over time starting from the branch nearest their default, as OpenSim's tracking
   from the previous frame gives.

Work per iteration is kept to what the step needs (the results are those of the plain method
to rounding): a frame whose proposed step already meets the tolerance gets its residuals only
(its Jacobian at the new point would never be used); partial velocities are computed only for
the coordinates being solved; in the joint-by-joint start, the rotations of the bodies above
the joints being solved are computed once; systems of more than three unknowns are solved by
LAPACK. The residuals are taken in each sensor's body frame (``R_GB^T R_GO R_BS^T``: the same
angles, cost and normal equations as in the sensor frame, one constant product fewer per
sensor), their 3x3 products frame-last (einsum over contiguous frames instead of numpy's
batched matmul over (T, 3, 3) stacks), and the residuals of the last accepted step are the
reported ones (no evaluation after the loop).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from biofatigue.model import BatchKinematics, JointDefinition, frame_in_base


_TOL_RAD = 1e-5  # the step that reaches it leaves ~1e-10 rad (quadratic convergence)
_MAX_ITER = 60


def _left_jacobian_inverse(phi: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """``scale * J_l^-1(phi)`` frame-last, (3, 3, N): the inverse left Jacobian of SO(3) at
    rotation vectors ``phi`` (N, 3), ``I - [phi]x / 2 + c(theta) [phi]x^2``, written entry by
    entry through ``[phi]x^2 = phi phi^T - theta^2 I`` (applying ``[phi]x`` twice to a matrix
    costs ~4x more)."""
    th2 = np.einsum("ti,ti->t", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    coef = np.where(small, 1.0 / 12.0, 1.0 / ths**2 - (1 + np.cos(ths)) / (2 * ths * np.sin(ths)))
    cs = scale * coef
    p0, p1, p2 = phi[:, 0], phi[:, 1], phi[:, 2]
    h0, h1, h2 = 0.5 * scale * p0, 0.5 * scale * p1, 0.5 * scale * p2
    d = scale - cs * th2
    c01, c02, c12 = cs * p0 * p1, cs * p0 * p2, cs * p1 * p2
    out = np.empty((3, 3, len(phi)))
    out[0, 0] = d + cs * p0 * p0
    out[1, 1] = d + cs * p1 * p1
    out[2, 2] = d + cs * p2 * p2
    out[0, 1] = c01 + h2
    out[1, 0] = c01 - h2
    out[0, 2] = c02 - h1
    out[2, 0] = c02 + h1
    out[1, 2] = c12 + h0
    out[2, 1] = c12 - h0
    return out


def _log(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of rotation matrices (N, 3, 3) (faster than scipy for the small
    angles of IK residuals; scipy's robust formula for angles near pi). Computed component-major
    and returned as an (N, 3) view of a (3, N) array (an (N, 3) array times an (N, 1) factor runs
    numpy's loops three values at a time, several times slower)."""
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    th = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]])
    small = th < 1e-4
    k = np.where(small, 0.5 + th**2 / 12.0, th / (2.0 * np.sin(np.where(small, 1.0, th))))
    out = (k * v).T
    big = th > 2.5
    if big.any():
        out[big] = Rotation.from_matrix(r[big]).as_rotvec()
    return out


def _cholesky_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve SPD systems a (N, n, n) x = b (N, n), vectorised over N.

    Up to 3 unknowns by a Cholesky factorisation vectorised over N (LAPACK's batched loop costs
    about a microsecond per system, more than the arithmetic); larger systems by LAPACK through
    ``numpy.linalg.solve`` (16 unknowns: ~3.5x faster than the vectorised loop over columns).
    """
    n = a.shape[1]
    if n > 3:
        return np.linalg.solve(a, b[..., None])[..., 0]
    low = np.zeros_like(a)
    for j in range(n):
        d = a[:, j, j] - np.einsum("tk,tk->t", low[:, j, :j], low[:, j, :j])
        d = np.sqrt(np.maximum(d, 1e-300))
        low[:, j, j] = d
        if j + 1 < n:
            low[:, j + 1:, j] = (a[:, j + 1:, j] - np.einsum("tik,tk->ti", low[:, j + 1:, :j],
                                                               low[:, j, :j])) / d[:, None]
    y = np.empty_like(b)
    for j in range(n):
        y[:, j] = (b[:, j] - np.einsum("tk,tk->t", low[:, j, :j], y[:, :j])) / low[:, j, j]
    x = np.empty_like(b)
    for j in range(n - 1, -1, -1):
        x[:, j] = (y[:, j] - np.einsum("tk,tk->t", low[:, j + 1:, j], x[:, j + 1:])) / low[:, j, j]
    return x


def _euler_xyz(m: np.ndarray) -> np.ndarray:
    """Body-fixed x-y-z angles (N, 3) of rotation matrices (N, 3, 3): ``m = Rx(a) Ry(b) Rz(c)``,
    read from the matrix entries (scipy's conversion through quaternions costs ~5x more); within
    0.1 deg of gimbal lock (``|b|`` near 90 deg) scipy's robust conversion."""
    sb = np.clip(m[:, 0, 2], -1.0, 1.0)
    ang = np.stack([np.arctan2(-m[:, 1, 2], m[:, 2, 2]), np.arcsin(sb), np.arctan2(-m[:, 0, 1], m[:, 0, 0])],
                   axis=1)
    near = np.abs(sb) > np.cos(np.radians(0.1))
    if near.any():
        ang[near] = Rotation.from_matrix(m[near]).as_euler("XYZ")
    return ang


@dataclass
class _Sensor:
    label: str
    body: str
    r_bs: np.ndarray  # sensor frame in body
    weight: float


class VectorisedIK:
    """The orientation-IK problem of one model and sensor set, solved for many frames at once.

    Parameters
    ----------
    model
        The OpenSim model as the IK stage prepared it (locks set, ``<body>_imu`` frames).
    labels
        Sensor labels, one ``<body>_imu`` offset frame each (``frames``).
    frames
        label -> OpenSim offset frame.
    weights
        label -> orientation weight.

    Raises
    ------
    ValidationError
        A joint :class:`~biofatigue.model.BatchKinematics` cannot evaluate (names the joint).
    """

    def __init__(self, model: Any, labels: list[str], frames: dict[str, Any], weights: dict[str, float]) -> None:
        self.kin = kin = BatchKinematics.from_model(model)
        self.sensors = []
        for lab in labels:
            body, q, _ = frame_in_base(frames[lab])
            self.sensors.append(_Sensor(lab, body, Rotation.from_quat(q, scalar_first=True).as_matrix(),
                                        float(weights[lab])))
        n = len(kin.coordinate_names)
        self.dependent = {c.dependent: c for c in kin.couplers}
        on_path: set[int] = set()
        for s in self.sensors:
            for j in kin.path_to_ground(s.body):
                for axis, ci, fn in j.rotations:
                    if ci >= 0 and not fn.constant:
                        on_path.add(ci)
        # a coupled coordinate on a sensor's path moves with its independent coordinate; the
        # others (the patella's) are set once at the end
        self.coupled_on_path = [ci for ci in on_path if ci in self.dependent]
        for ci in self.coupled_on_path:
            on_path.add(self.dependent[ci].independent)
        self.free = [i for i in range(n) if i in on_path and not kin.locked[i] and i not in self.dependent]
        self.lo = np.where(kin.clamped, kin.range_min, -np.inf)[self.free]
        self.hi = np.where(kin.clamped, kin.range_max, np.inf)[self.free]
        self.bodies = list(dict.fromkeys(s.body for s in self.sensors))

    # -------------------------------------------------------------------------------
    def _full(self, x: np.ndarray, base: np.ndarray, free: list[int]) -> np.ndarray:
        q = base.copy()
        q[:, free] = x
        for dep in self.coupled_on_path:
            c = self.dependent[dep]
            q[:, dep] = c.scale * c.function.value(q[:, c.independent])
        return q

    def _moving(self, free: list[int]) -> set[int]:
        """The free coordinates and the coupled coordinates that follow them."""
        return set(free) | {d for d, c in self.dependent.items() if c.independent in free}

    def _fixed_bodies(self, sensors: list[int], free: list[int]) -> list[str]:
        """Bodies on the sensors' paths that ``free`` does not move, nearest the moving joints
        (their rotations are computed once per solve instead of once per iteration)."""
        moving = self._moving(free)
        out = []
        for i in sensors:
            path = self.kin.path_to_ground(self.sensors[i].body)[::-1]  # from ground down
            for k, j in enumerate(path):
                if any(ci in moving for _, ci, _ in j.rotations):
                    if k > 0:
                        out.append(path[k - 1].child_body)
                    break
        return list(dict.fromkeys(out))

    def _residuals(self, q: np.ndarray, r_gob: np.ndarray, sensors: list[int], free: list[int],
                   jacobian: bool = True, known: dict[str, np.ndarray] | None = None):
        """Weighted residuals (T, 3k) and Jacobian (T, 3k, n) of the given sensors; ``r_gob``:
        the body orientations the observations imply (see :meth:`solve`); ``known``: rotations
        of bodies that ``free`` does not move (see :meth:`_fixed_bodies`).

        Each residual is the rotation vector of ``R_GB^T R_GOB`` in the body frame: the sensor
        frame's ``R_GS^T R_GO`` turned by the constant ``R_BS`` (same angle, the same cost and
        normal equations), which saves a product with ``R_BS`` per sensor and evaluation."""
        kin = self.kin
        bodies = list(dict.fromkeys(self.sensors[i].body for i in sensors))
        # partial velocities of the free coordinates and of those coupled to them only
        rots = kin.body_rotations(q, bodies, partials=self._moving(free) if jacobian else False, known=known)
        col = {c: k for k, c in enumerate(free)}
        T = q.shape[0]
        res = np.empty((T, 3 * len(sensors)))
        jac = np.zeros((T, 3 * len(sensors), len(free))) if jacobian else None
        # The 3x3 products per sensor are formed frame-last, (3, 3, T): numpy's batched matmul
        # over (T, 3, 3) stacks costs ~7x more per product than einsum over contiguous frames.
        # The body rotations come frame-last from body_rotations (no copy below); the
        # observations are copied once per call.
        for k, i in enumerate(sensors):
            s = self.sensors[i]
            r_gb, parts = rots[s.body] if jacobian else (rots[s.body], None)
            gb = np.ascontiguousarray(r_gb.transpose(1, 2, 0))
            gob = np.ascontiguousarray(r_gob[:, i].transpose(1, 2, 0))
            # R_GB^T R_GOB; _log reads its entries through a (T, 3, 3) view
            phi = _log(np.einsum("jin,jkn->ikn", gb, gob).transpose(2, 0, 1))
            sw = np.sqrt(s.weight)
            res[:, 3 * k:3 * k + 3] = sw * phi
            if jacobian:
                a = np.einsum("ijn,kjn->ikn", _left_jacobian_inverse(phi, -sw), gb)  # -sw J_l^-1 R_GB^T
                cols, ws = [], []
                for ci, w in parts.items():
                    if ci in self.dependent:  # chain rule through the coupler
                        c = self.dependent[ci]
                        w = w * (c.scale * c.function.derivative(q[:, c.independent]))[:, None]
                        ci = c.independent
                    if ci in col:
                        cols.append(col[ci])
                        ws.append(w)
                if cols:
                    block = np.einsum("ijn,jkn->ikn", a, np.stack([w.T for w in ws], axis=1))  # (3, m, T)
                    if len(set(cols)) == len(cols):  # only sensor k writes these rows: one assignment
                        # through one flat index per frame (~1.3x faster than a slice and a list)
                        flat = ((3 * k + np.arange(3))[:, None] * len(free) + np.asarray(cols)).ravel()
                        jac.reshape(T, -1)[:, flat] = block.reshape(3 * len(cols), T).T
                    else:
                        for m, cc in enumerate(cols):
                            jac[:, 3 * k:3 * k + 3, cc] += block[:, m].T
        return res, jac

    def _lm(self, base: np.ndarray, r_gob: np.ndarray, sensors: list[int], free: list[int],
            max_iter: int = _MAX_ITER, tol: float = _TOL_RAD
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Levenberg-Marquardt over ``free`` for every frame; returns (q, converged, residuals at
        q), the residuals None when there is nothing to solve."""
        if not free or not sensors:
            return base, np.ones(len(base), bool), None
        fi = [self.free.index(c) for c in free]
        lo, hi = self.lo[fi], self.hi[fi]
        x = np.clip(base[:, free], lo, hi)
        T, n = x.shape
        lam = np.full(T, 1e-6)
        done = np.zeros(T, bool)
        q_start = self._full(x, base, free)
        fixed = self._fixed_bodies(sensors, free)
        known_all = self.kin.body_rotations(q_start, fixed) if fixed else None

        def residuals(q, rows, jacobian=True):
            """Residuals at ``q`` of the frames ``rows`` (None: all)."""
            known = known_all if rows is None or known_all is None else {b: r[rows] for b, r in known_all.items()}
            return self._residuals(q, r_gob if rows is None else r_gob[rows], sensors, free, jacobian, known)

        res, jac = residuals(q_start, None)
        cost = np.einsum("ti,ti->t", res, res)
        for it in range(max_iter):
            act = np.flatnonzero(~done)
            if not len(act):
                break
            full = len(act) == T  # plain views instead of fancy-indexed copies
            ja, ra, xa = (jac, res, x) if full else (jac[act], res[act], x[act])
            h = np.swapaxes(ja, 1, 2) @ ja
            g = np.einsum("tki,tk->ti", ja, ra)
            frozen = ((xa <= lo + 1e-12) & (g > 0)) | ((xa >= hi - 1e-12) & (g < 0))
            diag = h.reshape(len(act), n * n)[:, ::n + 1]  # a view: damping added in place
            diag += lam[act, None] * diag + 1e-12
            fr = np.flatnonzero(frozen.any(axis=1))
            if len(fr):  # a coordinate at its bound moving out: its row and column become identity
                f = frozen[fr]
                hf = np.where(f[:, :, None] | f[:, None, :], 0.0, h[fr])
                hf.reshape(len(fr), n * n)[:, ::n + 1] += f
                h[fr] = hf
                g = np.where(frozen, 0.0, g)
            step = -_cholesky_solve(h, g)
            xn = np.clip(xa + step, lo, hi)
            moved = np.max(np.abs(xn - xa), axis=1)
            qn = self._full(xn, base if full else base[act], free)
            # a frame whose step meets the tolerance is done if the step is accepted, and keeps
            # its current Jacobian if not: its Jacobian at the new point is never used
            last = moved < tol
            if not last.any():
                rn, jn = residuals(qn, None if full else act)
            else:
                rn = np.empty_like(ra)
                jn = np.empty_like(ja)  # rows of `last` frames stay unset: never read
                more = np.flatnonzero(~last)
                if len(more):
                    rn[more], jn[more] = residuals(qn[more], act[more])
                rn[last], _ = residuals(qn[last], act[last], jacobian=False)
            cn = np.einsum("ti,ti->t", rn, rn)
            ok = cn <= cost[act] * (1 + 1e-12) + 1e-30
            if full and ok.all():
                x, res, jac, cost = xn, rn, jn, cn
            else:
                acc = act[ok]
                x[acc], res[acc], jac[acc], cost[acc] = xn[ok], rn[ok], jn[ok], cn[ok]
            lam[act[ok]] = np.maximum(lam[act[ok]] / 3.0, 1e-9)
            lam[act[~ok]] *= 4.0
            done[act[ok & (moved < tol)]] = True
            done[act[~ok & (lam[act] > 1e8)]] = True
        self.iterations_ = getattr(self, 'iterations_', []) + [it + 1]
        return self._full(x, base, free), done, res

    # -------------------------------------------------------------------------------
    def _euler_joint(self, j: JointDefinition) -> list[int] | None:
        """Coordinates (in rotation order) when ``j``'s rotation is three orthogonal axes, each a
        linear function of its own free coordinate; else None."""
        rot = [(a, c, f) for a, c, f in j.rotations if not (c < 0 and f.constant and f.linear[1] == 0)]
        if len(rot) != 3 or any(c not in self.free or f.linear is None or f.linear[0] == 0 for _, c, f in rot):
            return None
        if len({c for _, c, _ in rot}) != 3:
            return None
        a = np.stack([ax for ax, _, _ in rot], axis=1)
        if np.max(np.abs(a.T @ a - np.eye(3))) > 1e-9:
            return None
        return [c for _, c, _ in rot]

    def _initial(self, r_gob: np.ndarray, T: int) -> np.ndarray:
        """Starting pose: joints solved one at a time down the tree (see the module docstring).
        Joints of one generation (both knees, both ankles) are solved in one vectorised call."""
        kin = self.kin
        q = np.tile(kin.default_values, (T, 1))
        paths = {i: kin.path_to_ground(s.body) for i, s in enumerate(self.sensors)}
        level = {"ground": 0}
        waves: dict[int, list[JointDefinition]] = {}
        for j in kin.joints:  # topological order
            level[j.child_body] = level[j.parent_body] + 1
            waves.setdefault(level[j.child_body], []).append(j)
        for depth in sorted(waves):
            lm_free: list[int] = []
            lm_sensors: list[int] = []
            for j in waves[depth]:
                mine = [c for c in j.coordinates if c in self.free]
                below = [i for i in paths if j in paths[i]]
                if not mine or not below:
                    continue
                d = {i: paths[i].index(j) for i in below}
                near = [i for i in below if d[i] == min(d.values())]
                euler = self._euler_joint(j)
                if euler is not None and d[near[0]] == 0:
                    self._euler_init(q, j, max(near, key=lambda i: self.sensors[i].weight), r_gob)
                else:
                    lm_free += mine
                    lm_sensors += [i for i in near if i not in lm_sensors]
            if lm_free:
                q, _, _ = self._lm(q, r_gob, lm_sensors, lm_free, max_iter=10, tol=1e-2)
        return q

    def _euler_init(self, q: np.ndarray, j: JointDefinition, i: int, r_gob: np.ndarray) -> None:
        """Closed-form coordinates of an Euler-type joint from sensor ``i`` on its child body."""
        kin = self.kin
        T = q.shape[0]
        r_gp = kin.body_rotations(q, [j.parent_body])[j.parent_body] if j.parent_body != "ground" \
            else np.broadcast_to(np.eye(3), (T, 3, 3))
        r_gf = r_gp @ j.parent_offset[0]
        r_gb = r_gob[:, i]
        r_fm = np.swapaxes(r_gf, 1, 2) @ r_gb @ j.child_offset[0]
        rot = [(a, c, f) for a, c, f in j.rotations if not (c < 0 and f.constant)]
        a = np.stack([ax for ax, _, _ in rot], axis=1)
        flip = np.linalg.det(a) < 0
        if flip:  # Rot(-a, -t) = Rot(a, t): a right-handed set for the decomposition
            a[:, 2] = -a[:, 2]
        m = a.T @ r_fm @ a
        ang = _euler_xyz(m)
        if flip:
            ang[:, 2] = -ang[:, 2]
        for k, (_, c, f) in enumerate(rot):
            slope, icpt = f.linear
            fi = self.free.index(c)
            q[:, c] = np.clip((ang[:, k] - icpt) / slope, self.lo[fi], self.hi[fi])

    def solve(self, r_go: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coordinates for observed sensor rotations ``r_go`` (T, S, 3, 3), labels in order.

        Returns
        -------
        q, max_error_deg, converged
            (T, n_coords) in radians/metres (CoordinateSet order), each frame's largest sensor
            orientation error (deg), and whether the solve met its step tolerance.
        """
        T = r_go.shape[0]
        # the body orientations each observation implies, R_GO R_BS^T: computed once, the
        # residuals compare them with the model's body orientations
        r_gob = np.empty_like(r_go, dtype=float)
        for i, s in enumerate(self.sensors):
            r_gob[:, i] = (np.ascontiguousarray(r_go[:, i]).reshape(-1, 3) @ s.r_bs.T).reshape(T, 3, 3)
        q0 = self._initial(r_gob, T)
        q, done, res = self._lm(q0, r_gob, list(range(len(self.sensors))), self.free)
        q = self.kin.apply_couplers(q)
        if res is None:
            res, _ = self._residuals(q, r_gob, list(range(len(self.sensors))), self.free, jacobian=False)
        # else the residuals of the last accepted step are those at q: the coupled coordinates
        # set above move no sensor (those on a sensor's path already follow their couplers)
        w = np.sqrt(np.array([s.weight for s in self.sensors]))
        ang = np.linalg.norm(res.reshape(T, -1, 3), axis=2) / np.where(w > 0, w, 1.0)
        kin = self.kin
        for c in self.free:
            if kin.rotational[c] and (not kin.clamped[c] or kin.range_max[c] - kin.range_min[c] > 2 * np.pi):
                u = np.unwrap(q[:, c])
                shift = 2 * np.pi * np.round((kin.default_values[c] - u[0]) / (2 * np.pi))
                u = u + shift
                if np.all((u >= kin.range_min[c] - 1e-9) & (u <= kin.range_max[c] + 1e-9)) or not kin.clamped[c]:
                    q[:, c] = u
        return q, np.degrees(ang.max(axis=1)), done
