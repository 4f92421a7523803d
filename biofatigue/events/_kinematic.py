"""Gait events from kinematics alone: heel (calcaneus) and toe positions by forward kinematics.

For motions without IMU data (synthesized walking, IK results). Two steps:

1. *Speed criterion* (finds each stance): a foot point is still while its horizontal speed is
   below a fraction of its own 95th-percentile speed in the trial (``speed_tolerance_frac``)
   and it is in the lower part of its height range (``height_gate_frac``, heights relative to a
   low percentile of the trial, so any ground offset of the model cancels); the foot is still
   when the heel or the toe is; short still phases and short gaps are removed. Coarse IC = start
   of a still phase (the heel, or the toe for a forefoot landing, slowing through the limit),
   coarse FO = its end (the last point speeding up through the limit, refined back to a lower
   limit, see ``fo_refine_frac``). This holds for any motion, also one shown on a model of
   another size than the body that made it, but its events are not contact events: a heel that
   slows in late swing stops early, a toe that speeds up only after the ball has left the ground
   goes late (on the generator's true walks stance came out 4-5 samples long, IC up to 9
   samples off either way).
2. *Contact height* (``contact_height_m``, default 0.005, the generator's truth: the foot is on
   the ground while its lowest point, the lower of the heel and toe points, is within 5 mm of
   the ground): each coarse IC and FO is moved to where the foot's lowest point (low-passed like
   the speeds) crosses ``contact_height_m`` above the level of *that end* of *that stance*: a
   low percentile (``contact_level_percentile``, robust to noise) of the lowest point's height
   over the first (IC) or last (FO) ``contact_level_s`` of the still phase's samples near the
   ground (within two contact heights of the still phase's median height, so that an approach
   or a lift-off inside a coarse still phase does not count). IC = the first fall through that
   height after the foot was last in the air (more than two contact heights above the level)
   before that part, searched back to the previous still phase; FO = the last rise through it
   before the foot is next in the air, searched up to the next still phase; an end without
   such a crossing keeps its coarse event. A level per stance end, not per trial: on a model of
   another size the lowest point does not stay level through a stance (it drifts by up to
   6 mm; one level per trial gave stance ratios of 0.27-0.77 on the demo preset's walks shown
   on 155-200 cm models), and a foot rocking from heel to toe there lifts it by a few mm
   mid-contact, which the airborne limit ignores; a swing skimming the ground is never a
   stance because the speed criterion has it moving. ``contact_height_m=None``: the speed
   criterion's events.

   Measured on the demo preset's 16 true walks (8 subjects): with their own models IC and FO
   median |error| 0 samples, stance time 0.5 samples (-0.35 bias), stride time 0.3 samples,
   stride length 0.1 cm (speed criterion alone: stance 4.4, stride time 3.3 samples); the same
   walks on models 15 % shorter / taller than their subjects: stance 1.2 / 2.2 samples (the
   taller model's stances short), stride time 0.3 / 0.4 samples, stance ratios 0.37-0.77. On a
   rigid foot whose contact is exact, the definition places IC 2-3 samples early and FO 4-5
   late (the heel comes within 5 mm before it touches, the toe takes a few samples to rise
   5 mm), and within 2 samples of that with 2 mm of position noise and a 5 mm drift of the
   level over each stance.

Event positions are interpolated between samples: the stride table's times use them, its sample
columns the nearest samples.

Stride length is the heel point's (calcaneus origin) horizontal travel; clearance is the height of
the foot's lowest point (the lower of the heel and toe points) above its stance level, as the
generator's truth measures it (the highest point of the swing: the toes in early swing, not the
heel, which rises higher); turns come from the heading of the heel-to-toe vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from biofatigue.errors import ValidationError, require_positive
from biofatigue.core import signal as sig
from biofatigue.events._strides import stride_table
from biofatigue.events.base import FEET, BaseEventDetector
from biofatigue.model import frame_kinematics

#: within this many contact heights of a stance's level the foot is near the ground (above it,
#: in the air)
_NEAR_GROUND = 2.0


@dataclass(frozen=True)
class KinematicEventConfig:
    """Settings of :class:`KinematicEventDetector`.

    Attributes
    ----------
    ground_percentile
        Percentile of a point's height taken as its ground level in the trial.
    height_gate_frac
        A point can only be on the ground below this fraction of its height range above the
        ground level (excludes slow points high in the air).
    speed_tolerance_frac
        A point is on the ground while its horizontal speed is below this fraction of its
        95th-percentile speed in the trial.
    speed_lowpass_hz
        Zero-phase low-pass (2nd-order Butterworth) of the positions before the speeds are
        taken (IK noise is amplified by differentiation); None: raw positions. Heights, stride
        lengths and clearances use the unfiltered positions.
    fo_refine_frac, fo_noise_factor, fo_refine_window_s
        FO refinement: a foot leaving the ground starts from rest, so the contact-phase limit is
        crossed late (a speed growing like t^2 takes ~45 ms to reach 12 % of the swing speed).
        FO is moved back, by at most ``fo_refine_window_s``, to where the speed rose through a
        low limit: ``fo_refine_frac`` of the 95th-percentile speed, or ``fo_noise_factor`` times
        the point's median speed during contact (its noise floor), whichever is higher.
    contact_height_m
        IC and FO where the foot's lowest point (the lower of the heel and toe points) falls
        and rises through this height above the level of that end of the stance (module
        docstring); the generator's truth uses 0.005. None: the speed criterion's events.
    contact_level_s
        Duration of the samples near the ground, at each end of a still phase (within its
        half), whose heights give that end's level.
    contact_level_percentile
        Percentile of those heights taken as the level (a low one: the ground under the
        foot, robust to position noise, unlike the minimum).
    min_stance_s, min_swing_s
        Contacts / gaps shorter than this are removed (noise).
    turning_threshold_rad
        Heading change per stride above which it is a turning step.
    max_stride_time_s
        Longer IC-to-IC intervals are pauses, not strides.
    min_recording_s
        Shorter motions are refused.
    heel_frame, toe_frame
        Model frames of the two foot points (``{side}`` is replaced by r / l).
    up_axis
        Index of the vertical axis in the input positions (OpenSim ground: 1, y up).
    """

    ground_percentile: float = 2.0
    height_gate_frac: float = 0.25
    speed_tolerance_frac: float = 0.12
    fo_refine_frac: float = 0.02
    speed_lowpass_hz: float | None = 12.0
    fo_noise_factor: float = 3.0
    fo_refine_window_s: float = 0.1
    contact_height_m: float | None = 0.005
    contact_level_s: float = 0.1
    contact_level_percentile: float = 10.0
    min_stance_s: float = 0.1
    min_swing_s: float = 0.1
    turning_threshold_rad: float = 0.2
    max_stride_time_s: float = 4.0
    min_recording_s: float = 1.5
    heel_frame: str = "calcn_{side}"
    toe_frame: str = "toes_{side}"
    up_axis: int = 1

    def __post_init__(self) -> None:
        require_positive(self, "contact_level_s", optional=("contact_height_m",),
                         non_negative=("contact_level_percentile",))
        if self.contact_level_percentile > 100.0:
            raise ValidationError("KinematicEventConfig: contact_level_percentile must be at "
                                  "most 100", column="contact_level_percentile",
                                  expected="<= 100", actual=self.contact_level_percentile)


def motion_rate_hz(time_s: np.ndarray, min_recording_s: float, path: str | None) -> float:
    """The sampling rate of a motion's times, refusing ones that do not increase strictly or
    last less than ``min_recording_s`` (shared by the motion-based detectors)."""
    if len(time_s) < 3 or np.any(np.diff(time_s) <= 0):
        raise ValidationError("time is not strictly increasing", path=path, column="time",
                              expected="increasing", actual="not increasing or < 3 samples")
    if time_s[-1] - time_s[0] < min_recording_s:
        raise ValidationError("motion too short for gait events", path=path,
                              expected=f">= {min_recording_s} s", actual=f"{time_s[-1] - time_s[0]:.2f} s")
    return float(1.0 / np.median(np.diff(time_s)))


def _to_z_up(p: np.ndarray, up_axis: int) -> np.ndarray:
    """Reorder OpenSim-style (y up, z right) positions to a right-handed z-up frame."""
    if up_axis == 2:
        return p
    if up_axis == 1:  # x forward, y up, z right -> x forward, y left, z up
        return np.c_[p[:, 0], -p[:, 2], p[:, 1]]
    return np.c_[p[:, 1], p[:, 2], p[:, 0]]


class KinematicEventDetector(BaseEventDetector):
    """IC, FO, strides and turns of one foot from its heel and toe trajectories.

    ``run(time_s, heel_m, toe_m, foot)``; results as in :class:`BaseEventDetector` plus
    ``speed_tolerance_m_s_`` (heel, toe). ``trajectory_``: the heel's horizontal position and the
    height of the lower of the two points.
    """

    def __init__(self, config: KinematicEventConfig | None = None) -> None:
        self.config = config or KinematicEventConfig()

    def run(self, time_s: np.ndarray, heel_m: np.ndarray, toe_m: np.ndarray, foot: str = "left",
               *, path: str | None = None) -> KinematicEventDetector:
        """Detect the events of one foot.

        Parameters
        ----------
        time_s
            (T,) strictly increasing times.
        heel_m, toe_m
            (T, 3) positions in ground (vertical axis ``config.up_axis``).
        foot
            ``"left"`` or ``"right"``.
        path
            Source file for error messages.
        """
        cfg = self.config
        if foot not in FEET:
            raise ValidationError("unknown foot", path=path, expected=FEET, actual=foot)
        time_s = np.asarray(time_s, dtype=float)
        heel = _to_z_up(np.asarray(heel_m, dtype=float), cfg.up_axis)
        toe = _to_z_up(np.asarray(toe_m, dtype=float), cfg.up_axis)
        n = len(time_s)
        if heel.shape != (n, 3) or toe.shape != (n, 3):
            raise ValidationError("foot point arrays do not match the time samples", path=path,
                                  expected=f"({n}, 3)", actual=f"{heel.shape}, {toe.shape}")
        rate = motion_rate_hz(time_s, cfg.min_recording_s, path)

        speeds, tols, on = [], [], []
        for p in (heel, toe):
            h = p[:, 2]
            ground = np.percentile(h, cfg.ground_percentile)
            h_gate = cfg.height_gate_frac * (np.percentile(h, 95) - ground)
            ps = sig.lowpass_if_possible(p[:, :2], rate, cfg.speed_lowpass_hz) if cfg.speed_lowpass_hz else p
            speed = np.hypot(np.gradient(ps[:, 0], time_s), np.gradient(ps[:, 1], time_s))
            v_tol = cfg.speed_tolerance_frac * np.percentile(speed, 95)
            speeds.append(speed)
            tols.append(v_tol)
            on.append((speed < v_tol) & (h - ground < h_gate))
        if min(tols) <= 0.0:
            # speeds relative to a zero limit are undefined: a motion whose feet never move
            raise ValidationError("no strides found: the foot points do not move", path=path,
                                  expected="walking (horizontal foot speeds > 0)",
                                  actual="95th-percentile speed 0 m/s")
        contact = self._clean(on[0] | on[1], rate)
        starts, stops = sig.runs(contact)
        # timing: IC where the first point to stop (the slower one) falls below its speed
        # limit, FO where the last point to move (the slower one) rises above it
        rel = np.minimum(speeds[0] / tols[0], speeds[1] / tols[1]) - 1.0
        low = [max(cfg.fo_refine_frac * np.percentile(v, 95),
                   cfg.fo_noise_factor * float(np.median(v[contact])) if contact.any() else 0.0)
               for v in speeds]
        rel_low = np.minimum(speeds[0] / low[0], speeds[1] / low[1]) - 1.0
        window = max(1, int(round(cfg.fo_refine_window_s * rate)))
        # per still phase: its coarse IC and FO (None at the recording's edges)
        coarse: list[tuple[float | None, float | None]] = []
        for a, b in zip(starts, stops):
            ic = fo = None
            if a > 0:
                ic = self._cross(rel, a, n)
            if b < n:
                # last rise through the low limit before the coarse FO, within the window
                fo = self._cross(rel, b, n, rising=True)
                refined = sig.rising_zero_crossing_before(rel_low, max(a + 1, b - window),
                                                          sig.to_sample(fo, n) + 1)
                fo = fo if refined is None else refined
            coarse.append((ic, fo))
        # the still phases give the stance level and heading of the stride table either way
        still = contact
        if cfg.contact_height_m is not None:
            coarse = self._refine_by_height(heel, toe, starts, stops, coarse, rate)
            contact = np.zeros(n, dtype=bool)
            for (a, b), (ic, fo) in zip(zip(starts, stops), coarse):
                contact[sig.to_sample(ic, n) if ic is not None else a:
                        sig.to_sample(fo, n) if fo is not None else b] = True
        ic_s, ic_t = sig.samples_and_times([ic for ic, _ in coarse if ic is not None], time_s)
        fo_s, fo_t = sig.samples_and_times([fo for _, fo in coarse if fo is not None], time_s)
        if len(ic_s) < 2:
            raise ValidationError("no strides found: fewer than two initial contacts", path=path,
                                  expected=">= 2 ICs", actual=len(ic_s))
        toe_dir = toe[:, :2] - heel[:, :2]
        heading = np.unwrap(np.arctan2(toe_dir[:, 1], toe_dir[:, 0]))
        self.foot_ = foot
        self.sampling_rate_hz_ = rate
        self.time_s_ = time_s
        self.ic_samples_ = ic_s
        self.fo_samples_ = fo_s
        self.contact_ = contact
        self.speed_tolerance_m_s_ = (float(tols[0]), float(tols[1]))
        # tracked point: the heel horizontally, the lower of heel and toe vertically
        tracked = np.c_[heel[:, :2], np.minimum(heel[:, 2], toe[:, 2])]
        self.trajectory_ = pd.DataFrame({"time_s": time_s, "pos_x_m": tracked[:, 0],
                                         "pos_y_m": tracked[:, 1], "pos_z_m": tracked[:, 2],
                                         "heading_rad": heading})
        strides = stride_table(foot, time_s, ic_s, fo_s, tracked, heading, still,
                               cfg.turning_threshold_rad, cfg.max_stride_time_s,
                               event_times_s=(ic_t, fo_t))
        if len(strides) == 0:
            raise ValidationError("no strides found: no IC-FO-IC sequence", path=path,
                                  expected=">= 1 stride", actual=0)
        self.strides_ = strides
        return self

    def _refine_by_height(self, heel: np.ndarray, toe: np.ndarray, starts: np.ndarray,
                          stops: np.ndarray, coarse: list[tuple[float | None, float | None]],
                          rate: float) -> list[tuple[float | None, float | None]]:
        """IC and FO of each still phase where the foot's lowest point crosses the contact height.

        Parameters
        ----------
        heel, toe
            (T, 3) positions, z up.
        starts, stops
            Half-open still phases of the speed criterion.
        coarse
            Their ``(IC, FO)`` by the speed criterion, fractional samples (None at an edge).
        rate
            Sampling rate (Hz).

        Returns
        -------
        list of (IC, FO)
            Refined fractional samples; an end without a crossing keeps its coarse event.
        """
        cfg = self.config
        z = np.minimum(heel[:, 2], toe[:, 2])
        if cfg.speed_lowpass_hz:
            # a threshold a few mm above the ground must not follow position noise
            z = sig.lowpass_if_possible(z, rate, cfg.speed_lowpass_hz)
        n = len(z)
        # a contact ends only when the foot is in the air (its lowest point this far above the
        # contact height): a foot rocking from heel to toe on a model of another size lifts its
        # lowest point by a few mm mid-contact
        air_m = (_NEAR_GROUND - 1.0) * cfg.contact_height_m
        out = []
        for i, ((a, b), (ic, fo)) in enumerate(zip(zip(starts, stops), coarse)):
            part = max(1, int(round(cfg.contact_level_s * rate)))
            mid = (a + b) // 2
            # the level comes from the still phase's samples near the ground, not from the
            # approach or the lift-off that a coarse event (up to 0.1 s early or late) lets in
            near = float(np.median(z[a:b])) + _NEAR_GROUND * cfg.contact_height_m
            if ic is not None:
                win = a + np.flatnonzero(z[a:mid] <= near)[:part]
                if len(win):
                    # the level of this end only: on a model of another size the foot's
                    # lowest point drifts by several mm over a stance
                    lowest = int(win[np.argmin(z[win])])
                    thr = np.percentile(z[win], cfg.contact_level_percentile) + cfg.contact_height_m
                    lo = int(stops[i - 1]) if i > 0 else 0
                    air = np.flatnonzero(z[lo:lowest + 1] > thr + air_m)
                    if len(air):       # first fall through it after the last airborne sample
                        k1 = lo + int(air[-1])
                        k = k1 + int(np.argmax(z[k1:lowest + 1] <= thr))
                        ic = k - 1 + (z[k - 1] - thr) / (z[k - 1] - z[k])
            if fo is not None:
                win = mid + np.flatnonzero(z[mid:b] <= near)[-part:]
                if len(win):
                    lowest = int(win[np.argmin(z[win])])
                    thr = np.percentile(z[win], cfg.contact_level_percentile) + cfg.contact_height_m
                    hi = int(starts[i + 1]) if i + 1 < len(starts) else n - 1
                    air = np.flatnonzero(z[lowest:hi + 1] > thr + air_m)
                    if len(air):       # last rise through it before the next airborne one
                        k1 = lowest + int(air[0])
                        k = k1 - int(np.argmax(z[lowest:k1 + 1][::-1] <= thr))
                        fo = k + (thr - z[k]) / (z[k + 1] - z[k])
            out.append((ic, fo))
        for i in range(1, len(out)):
            # a swing must stay a swing: where the two searches met (a foot skimming the
            # ground between two still phases) both ends keep the speed criterion's events
            if out[i - 1][1] is not None and out[i][0] is not None and out[i - 1][1] >= out[i][0]:
                out[i - 1] = (out[i - 1][0], coarse[i - 1][1])
                out[i] = (coarse[i][0], out[i][1])
        return out

    def _clean(self, contact: np.ndarray, rate: float) -> np.ndarray:
        c = contact.copy()
        a, b = sig.runs(~c)      # close short gaps (not at the edges)
        for s, e in zip(a, b):
            if s > 0 and e < len(c) and (e - s) < self.config.min_swing_s * rate:
                c[s:e] = True
        a, b = sig.runs(c)       # drop short contacts
        for s, e in zip(a, b):
            if (e - s) < self.config.min_stance_s * rate:
                c[s:e] = False
        return c

    @staticmethod
    def _cross(x: np.ndarray, i: int, n: int, rising: bool = False) -> float:
        """Fractional sample where ``x`` crosses 0 (down for IC, up for FO) near edge ``i``."""
        lo, hi = max(i - 4, 1), min(i + 4, n - 1)
        for k in range(lo, hi):
            a, b = x[k - 1], x[k]
            if (a > 0 >= b) if not rising else (a <= 0 < b):
                return k - 1 + a / (a - b)
        return float(min(i, n - 1))


def foot_points_from_motion(model, coordinates_rad: pd.DataFrame, foot: str,
                            config: KinematicEventConfig | None = None
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time_s, heel_m, toe_m)`` of one foot by OpenSim forward kinematics of a motion.

    ``coordinates_rad``: index time in s, model coordinate columns in radians / m (as for
    :func:`biofatigue.model.frame_kinematics`).

    Parameters
    ----------
    model
        The ``opensim.Model`` of the motion.
    coordinates_rad
        The motion: index time (s), model coordinate columns in radians / m.
    foot
        ``right`` or ``left``; its first letter fills ``{side}`` of the heel and toe frame names.
    config
        ``heel_frame`` and ``toe_frame`` names; None: the defaults.

    Returns
    -------
    time_s, heel_m, toe_m
        (T,) times (s) and (T, 3) positions (m) of the heel and toe frames.
    """
    cfg = config or KinematicEventConfig()
    side = foot[0]
    heel_name, toe_name = cfg.heel_frame.format(side=side), cfg.toe_frame.format(side=side)
    fk = frame_kinematics(model, coordinates_rad, [heel_name, toe_name], velocities=False,
                          accelerations=False)
    return fk[heel_name].time_s, fk[heel_name].position_m, fk[toe_name].position_m


def detect_strides_from_motion(model, coordinates_rad: pd.DataFrame,
                               config: KinematicEventConfig | None = None, *,
                               path: str | None = None) -> pd.DataFrame:
    """Stride table of both feet of a motion (kinematic detector on FK heel/toe points).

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
    tables = []
    for foot in FEET:
        t, heel, toe = foot_points_from_motion(model, coordinates_rad, foot, config)
        tables.append(KinematicEventDetector(config).run(t, heel, toe, foot, path=path).strides_)
    return pd.concat(tables, ignore_index=True)
