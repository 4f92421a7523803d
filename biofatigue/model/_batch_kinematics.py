"""Batched forward kinematics: every body's pose for many coordinate sets at once, with numpy.

The joints are read from the OpenSim model once (parent and child offset frames, joint type,
rotation and translation axes, the functions of a CustomJoint's ``SpatialTransform``, the
model's CoordinateCouplerConstraints); afterwards no OpenSim call is made per frame. A body's
transform in ground is ``X_GP * X_PF * X_FM(q) * inv(X_BM)`` down the tree (P the parent body,
F the joint's parent frame, M its child frame on body B).

Joint types: ``WeldJoint``, ``PinJoint`` (rotation about z), ``SliderJoint`` (translation
along x), ``UniversalJoint`` (x then y, body-fixed), ``GimbalJoint`` and ``BallJoint`` (x-y-z
body-fixed Euler angles, as OpenSim sets them), ``FreeJoint`` (x-y-z body-fixed Euler angles,
then translation in the parent frame) and ``CustomJoint`` (three rotations in sequence about
their axes, body-fixed, then the translation ``sum f_k(q) axis_k`` in the parent frame). A
transform axis that is a function of one coordinate uses that function: ``Constant``,
``LinearFunction`` and ``MultiplierFunction`` of those are evaluated exactly; any other
one-argument OpenSim function (``SimmSpline``, ``NaturalCubicSpline``, ...) is tabulated on first
use on a grid of 2e-3 rad (or 2e-3 m) over the coordinate's range plus 0.2, with its value and
derivative from OpenSim, and interpolated by cubic Hermite polynomials (exact for piecewise
cubic splines between knots; body poses agree with OpenSim's to 1e-9 m and 1e-9 in the rotation
matrices in tests/test_model/test_model_batch_kinematics.py); values outside the grid are
computed by OpenSim itself. Other joint types, or an axis driven by several coordinates, are a
:class:`~biofatigue.errors.ValidationError` naming the joint.

Units: coordinates in the model's own units, radians for rotational and metres for
translational coordinates (not degrees), in the order of the model's CoordinateSet
(:attr:`BatchKinematics.coordinate_names`). Every coordinate is used as given (no constraint is
enforced); :meth:`BatchKinematics.apply_couplers` sets coupled coordinates (``knee_angle_*_beta``)
from their independent coordinate first when wanted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable, Collection, Sequence

import numpy as np

from biofatigue._opensim import opensim
from biofatigue.errors import ValidationError

_GRID_STEP = 2e-3
_GRID_MARGIN = 0.2
_EYE = np.eye(3)


# ------------------------------------------------------------------------------- functions
class _Function:
    """A one-argument function of a coordinate, vectorised: ``value(x)`` and ``derivative(x)``."""

    def __init__(self, value: Callable[[np.ndarray], np.ndarray],
                 derivative: Callable[[np.ndarray], np.ndarray], constant: bool = False,
                 linear: tuple[float, float] | None = None) -> None:
        self.value = value
        self.derivative = derivative
        self.constant = constant
        self.linear = linear  # (slope, intercept) when exactly linear


def _constant(c: float) -> _Function:
    return _Function(lambda x: np.full(np.shape(x), c), lambda x: np.zeros(np.shape(x)), constant=True,
                     linear=(0.0, c))


def _linear(a: float, b: float) -> _Function:
    return _Function(lambda x: a * np.asarray(x, float) + b, lambda x: np.full(np.shape(x), a),
                     linear=(a, b))


def _tabulated(fn: Any, lo: float, hi: float, where: str) -> _Function:
    """Cubic Hermite table of an OpenSim Function over [lo, hi] (values + derivatives)."""
    osim = opensim()
    n = int(np.ceil((hi - lo) / _GRID_STEP)) + 1
    grid = lo + _GRID_STEP * np.arange(n)
    x = osim.Vector(1, 0.0)
    d1 = osim.StdVectorInt()
    d1.append(0)
    table: list[np.ndarray] = []

    def tabulate() -> tuple[np.ndarray, np.ndarray]:
        # on first use: a model's patella or arm functions are often never evaluated
        if not table:
            f = np.empty(n)
            df = np.empty(n)
            try:
                for k, g in enumerate(grid):
                    x.set(0, float(g))
                    f[k] = fn.calcValue(x)
                    df[k] = fn.calcDerivative(d1, x)
            except RuntimeError as exc:
                raise ValidationError("cannot evaluate a joint function", column=where,
                                      expected="a function of one coordinate with a first derivative",
                                      actual=str(exc).strip().splitlines()[0][:120]) from exc
            table.extend((f, df))
        return table[0], table[1]

    h = _GRID_STEP

    def direct(xs: np.ndarray, order: int) -> np.ndarray:
        out = np.empty(len(xs))
        for i, v in enumerate(xs):
            x.set(0, float(v))
            out[i] = fn.calcValue(x) if order == 0 else fn.calcDerivative(d1, x)
        return out

    def evaluate(xs, order: int) -> np.ndarray:
        xs = np.asarray(xs, float)
        shape = xs.shape
        xs = xs.ravel()
        u = (xs - lo) / h
        inside = (u >= 0) & (u <= n - 1) & np.isfinite(u)
        out = np.full(len(xs), np.nan)
        if inside.any():
            f, df = tabulate()
            ui = u[inside]
            i = np.minimum(np.floor(ui).astype(int), n - 2)
            t = ui - i
            y0, y1, m0, m1 = f[i], f[i + 1], df[i] * h, df[i + 1] * h
            if order == 0:
                t2, t3 = t * t, t * t * t
                out[inside] = ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * m0
                               + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * m1)
            else:
                t2 = t * t
                out[inside] = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * m0
                               + (-6 * t2 + 6 * t) * y1 + (3 * t2 - 2 * t) * m1) / h
        outside = ~inside & np.isfinite(xs)
        if outside.any():  # rare: beyond the coordinate's range and margin
            out[outside] = direct(xs[outside], order)
        return out.reshape(shape)

    return _Function(lambda xs: evaluate(xs, 0), lambda xs: evaluate(xs, 1))


def _read_function(fn: Any, domain: tuple[float, float], where: str) -> _Function:
    osim = opensim()
    c = osim.Constant.safeDownCast(fn)
    if c is not None:
        return _constant(float(c.getValue()))
    lf = osim.LinearFunction.safeDownCast(fn)
    if lf is not None:
        return _linear(float(lf.getSlope()), float(lf.getIntercept()))
    mf = osim.MultiplierFunction.safeDownCast(fn)
    if mf is not None:
        inner = _read_function(mf.getFunction(), domain, where)
        s = float(mf.getScale())
        if inner.linear is not None:
            a, b = inner.linear
            return _constant(s * b) if a == 0 else _linear(s * a, s * b)
        return _Function(lambda x: s * inner.value(x), lambda x: s * inner.derivative(x))
    lo, hi = domain
    return _tabulated(fn, lo - _GRID_MARGIN, hi + _GRID_MARGIN, where)


# ---------------------------------------------------------------------------- rotations
def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices about a fixed unit ``axis`` by ``angle`` (T,) rad (Rodrigues)."""
    a = np.asarray(axis, float)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return _EYE + s * k + (1.0 - c) * (k @ k)


def _unit_rotation(unit: int, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations about coordinate axis ``unit`` (0, 1, 2) by ``angle`` (T,) rad: the
    four non-trivial entries set directly (Rodrigues' matrix products cost several times more)."""
    a, b = (unit + 1) % 3, (unit + 2) % 3
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((len(angle), 3, 3))
    r[:, unit, unit] = 1.0
    r[:, a, a] = c
    r[:, b, b] = c
    r[:, b, a] = s
    r[:, a, b] = -s
    return r


def _transform_of(frame: Any) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of an OpenSim frame in its base frame (offset frames) as numpy."""
    x = frame.findTransformInBaseFrame()
    r = x.R()  # keep the parent alive (SWIG lifetimes)
    m = np.array([[r.get(i, j) for j in range(3)] for i in range(3)])
    p = x.p()
    return m, np.array([p.get(0), p.get(1), p.get(2)])


def _times_constant(r: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(T, 3, 3) @ (3, 3) as one BLAS call; for a (T, 3, 3) view of frame-last (3, 3, T) data
    (what :meth:`JointDefinition.rotation` returns on a start) frame-last as well."""
    fl = r.transpose(1, 2, 0)
    if fl.flags.c_contiguous:
        return np.einsum("ijn,jk->ikn", fl, m).transpose(2, 0, 1)
    return (r.reshape(-1, 3) @ m).reshape(r.shape)


def _is_identity(r: np.ndarray) -> bool:
    """Whether a constant rotation is exactly the identity (its product would change nothing)."""
    return bool(np.array_equal(r, _EYE))


def _vec(v: Any) -> np.ndarray:
    return np.array([v.get(0), v.get(1), v.get(2)], dtype=float)


def _add_partial(cols: list[int], ws: list[np.ndarray], ci: int, w: np.ndarray) -> None:
    """Add ``w`` to coordinate ``ci``'s partial velocity (a coordinate may drive several axes)."""
    if ci in cols:
        ws[cols.index(ci)] = ws[cols.index(ci)] + w
    else:
        cols.append(ci)
        ws.append(w)


# ------------------------------------------------------------------------------- joints
@dataclass
class JointDefinition:
    """One joint as read from the model.

    Attributes
    ----------
    name, kind
        Joint name and OpenSim class.
    parent_body, child_body
        Base bodies of the parent and child frames (``ground`` for the ground).
    parent_offset, child_offset
        ``(R, p)``: the joint's parent frame in the parent body, its child frame in the child
        body.
    coordinates
        The joint's coordinates (indices into :attr:`BatchKinematics.coordinate_names`).
    rotations
        ``(axis in F after the previous rotations, coordinate index or -1, function)`` in
        sequence (body-fixed).
    translations
        ``(axis in F, coordinate index or -1, function)``.
    """

    name: str
    kind: str
    parent_body: str
    child_body: str
    parent_offset: tuple[np.ndarray, np.ndarray]
    child_offset: tuple[np.ndarray, np.ndarray]
    coordinates: list[int]
    rotations: list[tuple[np.ndarray, int, _Function]] = field(default_factory=list)
    translations: list[tuple[np.ndarray, int, _Function]] = field(default_factory=list)

    def rotation(self, q: np.ndarray, partials: bool | Collection[int] = False,
                 start: np.ndarray | None = None):
        """``R_FM`` (T, 3, 3) for coordinate array ``q`` (T, n); with ``partials`` also the
        angular velocity in F per unit rate of the joint's coordinates: ``(indices, W)`` with
        W (T, 3, m), column k for coordinate ``indices[k]``. ``partials`` may name the
        coordinate indices wanted (the others are skipped).

        ``start`` (T, 3, 3) or (3, 3), e.g. ``R_GF``: the product ``start @ R_FM`` is returned
        instead, and W is expressed in start's frame (``start @ W``), both as (T, 3, 3) and
        (T, 3, m) views of frame-last arrays. Each rotation about a unit axis then only mixes two
        columns of the running product, which costs a fraction of building ``R_FM`` and
        multiplying the (T, 3, 3) stacks afterwards.
        """
        if start is not None:
            return self._rotation_on(q, partials, start)
        T = q.shape[0]
        r = None
        cols: list[int] = []
        ws: list[np.ndarray] = []
        on = partials is not None and partials is not False
        wanted = None if isinstance(partials, bool) else partials
        for axis, ci, fn, unit in self._active():
            x = q[:, ci] if ci >= 0 else np.zeros(T)
            if on and ci >= 0 and (wanted is None or ci in wanted):
                w = (r[:, :, unit] if unit >= 0 else r @ axis) if r is not None else np.broadcast_to(axis, (T, 3))
                _add_partial(cols, ws, ci, w * fn.derivative(x)[:, None])
            ang = fn.value(x)
            if r is None:
                r = _unit_rotation(unit, ang) if unit >= 0 else axis_rotation(axis, ang)
            elif unit >= 0:  # right-multiply by an elementary rotation: two columns mix
                a, b = (unit + 1) % 3, (unit + 2) % 3
                c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
                ra, rb = r[:, :, a].copy(), r[:, :, b]
                r[:, :, a] = c * ra + s * rb
                r[:, :, b] = c * rb - s * ra
            else:
                r = r @ axis_rotation(axis, ang)
        if r is None:
            r = np.broadcast_to(_EYE, (T, 3, 3)).copy()
        if not on:
            return r
        return r, (cols, np.stack(ws, axis=2) if ws else np.zeros((T, 3, 0)))

    def _rotation_on(self, q: np.ndarray, partials: bool | Collection[int], start: np.ndarray):
        """:meth:`rotation` with ``start``, computed frame-last: the running product is (3, 3, T),
        so a column is three contiguous rows of T values (the strided columns of a (T, 3, 3)
        stack cost ~10x more per element to mix)."""
        T = q.shape[0]
        st = np.asarray(start)
        if st.ndim == 2:
            r = np.repeat(st[:, :, None], T, axis=2)
        else:  # always a copy: the columns are mixed in place
            r = np.array(np.broadcast_to(st, (T, 3, 3)).transpose(1, 2, 0), order="C")
        cols: list[int] = []
        ws: list[np.ndarray] = []
        on = partials is not None and partials is not False
        wanted = None if isinstance(partials, bool) else partials
        for axis, ci, fn, unit in self._active():
            x = q[:, ci] if ci >= 0 else np.zeros(T)
            if on and ci >= 0 and (wanted is None or ci in wanted):
                w = r[:, unit] if unit >= 0 else np.einsum("ijn,j->in", r, axis)
                _add_partial(cols, ws, ci, w * fn.derivative(x))
            ang = fn.value(x)
            c, s = np.cos(ang), np.sin(ang)
            if unit >= 0:  # right-multiply by an elementary rotation: two columns mix
                a, b = (unit + 1) % 3, (unit + 2) % 3
                ra, rb = r[:, a].copy(), r[:, b]
                r[:, a] = c * ra + s * rb
                r[:, b] = c * rb - s * ra
            else:  # Rodrigues: r (I + s K + (1 - c) K^2), K the axis's constant cross matrix
                k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
                rk = np.einsum("ijn,jk->ikn", r, k)
                r = r + s * rk + (1.0 - c) * np.einsum("ijn,jk->ikn", rk, k)
        out = r.transpose(2, 0, 1)
        if not on:
            return out
        w_all = np.stack(ws, axis=1) if ws else np.zeros((3, 0, T))
        return out, (cols, w_all.transpose(2, 0, 1))

    def _active(self) -> list[tuple[np.ndarray, int, _Function, int]]:
        """Rotations that can be non-zero, with the index of a unit axis (or -1)."""
        if getattr(self, "_active_cache", None) is None:
            out = []
            for axis, ci, fn in self.rotations:
                if fn.constant and fn.value(np.zeros(1))[0] == 0.0:
                    continue
                unit = next((k for k in range(3) if np.array_equal(axis, _AXES[k])), -1)
                out.append((axis, ci, fn, unit))
            self._active_cache = out
        return self._active_cache

    def translation(self, q: np.ndarray) -> np.ndarray:
        """``p_FM`` (T, 3): the child frame's origin in F."""
        p = np.zeros((q.shape[0], 3))
        for axis, ci, fn in self.translations:
            x = q[:, ci] if ci >= 0 else np.zeros(q.shape[0])
            v = fn.value(x)
            p += v[:, None] * axis
        return p


_AXES = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
_IDENTITY = _linear(1.0, 0.0)


def _read_joint(model: Any, joint: Any, index: dict[str, int], ranges: dict[str, tuple[float, float]]
                ) -> JointDefinition:
    osim = opensim()
    kind = joint.getConcreteClassName()
    name = joint.getName()
    coords = [joint.get_coordinates(k).getName() for k in range(joint.numCoordinates())]
    ci = [index[c] for c in coords]
    jd = JointDefinition(name=name, kind=kind, parent_body=joint.getParentFrame().findBaseFrame().getName(),
                         child_body=joint.getChildFrame().findBaseFrame().getName(),
                         parent_offset=_transform_of(joint.getParentFrame()),
                         child_offset=_transform_of(joint.getChildFrame()), coordinates=ci)
    x, y, z = _AXES
    if kind == "WeldJoint":
        pass
    elif kind == "PinJoint":
        jd.rotations = [(z, ci[0], _IDENTITY)]
    elif kind == "SliderJoint":
        jd.translations = [(x, ci[0], _IDENTITY)]
    elif kind == "UniversalJoint":
        jd.rotations = [(x, ci[0], _IDENTITY), (y, ci[1], _IDENTITY)]
    elif kind in ("GimbalJoint", "BallJoint"):
        jd.rotations = [(a, c, _IDENTITY) for a, c in zip(_AXES, ci)]
    elif kind == "FreeJoint":
        jd.rotations = [(a, c, _IDENTITY) for a, c in zip(_AXES, ci[:3])]
        jd.translations = [(a, c, _IDENTITY) for a, c in zip(_AXES, ci[3:])]
    elif kind == "CustomJoint":
        st = osim.CustomJoint.safeDownCast(joint).getSpatialTransform()
        for k in range(6):
            ta = st.getTransformAxis(k)
            names = ta.getCoordinateNamesInArray()
            if names.getSize() > 1:
                raise ValidationError("a joint axis driven by several coordinates is not supported",
                                      column=name, expected="0 or 1 coordinate per transform axis",
                                      actual=[names.get(n) for n in range(names.getSize())])
            axis = _vec(ta.getAxis())
            norm = np.linalg.norm(axis)
            if not norm > 0:
                raise ValidationError("a joint axis has zero length", column=name,
                                      expected="a non-zero axis", actual=axis.tolist())
            axis = axis / norm
            cname = names.get(0) if names.getSize() else None
            if cname is None:
                c_idx = -1
                fn = _read_function(ta.getFunction(), (0.0, 0.0), name) if ta.hasFunction() else _constant(0.0)
            else:
                c_idx = index[cname]
                fn = _read_function(ta.getFunction(), ranges[cname], f"{name}/{cname}") \
                    if ta.hasFunction() else _IDENTITY
            (jd.rotations if k < 3 else jd.translations).append((axis, c_idx, fn))
    else:
        raise ValidationError("joint type not supported by batched kinematics", column=name,
                              expected="Weld, Pin, Slider, Universal, Gimbal, Ball, Free or CustomJoint",
                              actual=kind)
    return jd


@dataclass
class Coupler:
    """A CoordinateCouplerConstraint: ``q[dependent] = scale * f(q[independent])``."""

    name: str
    dependent: int
    independent: int
    function: _Function
    scale: float


def coordinate_couplers(model: Any) -> list[tuple[str, str, str, Any, float]]:
    """(name, dependent, independent, OpenSim function, scale) of every enforced single-input
    CoordinateCouplerConstraint of ``model``; a coupler with several inputs is a ValidationError."""
    osim = opensim()
    out = []
    cs = model.getConstraintSet()
    for i in range(cs.getSize()):
        c = osim.CoordinateCouplerConstraint.safeDownCast(cs.get(i))
        if c is None or not c.get_isEnforced():
            continue
        ind = c.getIndependentCoordinateNames()
        if ind.getSize() != 1:
            raise ValidationError("coordinate couplers with several inputs are not supported",
                                  column=c.getName(), expected=1, actual=ind.getSize())
        scale = float(c.getPropertyByName("scale_factor").toString())
        out.append((c.getName(), c.getDependentCoordinateName(), ind.get(0), c.getFunction(), scale))
    return out


class BatchKinematics:
    """Forward kinematics of an OpenSim model for (T, n_coords) coordinate arrays at once.

    Build it once with :meth:`from_model`; it keeps no OpenSim state per frame. Coordinates are
    in the model's CoordinateSet order (:attr:`coordinate_names`) and in the model's internal
    units: **radians** for rotational and **metres** for translational coordinates.

    Examples
    --------
    >>> kin = BatchKinematics.from_model("model.osim")                       # doctest: +SKIP
    >>> q = np.tile(kin.default_values, (100, 1))                           # doctest: +SKIP
    >>> R, p = kin.body_transforms(q)["tibia_r"]                            # (100, 3, 3), (100, 3)
    >>> heel = kin.station_positions(q, [("calcn_r", (0.0, 0.0, 0.0))])   # (100, 1, 3)
    """

    def __init__(self, model: Any, joints: list[JointDefinition], coordinate_names: list[str],
                 couplers: list[Coupler], info: dict[str, np.ndarray]) -> None:
        self._model = model  # keeps tabulated functions' OpenSim objects alive
        self.joints = joints
        self.coordinate_names = list(coordinate_names)
        self.couplers = couplers
        self.body_names = [j.child_body for j in joints]
        self.default_values = info["default"]
        self.range_min = info["min"]
        self.range_max = info["max"]
        self.rotational = info["rotational"]
        self.clamped = info["clamped"]
        self.locked = info["locked"]
        self._joint_of_body = {j.child_body: j for j in joints}

    # -------------------------------------------------------------------------------
    @classmethod
    def from_model(cls, model: Any) -> BatchKinematics:
        """Read the joints, coordinates and couplers of ``model`` (a path or ``opensim.Model``).

        Parameters
        ----------
        model
            ``.osim`` path or ``opensim.Model`` (not changed; ``finalizeConnections`` is called
            on a copy when it has no system yet).

        Returns
        -------
        BatchKinematics

        Raises
        ------
        ValidationError
            An unreadable file, a joint type or function this module cannot evaluate (the
            message names the joint), or a body moved by more than one joint (a closed loop).
        """
        osim = opensim()
        if isinstance(model, (str, Path)):
            if not Path(model).is_file():
                raise ValidationError("model file not found", path=model, expected="an .osim file",
                                      actual="missing")
            model = osim.Model(str(model))
        else:
            model = osim.Model(model)
        model.finalizeConnections()
        cset = model.getCoordinateSet()
        names = [cset.get(i).getName() for i in range(cset.getSize())]
        index = {n: i for i, n in enumerate(names)}
        ranges = {}
        info = {k: np.zeros(len(names)) for k in ("default", "min", "max")}
        info.update({k: np.zeros(len(names), bool) for k in ("rotational", "clamped", "locked")})
        for i, n in enumerate(names):
            c = cset.get(i)
            ranges[n] = (float(c.getRangeMin()), float(c.getRangeMax()))
            info["default"][i] = c.getDefaultValue()
            info["min"][i], info["max"][i] = ranges[n]
            info["rotational"][i] = c.getMotionType() == osim.Coordinate.Rotational
            info["clamped"][i] = c.getDefaultClamped()
            info["locked"][i] = c.getDefaultLocked()
        couplers = []
        for name, dep, ind, function, scale in coordinate_couplers(model):
            fn = _read_function(function, ranges[ind], name)
            couplers.append(Coupler(name, index[dep], index[ind], fn, scale))
            # a coupled coordinate's range is often +-1e5: tabulate its joint's functions over
            # the values the coupler gives it instead
            lo, hi = ranges[ind]
            image = scale * fn.value(np.linspace(lo, hi, 201))
            ranges[dep] = (float(np.min(image)), float(np.max(image)))
        for n, (lo, hi) in ranges.items():
            lim = 2 * np.pi if info["rotational"][index[n]] else 5.0
            ranges[n] = (max(lo, -lim), min(hi, lim))
        js = model.getJointSet()
        raw = [_read_joint(model, js.get(i), index, ranges) for i in range(js.getSize())]
        # topological order from ground
        by_child: dict[str, JointDefinition] = {}
        for j in raw:
            if j.child_body in by_child:
                raise ValidationError("a body is moved by two joints (closed loop)", column=j.name,
                                      expected="a tree", actual=f"{by_child[j.child_body].name}, {j.name}")
            by_child[j.child_body] = j
        order: list[JointDefinition] = []
        placed = {"ground"}
        pending = list(raw)
        while pending:
            ready = [j for j in pending if j.parent_body in placed]
            if not ready:
                raise ValidationError("joints do not connect to ground", column=pending[0].name,
                                      expected="every body on a chain to ground",
                                      actual=f"parent {pending[0].parent_body}")
            for j in ready:
                order.append(j)
                placed.add(j.child_body)
                pending.remove(j)
        return cls(model, order, names, couplers, info)

    # -------------------------------------------------------------------------------
    def _check(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != len(self.coordinate_names):
            raise ValidationError("coordinate array has the wrong shape", column="q",
                                  expected=f"(T, {len(self.coordinate_names)}) in coordinate_names order",
                                  actual=q.shape)
        return q

    def apply_couplers(self, q: Any) -> np.ndarray:
        """A copy of ``q`` with each coupled coordinate set from its independent coordinate."""
        q = self._check(q).copy()
        for c in self.couplers:
            q[:, c.dependent] = c.scale * c.function.value(q[:, c.independent])
        return q

    def joint_of(self, body: str) -> JointDefinition:
        """The joint whose child is ``body``."""
        if body not in self._joint_of_body:
            raise ValidationError("body not in the model", column=body, expected=f"one of {self.body_names}")
        return self._joint_of_body[body]

    def path_to_ground(self, body: str) -> list[JointDefinition]:
        """Joints from ``body`` up to ground (the body's own joint first)."""
        out = []
        while body != "ground":
            j = self.joint_of(body)
            out.append(j)
            body = j.parent_body
        return out

    def body_transforms(self, q: Any, bodies: Sequence[str] | None = None
                        ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Ground transforms of bodies for every frame.

        Parameters
        ----------
        q
            (T, n_coords) coordinates (rad, m) in :attr:`coordinate_names` order, or one (n,) set.
        bodies
            Bodies wanted (default all); their ancestors are computed as well.

        Returns
        -------
        dict
            body name -> ``(R, p)``: (T, 3, 3) body-to-ground rotations (columns = body axes in
            ground) and (T, 3) body origins in ground.
        """
        q = self._check(q)
        need = self._needed(bodies)
        T = q.shape[0]
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {
            "ground": (np.broadcast_to(_EYE, (T, 3, 3)), np.zeros((T, 3)))}
        for j in self.joints:
            if j.child_body not in need:
                continue
            r_gp, p_gp = out[j.parent_body]
            r_pf, p_pf = j.parent_offset
            r_bm, p_bm = j.child_offset
            r_gf = r_gp @ r_pf
            p_gf = p_gp + r_gp @ p_pf
            r_fm = j.rotation(q)
            p_fm = j.translation(q)
            r_gm = r_gf @ r_fm
            p_gm = p_gf + np.einsum("tij,tj->ti", r_gf, p_fm)
            r_gb = r_gm @ r_bm.T
            p_gb = p_gm - r_gb @ p_bm
            out[j.child_body] = (r_gb, p_gb)
        if bodies is not None:
            return {b: out[b] for b in bodies}
        return out

    def body_rotations(self, q: Any, bodies: Sequence[str], partials: bool | Collection[int] = False,
                       known: dict[str, np.ndarray] | None = None):
        """Rotations only (cheaper); with ``partials`` also, per body, the ground angular
        velocity per unit rate of each coordinate on its path (``partials`` a collection of
        coordinate indices: of those coordinates only). ``known``: body -> (T, 3, 3) rotations
        already computed for this ``q``, used as given (their partials are taken as zero: give
        only bodies that no coordinate named in ``partials`` moves).

        Returns
        -------
        dict
            body -> (T, 3, 3), or with ``partials`` body -> ``((T, 3, 3), {index: (T, 3)})``.
        """
        q = self._check(q)
        need = self._needed(bodies, stop=known)
        T = q.shape[0]
        if partials is None:
            partials = False
        rot: dict[str, np.ndarray] = {}
        part: dict[str, dict[int, np.ndarray]] = {"ground": {}}
        for j in self.joints:
            if j.child_body not in need:
                continue
            if known is not None and j.child_body in known:
                rot[j.child_body] = known[j.child_body]
                part[j.child_body] = {}
                continue
            if j.parent_body not in rot:
                r_gf = np.broadcast_to(j.parent_offset[0], (T, 3, 3))
            elif _is_identity(j.parent_offset[0]):  # most joint frames are not rotated
                r_gf = rot[j.parent_body]
            else:
                r_gf = _times_constant(rot[j.parent_body], j.parent_offset[0])
            # R_GM = R_GF R_FM and the partial velocities in ground, built on R_GF directly
            if partials is not False:
                r_gm, (cols, wg) = j.rotation(q, partials=partials, start=r_gf)
                p = dict(part[j.parent_body])
                for k, ci in enumerate(cols):
                    p[ci] = p[ci] + wg[:, :, k] if ci in p else wg[:, :, k]
                part[j.child_body] = p
            else:
                r_gm = j.rotation(q, start=r_gf)
            rot[j.child_body] = (r_gm if _is_identity(j.child_offset[0])
                                 else _times_constant(r_gm, j.child_offset[0].T))
        if partials is not False:
            return {b: (rot[b], part[b]) for b in bodies}
        return {b: rot[b] for b in bodies}

    def station_positions(self, q: Any, stations: Sequence[tuple[str, Sequence[float]]]) -> np.ndarray:
        """Ground positions of points fixed in bodies.

        Parameters
        ----------
        q
            (T, n_coords) coordinates (rad, m).
        stations
            ``[(body, (x, y, z) in the body frame, m), ...]``.

        Returns
        -------
        numpy.ndarray
            (T, k, 3) positions in ground (m).
        """
        q = self._check(q)
        bodies = list(dict.fromkeys(b for b, _ in stations))
        tr = self.body_transforms(q, bodies)
        out = np.empty((q.shape[0], len(stations), 3))
        for k, (b, p) in enumerate(stations):
            r, o = tr[b]
            out[:, k] = o + r @ np.asarray(p, dtype=float)
        return out

    def _needed(self, bodies: Sequence[str] | None, stop: Collection[str] | None = None) -> set[str]:
        """Bodies to compute for ``bodies``: their paths to ground, or up to a body in ``stop``."""
        if bodies is None:
            return set(self.body_names)
        need: set[str] = set()
        for b in bodies:
            for j in self.path_to_ground(b) if b != "ground" else []:
                need.add(j.child_body)
                if stop is not None and j.child_body in stop:
                    break
        return need
