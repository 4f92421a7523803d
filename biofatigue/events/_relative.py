"""Gait events from the feet's positions relative to the pelvis (Zeni et al. 2008).

For motions whose root does not travel: inverse kinematics from IMUs cannot observe the pelvis
translations, so an OpenSense IK result walks on the spot, like a subject on a treadmill. The
speed criterion of :class:`biofatigue.events.KinematicEventDetector` needs a foot that stands
still on the ground; here the stance foot slides backwards under the pelvis instead. Zeni,
Richards and Higginson (2008, Gait & Posture 27:710-714, "Two simple methods for determining
gait events during treadmill and overground walking using kinematic data") place:

- IC at the heel's most anterior position relative to the pelvis along the walking direction,
- FO at the toe's most posterior position,

which holds on a treadmill and overground alike. The walking direction is the pelvis's anterior
axis in the horizontal plane, low-passed (``heading_lowpass_hz``), so that a turn turns it and
the pelvis's axial rotation within a stride does not.
Each IC is a maximum of the heel's forward position with at least ``min_prominence_frac`` of its
fore-aft range as prominence and at least ``min_stride_s`` from the previous one; the FO of a
stride is the lowest of the toe's forward-position minima of such prominence between its two
ICs. Event positions are refined
between samples by a parabola through the extremum and its neighbours.

A motion whose pelvis does not travel (:func:`root_at_rest`) has no stride length:
``stride_lengths`` is NaN then, and DUO-GAIT's outlier rules leave the length out
(:data:`ON_THE_SPOT_OUTLIERS`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from biofatigue.core import signal as sig
from biofatigue.core.strides import OutlierConfig, flag_outliers
from biofatigue.errors import ValidationError, require_positive
from biofatigue.events._kinematic import _to_z_up, motion_rate_hz
from biofatigue.events._strides import stride_table
from biofatigue.events.base import FEET, BaseEventDetector
from biofatigue.model import frame_kinematics

#: A root whose horizontal path moves slower than this on average (m/s, net of sway: the path
#: low-passed at 0.5 Hz) does not travel: IMU IK (no translations) or a treadmill.
ROOT_AT_REST_M_S = 0.1


def root_at_rest(time_s: np.ndarray, root_xy_m: np.ndarray) -> bool:
    """Whether a motion's root does not travel: the mean horizontal speed of its path, sway
    (the stride's oscillation) low-passed away, below :data:`ROOT_AT_REST_M_S`.

    Parameters
    ----------
    time_s
        (T,) times.
    root_xy_m
        (T, 2) the root's horizontal position (any two horizontal axes).
    """
    t = np.asarray(time_s, dtype=float)
    xy = np.asarray(root_xy_m, dtype=float)
    if len(t) < 3 or t[-1] <= t[0]:
        return True
    rate = float(1.0 / np.median(np.diff(t)))
    path = sig.lowpass_if_possible(xy, rate, 0.5)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    return length / float(t[-1] - t[0]) < ROOT_AT_REST_M_S


#: DUO-GAIT's outlier rules without the stride length (NaN for a walk on the spot)
ON_THE_SPOT_OUTLIERS = dataclasses.replace(
    OutlierConfig(), nan_parameters=tuple(p for p in OutlierConfig().nan_parameters if p != "stride_lengths"))


@dataclass(frozen=True)
class RelativeEventConfig:
    """Settings of :class:`RelativeEventDetector`.

    Attributes
    ----------
    position_lowpass_hz
        Zero-phase low-pass (2nd-order Butterworth) of the relative positions before the
        extrema are found; None: raw positions.
    heading_lowpass_hz
        Low-pass of the walking direction (the pelvis's anterior axis).
    min_prominence_frac
        An IC maximum (an FO minimum) stands out by at least this fraction of the heel's
        (toe's) fore-aft range (5th to 95th percentile), and an IC by at least half of
        ``min_heel_span_m``.
    min_heel_span_m
        A walk moves the heel at least this far fore and aft under the pelvis (5th to 95th
        percentile; a stride is 0.5-0.7 m of it at any walking speed): less is standing.
    min_stride_s
        Two ICs of one foot are at least this far apart.
    turning_threshold_rad
        Heading change per stride above which it is a turning step.
    max_stride_time_s
        Longer IC-to-IC intervals are pauses, not strides.
    min_recording_s
        Shorter motions are refused.
    heel_frame, toe_frame, pelvis_frame
        Model frames of the foot points and of the pelvis (``{side}`` is replaced by r / l).
    up_axis
        Index of the vertical axis in the input positions (OpenSim ground: 1, y up).
    """

    position_lowpass_hz: float | None = 6.0
    heading_lowpass_hz: float = 1.0
    min_prominence_frac: float = 0.3
    min_heel_span_m: float = 0.15
    min_stride_s: float = 0.5
    turning_threshold_rad: float = 0.2
    max_stride_time_s: float = 4.0
    min_recording_s: float = 1.5
    heel_frame: str = "calcn_{side}"
    toe_frame: str = "toes_{side}"
    pelvis_frame: str = "pelvis"
    up_axis: int = 1

    def __post_init__(self) -> None:
        require_positive(self, "heading_lowpass_hz", "min_stride_s", "max_stride_time_s", "min_heel_span_m",
                         optional=("position_lowpass_hz",))
        if not 0.0 < self.min_prominence_frac < 1.0:
            raise ValidationError("RelativeEventConfig: min_prominence_frac must lie in (0, 1)",
                                  column="min_prominence_frac", expected="0 < f < 1",
                                  actual=self.min_prominence_frac)


def walking_direction(pelvis_forward: np.ndarray, rate_hz: float, lowpass_hz: float) -> np.ndarray:
    """(T,) unwrapped heading (rad) of the walking direction: the pelvis's anterior axis in the
    horizontal plane (z-up), low-passed (its axial rotation within the stride averages out).

    Parameters
    ----------
    pelvis_forward
        (T, 3) the pelvis frame's anterior (x) axis in ground, z up.
    rate_hz
        Sampling rate.
    lowpass_hz
        Zero-phase low-pass of the heading's unit vector.

    Returns
    -------
    ndarray
        (T,) heading about the vertical, radians, unwrapped.
    """
    u = np.asarray(pelvis_forward, dtype=float)[:, :2]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
    u = sig.lowpass_if_possible(u, rate_hz, lowpass_hz)
    return np.unwrap(np.arctan2(u[:, 1], u[:, 0]))


class RelativeEventDetector(BaseEventDetector):
    """IC, FO and strides of one foot from its heel and toe relative to the pelvis (module doc).

    ``run(time_s, heel_m, toe_m, pelvis_m, heading_rad, foot)``; results as in
    :class:`BaseEventDetector`. ``trajectory_``: the heel's position and the walking heading.
    """

    def __init__(self, config: RelativeEventConfig | None = None) -> None:
        self.config = config or RelativeEventConfig()

    def run(self, time_s: np.ndarray, heel_m: np.ndarray, toe_m: np.ndarray, pelvis_m: np.ndarray,
            heading_rad: np.ndarray, foot: str = "left", *, path: str | None = None) -> RelativeEventDetector:
        """Detect the events of one foot.

        Parameters
        ----------
        time_s
            (T,) strictly increasing times.
        heel_m, toe_m, pelvis_m
            (T, 3) positions in ground (vertical axis ``config.up_axis``).
        heading_rad
            (T,) walking direction about the vertical (:func:`walking_direction`), radians.
        foot
            ``"left"`` or ``"right"``.
        path
            Source file for error messages.
        """
        cfg = self.config
        if foot not in FEET:
            raise ValidationError("unknown foot", path=path, expected=FEET, actual=foot)
        time_s = np.asarray(time_s, dtype=float)
        n = len(time_s)
        heel, toe, pelvis = (_to_z_up(np.asarray(p, dtype=float), cfg.up_axis) for p in (heel_m, toe_m, pelvis_m))
        if any(p.shape != (n, 3) for p in (heel, toe, pelvis)) or np.shape(heading_rad) != (n,):
            raise ValidationError("foot, pelvis and heading arrays do not match the time samples", path=path,
                                  expected=f"({n}, 3) and ({n},)",
                                  actual=f"{heel.shape}, {toe.shape}, {pelvis.shape}, {np.shape(heading_rad)}")
        rate = motion_rate_hz(time_s, cfg.min_recording_s, path)
        heading = np.asarray(heading_rad, dtype=float)
        fwd = np.c_[np.cos(heading), np.sin(heading)]
        x_heel = np.sum((heel[:, :2] - pelvis[:, :2]) * fwd, axis=1)
        x_toe = np.sum((toe[:, :2] - pelvis[:, :2]) * fwd, axis=1)
        if cfg.position_lowpass_hz:
            x_heel = sig.lowpass_if_possible(x_heel, rate, cfg.position_lowpass_hz)
            x_toe = sig.lowpass_if_possible(x_toe, rate, cfg.position_lowpass_hz)
        span = float(np.percentile(x_heel, 95) - np.percentile(x_heel, 5))
        if span < cfg.min_heel_span_m:
            # standing, swaying: not walking
            raise ValidationError("no strides found: the feet do not move fore and aft under the pelvis",
                                  path=path, expected=f"walking (the heel's fore-aft range >= {cfg.min_heel_span_m:g} m)",
                                  actual=f"{span:.3f} m")
        peaks, _ = find_peaks(x_heel, prominence=max(cfg.min_prominence_frac * span, 0.5 * cfg.min_heel_span_m),
                              distance=max(1, int(round(cfg.min_stride_s * rate))))
        if len(peaks) < 2:
            raise ValidationError("no strides found: fewer than two initial contacts", path=path,
                                  expected=">= 2 ICs (heel maxima ahead of the pelvis)", actual=len(peaks))
        ic = np.array([sig.refined_extremum(x_heel, int(k), int(k) + 1, "max") for k in peaks])
        toe_span = float(np.percentile(x_toe, 95) - np.percentile(x_toe, 5))
        minima, _ = find_peaks(-x_toe, prominence=cfg.min_prominence_frac * max(toe_span, 1e-9))
        fo = []
        for a, b in zip(peaks[:-1], peaks[1:]):
            inside = minima[(minima > a) & (minima < b)]
            if len(inside):  # the stride's push-off: the toe's backmost point in it
                k = int(inside[np.argmin(x_toe[inside])])
                fo.append(sig.refined_extremum(x_toe, k, k + 1, "min"))
        fo = np.array(fo)
        ic_s, ic_t = sig.samples_and_times(ic, time_s)
        fo_s, fo_t = sig.samples_and_times(fo, time_s)
        contact = np.zeros(n, dtype=bool)
        for a in ic_s:
            later = fo_s[fo_s > a]
            if len(later):
                contact[a:int(later[0])] = True
        self.foot_ = foot
        self.sampling_rate_hz_ = rate
        self.time_s_ = time_s
        self.ic_samples_ = ic_s
        self.fo_samples_ = fo_s
        self.contact_ = contact
        tracked = np.c_[heel[:, :2], np.minimum(heel[:, 2], toe[:, 2])]
        self.trajectory_ = pd.DataFrame({"time_s": time_s, "pos_x_m": tracked[:, 0], "pos_y_m": tracked[:, 1],
                                         "pos_z_m": tracked[:, 2], "heading_rad": heading})
        strides = stride_table(foot, time_s, ic_s, fo_s, tracked, heading, contact, cfg.turning_threshold_rad,
                               cfg.max_stride_time_s, event_times_s=(ic_t, fo_t))
        if len(strides) == 0:
            raise ValidationError("no strides found: no IC-FO-IC sequence", path=path, expected=">= 1 stride",
                                  actual=0)
        if root_at_rest(time_s, pelvis[:, :2]):
            # walking on the spot: no travel to measure, and DUO-GAIT's rules flagged every
            # stride for its (near zero) length; they are applied again without the length
            strides["stride_lengths"] = np.nan
            strides = flag_outliers(strides, ON_THE_SPOT_OUTLIERS)
        self.strides_ = strides
        return self


def detect_strides_relative(model, coordinates_rad: pd.DataFrame, config: RelativeEventConfig | None = None, *,
                            path: str | None = None) -> pd.DataFrame:
    """Stride table of both feet of a motion from the feet relative to the pelvis (module doc).

    Parameters
    ----------
    model
        The ``opensim.Model`` of the motion.
    coordinates_rad
        The motion: index time (s), model coordinate columns in radians / m.
    config
        Detector settings; None: the defaults.
    path
        The motion's file, for messages.

    Returns
    -------
    DataFrame
        The stride tables of the left and then the right foot, concatenated (new row index).
    """
    cfg = config or RelativeEventConfig()
    names = {f: (cfg.heel_frame.format(side=f[0]), cfg.toe_frame.format(side=f[0])) for f in FEET}
    frames = [cfg.pelvis_frame] + [x for f in FEET for x in names[f]]
    fk = frame_kinematics(model, coordinates_rad, frames, velocities=False, accelerations=False)
    time_s = fk[cfg.pelvis_frame].time_s
    rate = motion_rate_hz(time_s, cfg.min_recording_s, path)
    heels = [_to_z_up(fk[names[f][0]].position_m, cfg.up_axis) for f in FEET]
    toes = [_to_z_up(fk[names[f][1]].position_m, cfg.up_axis) for f in FEET]
    heading = walking_direction(_to_z_up(fk[cfg.pelvis_frame].rotation[:, :, 0], cfg.up_axis), rate,
                                cfg.heading_lowpass_hz)
    z_up = dataclasses.replace(cfg, up_axis=2)  # the positions below are z-up already
    pelvis = _to_z_up(fk[cfg.pelvis_frame].position_m, cfg.up_axis)
    tables = [RelativeEventDetector(z_up).run(time_s, heel, toe, pelvis, heading, foot, path=path).strides_
              for foot, heel, toe in zip(FEET, heels, toes)]
    return pd.concat(tables, ignore_index=True)
