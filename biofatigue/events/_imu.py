"""Gait events from one foot IMU (after the DUO-GAIT pipeline and Tunca et al., Sensors 2017).

Method
------
1. **Stance** (zero-velocity) phases: the gyroscope magnitude, smoothed over
   ``stance_smoothing_s``, stays below ``stance_gyr_threshold_rad_s`` for at least
   ``min_stance_s``; excursions above it shorter than ``min_swing_s`` do not split a stance
   (a foot rolling over the ground is never perfectly still). Once a first orientation is
   known, stance is found again from the rate without its world-vertical component, so that a
   foot pivoting on the ground during a turn is in stance.
2. **Sagittal axis**: the foot rotates mostly about its medio-lateral axis, so that axis is the
   principal axis of the gyroscope samples outside stance (no mounting convention assumed).
   Its sign is chosen so that positive means *toes up*: the forward direction comes from the
   foot's own reconstructed displacement between stance phases (step 4), and toes-up rotation is
   about forward x up. Where the foot does not travel (walking in place) the sign falls back to
   the foot-angle asymmetry of gait (the foot is plantarflexed more at push-off than it is
   dorsiflexed at heel strike).
3. **Events** between two stance phases (one swing), from the sagittal rate: the mid-swing
   peak (toes-up rotation) is located first.

   - **IC** (default ``ic_method="first_minimum"``): the first negative peak of the rate after
     the foot's maximal toes-up pitch (the rate's first falling zero crossing after mid-swing),
     i.e. the first toes-down rotation peak once the heel is on the ground, where the heel
     impact arrests the foot. Peaks less prominent than ``ic_prominence_frac`` of the swing's
     peak rate are ripples and are passed over; without one, the most negative rate up to the
     middle of the next stance. On real shoe-mounted sensors this peak falls on the
     accelerometer's impact transient.
   - **FO** (default ``fo_method="end_of_pushoff"``): the end of the push-off rotation, the
     rising zero crossing of the rate after its push-off negative peak (the foot's most
     toes-down pitch). While the toes are on the ground the foot rotates toes-down about them;
     once they leave, the swinging leg turns the foot toes-up. On real shoe-mounted sensors the
     push-off peak comes 80-100 ms before the toe leaves the ground (the plate's foot-off) and
     the zero crossing within a sample or two of it, next to the accelerometer's transient of
     the toe's release.

   Both are refined to sub-sample precision (parabola or linear interpolation): the stride
   table's times keep the refined instants, its sample columns the nearest samples.
   Alternatives: ``ic_method="minimum"`` (the most negative rate after
   mid-swing, Tunca et al.), ``ic_method="zero_crossing"`` (the maximal toes-up pitch, before
   heel strike); ``fo_method="minimum"`` (the push-off negative peak, Tunca et al.) and
   ``fo_method="steepest_descent"`` (the most negative time derivative of the rate before that
   peak: the toe-off of a rigid foot that keeps rotating toes-down into the swing).
4. **Trajectory** of the sensor: orientation (device quaternions if present, else gyroscope
   integration; tilt re-anchored on gravity in every stance), gravity-removed acceleration
   double-integrated with zero-velocity updates in the stillest part of every stance
   (``zupt_gyr_threshold_rad_s``) and linear drift removal per swing.
5. **Turns**: heading change of the foot (integrated world-vertical angular rate) between the
   stance phases that follow two consecutive ICs; strides above ``turning_threshold_rad`` are
   ``turning_step``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from biofatigue.consts import ACC_COLUMNS, GYR_COLUMNS, QUAT_COLUMNS, TIME_COLUMN
from biofatigue.errors import ValidationError, require_positive
from biofatigue.core import signal as sig
from biofatigue.events._strides import stride_table
from biofatigue.core.imu import foot_orientation, vertical_heading, zupt_trajectory
from biofatigue.events.base import FEET, BaseEventDetector


#: event features of :class:`ImuEventDetector` (see the module docstring)
IC_METHODS = ("first_minimum", "minimum", "zero_crossing")
FO_METHODS = ("end_of_pushoff", "minimum", "steepest_descent")


@dataclass(frozen=True)
class ImuEventConfig:
    """Settings of :class:`ImuEventDetector` (all defaults here).

    Attributes
    ----------
    sampling_rate_hz
        Rate of the input; None: from the median step of ``time_s``.
    stance_gyr_threshold_rad_s
        Gyroscope magnitude below which the foot is still (stance / zero velocity).
    zupt_gyr_threshold_rad_s
        Inside each stance, the zero-velocity (ZUPT, gravity-anchor) window is the run around
        the stillest sample where the rate stays below this (or 1.2 x that sample's rate).
    stance_smoothing_s
        Moving-average window on the gyroscope magnitude before thresholding.
    min_stance_s
        Shorter still periods are not stance phases.
    min_swing_s, max_swing_s
        A movement between two stance phases is a swing only within these durations.
    min_swing_peak_rad_s
        The mid-swing sagittal rate must exceed this (toes-up rotation of a real step).
    lowpass_hz
        Zero-phase low-pass of the sagittal rate before event extraction (None: off).
    ic_method
        ``"first_minimum"`` (default), ``"minimum"`` or ``"zero_crossing"`` (see the module
        docstring).
    ic_prominence_frac
        ``"first_minimum"``: a negative peak counts when its prominence is at least this
        fraction of the swing's peak sagittal rate (relative, so the same at any speed).
    fo_method
        ``"end_of_pushoff"`` (default), ``"minimum"`` or ``"steepest_descent"`` (see the module
        docstring).
    turning_threshold_rad
        Heading change per stride above which it is a turning step (DUO-GAIT: 0.2 rad).
    max_stride_time_s
        IC-to-IC intervals longer than this are pauses, not strides.
    min_recording_s
        Shorter recordings are refused.
    use_quaternions
        Use the file's quaternion columns for orientation where present.
    """

    sampling_rate_hz: float | None = None
    stance_gyr_threshold_rad_s: float = 1.0
    zupt_gyr_threshold_rad_s: float = 0.5
    stance_smoothing_s: float = 0.04
    min_stance_s: float = 0.05
    min_swing_s: float = 0.2
    max_swing_s: float = 1.5
    min_swing_peak_rad_s: float = 1.5
    lowpass_hz: float | None = 30.0
    ic_method: str = "first_minimum"
    ic_prominence_frac: float = 0.05
    fo_method: str = "end_of_pushoff"
    turning_threshold_rad: float = 0.2
    max_stride_time_s: float = 4.0
    min_recording_s: float = 3.0
    use_quaternions: bool = True

    def __post_init__(self) -> None:
        # 0 (or None) switches the low-pass and the smoothing off
        require_positive(self, "stance_gyr_threshold_rad_s", "zupt_gyr_threshold_rad_s",
                         "min_stance_s", "min_swing_s", "max_swing_s",
                         "min_swing_peak_rad_s", "turning_threshold_rad", "max_stride_time_s",
                         "ic_prominence_frac",
                         optional=("sampling_rate_hz", "lowpass_hz"),
                         non_negative=("min_recording_s", "stance_smoothing_s", "lowpass_hz"))
        if self.ic_method not in IC_METHODS:
            raise ValidationError("unknown IC method", column="ic_method", expected=IC_METHODS,
                                  actual=self.ic_method)
        if self.fo_method not in FO_METHODS:
            raise ValidationError("unknown FO method", column="fo_method", expected=FO_METHODS,
                                  actual=self.fo_method)


def _sampling_rate(time_s: np.ndarray, path) -> float:
    dt = np.diff(time_s)
    if len(dt) == 0 or not np.all(np.isfinite(dt)) or np.median(dt) <= 0:
        raise ValidationError("time is not increasing", path=path, column=TIME_COLUMN,
                              expected="increasing times", actual="non-increasing")
    return float(1.0 / np.median(dt))


class ImuEventDetector(BaseEventDetector):
    """IC, FO, stance/swing, strides and turns from one foot's IMU.

    Parameters
    ----------
    config
        :class:`ImuEventConfig` (defaults when None).

    Examples
    --------
    >>> det = ImuEventDetector().run(foot_df, foot="left")  # doctest: +SKIP
    >>> det.strides_[["ic_times", "stride_times", "stride_lengths"]]  # doctest: +SKIP

    Besides the :class:`BaseEventDetector` results, ``run`` sets ``sagittal_axis_`` (unit
    vector in the sensor frame, toes-up positive), ``sagittal_rate_rad_s_`` (T,),
    ``ic_times_s_``/``fo_times_s_`` (event times between samples, as in the stride table),
    ``stance_intervals_`` (K, 2) half-open zero-velocity intervals, ``orientation_source_``
    (``"quaternions"`` or ``"gyroscope"``) and ``sign_source_``.
    """

    def __init__(self, config: ImuEventConfig | None = None) -> None:
        self.config = config or ImuEventConfig()

    def run(self, data: pd.DataFrame, foot: str = "left", *, heading_rad: np.ndarray | None = None,
               path: str | None = None) -> ImuEventDetector:
        """Detect the events of one foot.

        Parameters
        ----------
        data
            One foot sensor: ``time_s``, ``gyr_{x,y,z}_rad_s``, ``acc_{x,y,z}_m_s2`` and optionally
            ``quat_{w,x,y,z}`` (SI units, as :mod:`biofatigue.datasets` reads them).
        foot
            ``"left"`` or ``"right"`` (only labels the output).
        heading_rad
            Optional (T,) heading to detect turns from instead of the foot's own (e.g. the sacrum
            sensor's, same samples).
        path
            The file the data came from (named in error messages).
        """
        cfg = self.config
        if foot not in FEET:
            raise ValidationError("unknown foot", path=path, expected=FEET, actual=foot)
        time_s, gyr, acc = self._signals(data, path)
        rate = cfg.sampling_rate_hz or _sampling_rate(time_s, path)
        duration = len(time_s) / rate
        if duration < cfg.min_recording_s:
            raise ValidationError("recording too short for gait events", path=path,
                                  expected=f">= {cfg.min_recording_s} s", actual=f"{duration:.2f} s")
        quat = self._device_quaternions(data, gyr, acc, path)
        n = len(time_s)
        self._rate = rate

        st_a, st_b, zv_a, zv_b, orientation = self._stance_and_orientation(gyr, acc, quat, n, path)
        stance = _interval_mask(st_a, st_b, n)
        still_mask = _interval_mask(zv_a, zv_b, n)
        # the trajectory first: it signs the sagittal axis
        _, position = zupt_trajectory(acc, orientation, still_mask, sampling_rate_hz=rate, up_axis="z")
        own_heading = vertical_heading(gyr, orientation, rate)
        axis, sign_source = self._sagittal_axis(gyr, stance, orientation, position, zv_a, zv_b, rate)
        rate_ml = sig.lowpass_if_possible(gyr @ axis, rate, cfg.lowpass_hz)
        ic_pos, fo_pos = self._swing_events(rate_ml, st_a, st_b, n, path)
        ic_s = np.array([sig.to_sample(x, n) for x in ic_pos], dtype=int)
        fo_s = np.array([sig.to_sample(x, n) for x in fo_pos], dtype=int)
        # event times between samples (the stride table's times; samples are the rounded ones)
        samples = np.arange(n, dtype=float)
        event_times = (np.interp(ic_pos, samples, time_s), np.interp(fo_pos, samples, time_s))
        contact = np.zeros(n, dtype=bool)
        for i, ic in enumerate(ic_s):
            later = fo_s[fo_s > ic]
            contact[ic: (later[0] if len(later) else n)] = True

        heading = own_heading if heading_rad is None else np.asarray(heading_rad, dtype=float)
        self.foot_ = foot
        self.sampling_rate_hz_ = rate
        self.time_s_ = time_s
        self.ic_samples_ = ic_s
        self.fo_samples_ = fo_s
        self.ic_times_s_, self.fo_times_s_ = event_times
        self.contact_ = contact
        self.stance_intervals_ = np.c_[st_a, st_b]
        self.zero_velocity_intervals_ = np.c_[zv_a, zv_b]
        self.sagittal_axis_ = axis
        self.sagittal_rate_rad_s_ = rate_ml
        self.orientation_source_ = "quaternions" if quat is not None else "gyroscope"
        self.sign_source_ = sign_source
        self.trajectory_ = pd.DataFrame({
            "time_s": time_s, "pos_x_m": position[:, 0], "pos_y_m": position[:, 1],
            "pos_z_m": position[:, 2], "heading_rad": heading}, index=data.index)
        strides = stride_table(foot, time_s, ic_s, fo_s, position, heading, still_mask,
                               cfg.turning_threshold_rad, cfg.max_stride_time_s,
                               event_times_s=event_times)
        if len(strides) == 0:
            raise ValidationError("no strides found: no IC-FO-IC sequence", path=path,
                                  expected=">= 1 stride", actual=0)
        self.strides_ = strides
        return self

    # -- the steps of run -----------------------------------------------------------------
    @staticmethod
    def _signals(data, path):
        """``(time_s, gyr, acc)`` columns of the foot sensor (they must exist)."""
        need = (TIME_COLUMN,) + GYR_COLUMNS + ACC_COLUMNS
        missing = [c for c in need if c not in data.columns]
        if missing:
            raise ValidationError("foot sensor data lacks columns", path=path, column=missing[0],
                                  expected=list(need), actual=list(data.columns))
        time_s = np.array(data[TIME_COLUMN].to_numpy(dtype=float))
        gyr = np.array(data[list(GYR_COLUMNS)].to_numpy(dtype=float))
        acc = np.array(data[list(ACC_COLUMNS)].to_numpy(dtype=float))
        return time_s, gyr, acc

    def _device_quaternions(self, data, gyr, acc, path):
        """The device's (T, 4) orientation where used and valid, else None; refuses non-finite
        gyroscope or accelerometer samples."""
        if not (np.all(np.isfinite(gyr)) and np.all(np.isfinite(acc))):
            row = int(np.flatnonzero(~np.isfinite(np.c_[gyr, acc]).all(axis=1))[0])
            raise ValidationError("non-finite gyroscope/accelerometer sample", path=path,
                                  line=row + 1, expected="finite values", actual="NaN/inf")
        quat = None
        if self.config.use_quaternions and all(c in data.columns for c in QUAT_COLUMNS):
            q = np.array(data[list(QUAT_COLUMNS)].to_numpy(dtype=float))
            if np.all(np.isfinite(q)) and np.all(np.linalg.norm(q, axis=1) > 0.5):
                quat = q
        return quat

    def _stance_and_orientation(self, gyr, acc, quat, n, path):
        """Stance intervals, zero-velocity windows and the foot orientation.

        Stance comes from the gyroscope magnitude, then again from the rate without its
        world-vertical part once a first orientation exists (a foot pivoting on the ground in
        a turn is in stance); the orientation is re-estimated on the final windows.
        """
        rate = self._rate
        smooth = max(1, int(round(self.config.stance_smoothing_s * rate)))
        mag = sig.moving_average(np.linalg.norm(gyr, axis=1), smooth)
        st_a, st_b = self._stance(mag, n, path)
        for _ in range(2):
            zv_a, zv_b = self._zero_velocity_windows(mag, st_a, st_b)
            orientation = foot_orientation(gyr, acc, rate, zv_a, zv_b, quat)
            if _ == 1:
                break
            w_world = orientation.apply(gyr)
            mag = sig.moving_average(np.linalg.norm(w_world[:, :2], axis=1), smooth)
            st_a, st_b = self._stance(mag, n, path)
        return st_a, st_b, zv_a, zv_b, orientation

    def _sagittal_axis(self, gyr, stance, orientation, position, zv_a, zv_b, rate):
        """Principal axis of the moving foot's angular rate, signed toes-up positive."""
        moving = gyr[~stance]
        _, _, vt = np.linalg.svd(moving, full_matrices=False)
        return self._orient_axis(vt[0], orientation, position, zv_a, zv_b, gyr, rate)

    def _swing_events(self, rate_ml, st_a, st_b, n, path):
        """Sub-sample positions of the ICs and FOs, one pair per swing between two stances."""
        cfg = self.config
        rate = self._rate
        slope = np.gradient(rate_ml)
        ic_list, fo_list = [], []
        for k in range(len(st_a) - 1):
            s0, s1 = st_b[k], st_a[k + 1]        # swing = [s0, s1)
            dur = (s1 - s0) / rate
            if not (cfg.min_swing_s <= dur <= cfg.max_swing_s):
                continue
            peak = int(np.argmax(rate_ml[s0:s1])) + s0
            if rate_ml[peak] < cfg.min_swing_peak_rad_s:
                continue
            # FO: from the push-off peak, between the previous stance's middle and mid-swing
            lo = (st_a[k] + st_b[k]) // 2
            fo = sig.refined_extremum(rate_ml, lo, peak + 1, "min")
            if fo is not None and cfg.fo_method != "minimum":
                neg_peak = sig.to_sample(fo, n)
                if cfg.fo_method == "end_of_pushoff":
                    fo = sig.falling_zero_crossing(-rate_ml, neg_peak, peak + 1)
                else:
                    fo = sig.refined_extremum(slope, lo, neg_peak + 1, "min")
            # IC: after the mid-swing peak, before the next stance's middle
            hi = (st_a[k + 1] + st_b[k + 1]) // 2 + 1
            if cfg.ic_method == "zero_crossing":
                ic = sig.falling_zero_crossing(rate_ml, peak, hi)
            elif cfg.ic_method == "first_minimum":
                ic = sig.first_negative_peak(rate_ml, peak, hi,
                                             cfg.ic_prominence_frac * rate_ml[peak])
            else:
                ic = sig.refined_extremum(rate_ml, peak, hi, "min")
            if fo is None or ic is None:
                continue
            fo_list.append(float(np.clip(fo, 0, n - 1)))
            ic_list.append(float(np.clip(ic, 0, n - 1)))
        if len(ic_list) < 2:
            raise ValidationError("no strides found: fewer than two initial contacts", path=path,
                                  expected=">= 2 ICs", actual=len(ic_list))
        return np.array(ic_list), np.array(fo_list)

    def _stance(self, mag, n, path):
        """Stance intervals: ``mag`` below the threshold, short excursions merged."""
        cfg = self.config
        still = mag < cfg.stance_gyr_threshold_rad_s
        # a short excursion above the threshold inside one stance is not a swing: merge
        gap_a, gap_b = sig.runs(~still)
        for a, b in zip(gap_a, gap_b):
            if a > 0 and b < n and (b - a) < cfg.min_swing_s * self._rate:
                still[a:b] = True
        st_a, st_b = sig.runs(still)
        keep = (st_b - st_a) >= max(1, int(round(cfg.min_stance_s * self._rate)))
        st_a, st_b = st_a[keep], st_b[keep]
        if len(st_a) < 2:
            raise ValidationError("no strides found: fewer than two stance phases (still foot)",
                                  path=path, expected=">= 2 stance phases", actual=len(st_a))
        return st_a, st_b

    def _zero_velocity_windows(self, mag, st_a, st_b):
        """Per stance interval, the run around its stillest sample below the ZUPT threshold."""
        za, zb = [], []
        for a, b in zip(st_a, st_b):
            m = a + int(np.argmin(mag[a:b]))
            thr = max(self.config.zupt_gyr_threshold_rad_s, 1.2 * mag[m])
            lo, hi = m, m + 1
            while lo > a and mag[lo - 1] < thr:
                lo -= 1
            while hi < b and mag[hi] < thr:
                hi += 1
            za.append(lo)
            zb.append(hi)
        return np.array(za, dtype=int), np.array(zb, dtype=int)

    @staticmethod
    def _orient_axis(axis, orientation, position, st_a, st_b, gyr, rate):
        """Sign the sagittal axis so that positive rate = toes up (see module docstring)."""
        up = np.array([0.0, 0.0, 1.0])
        score, travelled = 0.0, 0.0
        mids = (st_a + st_b) // 2
        for m0, m1 in zip(mids[:-1], mids[1:]):
            d = position[m1] - position[m0]
            d[2] = 0.0
            dist = float(np.linalg.norm(d))
            if dist < 0.1:
                continue
            r = orientation[m1]
            fwd_s, up_s = r.inv().apply(d / dist), r.inv().apply(up)
            score += float(np.dot(axis, np.cross(fwd_s, up_s)))
            travelled += dist
        if travelled > 0.5 and abs(score) > 1e-3:
            return (axis if score > 0 else -axis), "trajectory"
        # fallback: foot pitch relative to stance, largest excursion is plantarflexion (toes down)
        pitch = np.cumsum(gyr @ axis) / rate
        low = high = 0.0
        for (a0, b0), a1 in zip(zip(st_a[:-1], st_b[:-1]), st_a[1:]):
            seg = pitch[b0:a1] - pitch[b0]
            if len(seg):
                low += -float(seg.min())
                high += float(seg.max())
        return (axis if low >= high else -axis), "pitch_asymmetry"


def _interval_mask(starts: np.ndarray, stops: np.ndarray, n: int) -> np.ndarray:
    """(n,) booleans, True inside the half-open ``[start, stop)`` intervals."""
    mask = np.zeros(n, dtype=bool)
    for a, b in zip(starts, stops):
        mask[a:b] = True
    return mask


def detect_strides(feet: dict[str, pd.DataFrame], config: ImuEventConfig | None = None, *,
                   heading_rad: np.ndarray | None = None, paths: dict[str, str] | None = None
                   ) -> pd.DataFrame:
    """Stride tables of several feet, concatenated (``foot`` column first).

    Parameters
    ----------
    feet
        ``{"left": df, "right": df}`` (either may be absent), each as for
        :meth:`ImuEventDetector.run`.
    config
        Shared detector settings.
    heading_rad
        Optional sacrum heading for turn detection (same samples as every foot).
    paths
        ``foot -> file`` for error messages.
    """
    tables = []
    for foot in FEET:
        if foot in feet:
            det = ImuEventDetector(config).run(
                feet[foot], foot=foot, heading_rad=heading_rad, path=(paths or {}).get(foot))
            tables.append(det.strides_)
    if not tables:
        raise ValidationError("no foot data given", expected=FEET, actual=list(feet))
    return pd.concat(tables, ignore_index=True)


__all__ = ["ImuEventConfig", "ImuEventDetector", "detect_strides"]
