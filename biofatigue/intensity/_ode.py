"""The three-compartment controller (3CC / 3CC-r) as ODEs, integrated with ``solve_ivp``.

Per joint, fractions of motor units active MA, resting MR, fatigued MF (sum 1)::

    dMA/dt = C(t) - F MA        dMR/dt = -C(t) + R_eff MF        dMF/dt = F MA - R_eff MF
    C(t) = LD (TL - MA)  if MA < TL and MR > TL - MA
         = LD MR         if MA < TL and MR <= TL - MA
         = LR (TL - MA)  if MA >= TL
    R_eff = r R while resting (TL <= rest threshold), else R

with MA = MF = 0, MR = 1 at t = 0. All joints are integrated as one vectorised system.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from biofatigue.errors import ValidationError

from ._params import LD, LR

__all__ = ["ThreeCCParameters", "ThreeCCResult", "simulate_3cc", "endurance_time_s",
           "analytic_endurance_time_s", "controller", "ODE_DEFAULTS", "OdeConfig"]


@dataclass(frozen=True)
class OdeConfig:
    """Integrator settings (defaults in one place)."""

    #: "LSODA" (stiff: LD = 10/s against F, R ~ 0.001-0.01/s; the reference) or "rk4": classical
    #: Runge-Kutta with fixed steps of one sample / ``rk4_substeps``, the load linear between
    #: samples (vectorised, ~100x faster; agrees with LSODA within 1e-4 in MF, tested)
    method: str = "LSODA"
    rtol: float = 1e-6
    atol: float = 1e-9
    #: the load is linear between samples; steps never exceed one sample so none is skipped
    max_step_samples: float = 1.0
    #: TL at or below this counts as rest (3CC-r)
    rest_threshold: float = 1e-6
    #: "rk4": steps per sample interval at least this, and at least so many that LD * h <= 0.5
    rk4_substeps: int = 1


ODE_DEFAULTS = OdeConfig()


@dataclass(frozen=True)
class ThreeCCParameters:
    """3CC parameters of one joint (or arrays, one entry per joint)."""

    fatigue_f: float | np.ndarray
    recovery_r: float | np.ndarray
    rest_r: float | np.ndarray = 1.0
    ld: float = LD
    lr: float = LR

    def __post_init__(self) -> None:
        for name in ("fatigue_f", "recovery_r", "rest_r", "ld", "lr"):
            v = np.asarray(getattr(self, name), dtype=float)
            if not np.all(v >= 0) or not np.all(np.isfinite(v)):
                raise ValidationError(f"3CC parameter {name} must be finite and non-negative",
                                      column=name, expected=">= 0", actual=v.tolist())


def controller(ma, mr, tl, ld: float = LD, lr: float = LR, xp=np):
    """The 3CC drive C(t) (numpy or torch, elementwise).

    Parameters
    ----------
    ma, mr, tl
        Active and resting fractions MA, MR and target load TL (arrays of one shape or broadcastable).
    ld, lr
        Controller gains LD and LR (1/s).
    xp
        The array module: ``numpy`` or ``torch``.

    Returns
    -------
    array
        The drive C, elementwise (1/s).
    """
    need = tl - ma
    below = xp.where(mr > need, ld * need, ld * mr)
    return xp.where(ma < tl, below, lr * need)


@dataclass(frozen=True)
class ThreeCCResult:
    """States at ``time_s``: arrays ``(T, J)``."""

    time_s: np.ndarray
    target_load: np.ndarray
    ma: np.ndarray
    mr: np.ndarray
    mf: np.ndarray

    @property
    def residual_capacity(self) -> np.ndarray:
        """RC = MA + MR = 1 - MF."""
        return 1.0 - self.mf


def simulate_3cc(time_s: Sequence[float], target_load, params: ThreeCCParameters, *,
                 config: OdeConfig = ODE_DEFAULTS) -> ThreeCCResult:
    """Integrate the 3CC(-r) for target loads sampled at ``time_s``.

    Parameters
    ----------
    time_s
        ``(T,)`` strictly increasing sample times (s).
    target_load
        ``(T,)`` or ``(T, J)`` target loads TL in [0, 1] (fraction of MVT); linear between samples.
    params
        Scalars or ``(J,)`` arrays.
    config
        Integrator settings.

    Returns
    -------
    ThreeCCResult
        MA, MR, MF at ``time_s``.
    """
    t = np.asarray(time_s, dtype=float)
    tl = np.asarray(target_load, dtype=float)
    squeeze = tl.ndim == 1
    tl = tl[:, None] if squeeze else tl
    if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
        raise ValidationError("time must be strictly increasing with >= 2 samples",
                              column="time", expected="t[i+1] > t[i]", actual=t[:5].tolist())
    if tl.shape[0] != len(t):
        raise ValidationError("target load and time lengths differ", expected=len(t),
                              actual=tl.shape[0])
    if np.any(tl < 0) or np.any(tl > 1) or not np.all(np.isfinite(tl)):
        raise ValidationError("target load must lie in [0, 1]", expected="0 <= TL <= 1",
                              actual=f"[{np.nanmin(tl):.3g}, {np.nanmax(tl):.3g}]")
    n_j = tl.shape[1]
    f = np.broadcast_to(np.asarray(params.fatigue_f, dtype=float), (n_j,))
    r = np.broadcast_to(np.asarray(params.recovery_r, dtype=float), (n_j,))
    rr = np.broadcast_to(np.asarray(params.rest_r, dtype=float), (n_j,))
    dt = float(np.min(np.diff(t)))

    def load(ti: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(t, ti, side="right") - 1, 0, len(t) - 2))
        w = (ti - t[k]) / (t[k + 1] - t[k])
        return tl[k] + w * (tl[k + 1] - tl[k])

    def rhs(ti: float, y: np.ndarray) -> np.ndarray:
        ma, mr, mf = y[:n_j], y[n_j:2 * n_j], y[2 * n_j:]
        tli = load(ti)
        c = controller(ma, mr, tli, params.ld, params.lr)
        r_eff = np.where(tli <= config.rest_threshold, rr * r, r)
        return np.concatenate([c - f * ma, -c + r_eff * mf, f * ma - r_eff * mf])

    y0 = np.concatenate([np.zeros(n_j), np.ones(n_j), np.zeros(n_j)])
    if config.method == "rk4":
        y = _rk4(t, tl, y0, f, r, rr, params, config)
        out = [y[:, :n_j], y[:, n_j:2 * n_j], y[:, 2 * n_j:]]
        if squeeze:
            out = [a[:, 0] for a in out]
            tl = tl[:, 0]
        return ThreeCCResult(t, tl, *out)
    sol = solve_ivp(rhs, (t[0], t[-1]), y0, method=config.method, t_eval=t, rtol=config.rtol,
                    atol=config.atol, max_step=config.max_step_samples * dt)
    if not sol.success:
        raise RuntimeError(f"3CC integration failed: {sol.message}")
    y = sol.y.T
    out = [y[:, :n_j], y[:, n_j:2 * n_j], y[:, 2 * n_j:]]
    if squeeze:
        out = [a[:, 0] for a in out]
        tl = tl[:, 0]
    return ThreeCCResult(t, tl, *out)


def _rk4(t: np.ndarray, tl: np.ndarray, y0: np.ndarray, f: np.ndarray, r: np.ndarray, rr: np.ndarray,
         params: ThreeCCParameters, config: OdeConfig) -> np.ndarray:
    """Fixed-step classical Runge-Kutta of the 3CC on the sample grid (load linear in between).

    The loads at every sub-step's start, middle and end, the recovery rate each implies and the
    step sizes are computed for all steps at once before the loop, so that the loop (sequential
    by nature) does only the arithmetic: on preallocated (3, J) arrays (the pools MA, MR, MF as
    rows), each operation written into its place (``out=``), the same operations in the same
    order as the textbook stages (so the same values to the bit).
    """
    n_j = tl.shape[1]
    ld, lr = params.ld, params.lr
    gain = max(float(np.max(ld)), float(np.max(lr)))
    dt_all = np.diff(t)
    n_sub_all = np.maximum(int(config.rk4_substeps), np.ceil(gain * dt_all / 0.5).astype(int))
    # flat list of sub-steps: the step k each belongs to and its fraction a within the step
    step = np.repeat(np.arange(len(dt_all)), n_sub_all)
    first = np.concatenate([[0], np.cumsum(n_sub_all)[:-1]])
    m = np.arange(len(step)) - first[step]
    n_sub = n_sub_all[step][:, None]
    a = m[:, None] / n_sub
    slope = (tl[1:] - tl[:-1])[step]
    l0 = tl[step] + a * slope
    lh = tl[step] + (a + 0.5 / n_sub) * slope
    l1 = tl[step] + (a + 1.0 / n_sub) * slope
    rest = config.rest_threshold
    # (F, R_eff) per stage: times the (MA, MF) rows of the state, F MA and R_eff MF in one operation
    f_all = np.broadcast_to(f, l0.shape)
    fr0, frh, fr1 = (np.stack([f_all, np.where(x <= rest, rr * r, r)], axis=1) for x in (l0, lh, l1))
    h_all = (dt_all / n_sub_all)[step]
    # the step sizes (h, h / 2, h / 6), the gains and the 2 of the RK4 sum as arrays of the state's
    # shape: numpy multiplies two arrays faster than an array by a Python number (same values)
    shape = (len(step), 3, n_j)
    h_full, hh_full, h6_full = (np.broadcast_to(v[:, None, None], shape) for v in (h_all, 0.5 * h_all, h_all / 6.0))
    two = np.full((3, n_j), 2.0)
    ld_j, lr_j = (np.array(np.broadcast_to(np.asarray(g, dtype=float), (n_j,))) for g in (ld, lr))
    ends = np.zeros(len(step), dtype=bool)
    ends[np.cumsum(n_sub_all) - 1] = True   # the sub-steps that end a sample interval
    ends = ends.tolist()

    out = np.empty((len(t), 3 * n_j))
    out[0] = y0
    y = y0.reshape(3, n_j).copy()
    yt = np.empty_like(y)                   # a stage's state
    tmp, acc = np.empty_like(y), np.empty_like(y)
    ks = [np.empty((3, n_j)) for _ in range(4)]
    need, low, c = np.empty(n_j), np.empty(n_j), np.empty(n_j)
    below = np.empty(n_j, dtype=bool)
    fa_rf = np.empty((2, n_j))
    fa, rf = fa_rf
    rows = {id(y): (y[0], y[1], y[0::2]), id(yt): (yt[0], yt[1], yt[0::2])}
    k_rows = [tuple(k) for k in ks]
    subtract, multiply, add, less, minimum, copyto = np.subtract, np.multiply, np.add, np.less, np.minimum, np.copyto

    def rhs(state, tli, fr, j):
        ma, mr, ma_mf = rows[id(state)]
        k_ma, k_mr, k_mf = k_rows[j]
        # controller(): LD min(TL - MA, MR) while MA < TL, else LR (TL - MA)
        subtract(tli, ma, out=need)
        less(ma, tli, out=below)
        minimum(need, mr, out=low)
        multiply(ld_j, low, out=low)
        multiply(lr_j, need, out=c)
        copyto(c, low, where=below)
        multiply(fr, ma_mf, out=fa_rf)      # F MA, R_eff MF
        subtract(c, fa, out=k_ma)
        subtract(rf, c, out=k_mr)
        subtract(fa, rf, out=k_mf)

    k1, k2, k3, k4 = ks
    k_out = 1
    for i in range(len(step)):
        hh = hh_full[i]
        rhs(y, l0[i], fr0[i], 0)
        multiply(k1, hh, out=tmp)
        add(y, tmp, out=yt)
        rhs(yt, lh[i], frh[i], 1)
        multiply(k2, hh, out=tmp)
        add(y, tmp, out=yt)
        rhs(yt, lh[i], frh[i], 2)
        multiply(k3, h_full[i], out=tmp)
        add(y, tmp, out=yt)
        rhs(yt, l1[i], fr1[i], 3)
        # y + h / 6 (k1 + 2 k2 + 2 k3 + k4), summed left to right
        multiply(k2, two, out=tmp)
        add(k1, tmp, out=acc)
        multiply(k3, two, out=tmp)
        add(acc, tmp, out=acc)
        add(acc, k4, out=acc)
        multiply(acc, h6_full[i], out=acc)
        add(y, acc, out=y)
        if ends[i]:
            out[k_out] = y.ravel()
            k_out += 1
    return out


def analytic_endurance_time_s(tl: float, fatigue_f: float, recovery_r: float) -> float:
    """Sustained-load endurance time ET = -ln(1 - R (1 - TL) / (F TL)) / R; inf if never.

    Parameters
    ----------
    tl
        Sustained target load TL (fraction of MVT), > 0.
    fatigue_f
        Fatigue rate F (1/s).
    recovery_r
        Recovery rate R (1/s).

    Returns
    -------
    float
        Endurance time ET (s); inf when ``R (1 - TL) / (F TL) >= 1``.
    """
    x = recovery_r * (1.0 - tl) / (fatigue_f * tl)
    return float("inf") if x >= 1.0 else float(-np.log(1.0 - x) / recovery_r)


def endurance_time_s(result: ThreeCCResult, rel_tol: float = 1e-3) -> float:
    """First time MA can no longer meet a sustained TL: the resting pool is exhausted
    (MR <= rel_tol TL), from which moment C = LD MR < F MA and MA falls below TL; inf when it
    never happens within the simulation (first joint if several).

    Parameters
    ----------
    result
        A :func:`simulate_3cc` result under a sustained load.
    rel_tol
        MR at or below ``rel_tol`` times TL counts as exhausted.

    Returns
    -------
    float
        Time (s) of the first sample where MR is exhausted (with TL > 0); inf if none.
    """
    mr = np.atleast_2d(result.mr.T).T[:, 0]
    tl = np.atleast_2d(np.asarray(result.target_load).T).T[:, 0]
    failed = np.flatnonzero((mr <= rel_tol * tl) & (tl > 0))
    return float("inf") if not len(failed) else float(result.time_s[failed[0]])
