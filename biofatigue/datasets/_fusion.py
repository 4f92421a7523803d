"""Orientation from gyroscope + accelerometer with the ``ahrs`` package (Madgwick, Mahony, EKF).

Conventions (checked numerically against ahrs 0.4.0 on a known rotation, see
tests/test_datasets/test_datasets_fusion.py):

- ahrs returns **w-first** quaternions ``q`` that rotate **sensor-frame vectors into the Earth
  frame** (``v_earth = R(q) v_sensor``; the propagation is ``q_dot = 0.5 q * (0, omega_sensor)``).
- In IMU mode (no magnetometer) Madgwick and Mahony use the reference ``(0, 0, 1)`` for the
  normalised accelerometer: the Earth frame is **z up** (at rest the accelerometer reads +g along
  the axis that points up), the same as the Physilog's Earth frame. ahrs's EKF with its default
  ``frame='NED'`` also uses ``a_ref = (0, 0, 1)`` and so gives z-up output here as well (its
  ``frame='ENU'`` flips z: never used). The output of :class:`OrientationFusion` is therefore
  z-up for all three filters without any conversion.
- Heading (rotation about Earth z) is not observable without a magnetometer: it starts at 0 and
  drifts with the gyroscope's bias. :func:`orientation_error` measures that drift.

The initial orientation comes from the static start: the mean accelerometer over the first still
window gives the tilt (roll, pitch; heading 0). The filter runs forward from that window and, for
samples recorded before it, backward in time (reversed samples, negated angular rate) from the same
initial orientation, so every sample gets a filtered estimate. By default the mean angular rate over
the still period is removed first as the gyroscope bias (``FusionConfig.remove_gyro_bias``): the
heading drift a bias leaves is otherwise ~ bias x 60 deg/min (0.3 deg/s -> ~18 deg/min).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from importlib import metadata
from typing import Any

import numpy as np
from ahrs.filters import EKF, Madgwick, Mahony

from biofatigue.consts import ACC_COLUMNS, GYR_COLUMNS
from biofatigue.core.imu import still_mask
from biofatigue.core.rotations import tilt_from_gravity
from biofatigue.datasets.base import OrientationEstimator
from biofatigue.errors import ValidationError

log = logging.getLogger(__name__)

FUSION_METHODS = ("madgwick", "mahony", "ekf")


@dataclass(frozen=True)
class FusionConfig:
    """Defaults of the fusion stage, in one place.

    Attributes
    ----------
    madgwick_gain
        Madgwick's beta (rad/s), ahrs's IMU default 0.033: low, so walking accelerations disturb
        the tilt little; the price is slow correction of tilt drift (seconds).
    mahony_kp, mahony_ki
        Mahony's proportional and integral gains (ahrs defaults 1.0 and 0.3).
    ekf_noises
        ahrs EKF spectral noise variances (gyroscope, accelerometer, magnetometer), ahrs defaults.
    still_window_s
        Length of the still window used for the initial tilt.
    still_search_s
        How far from the start the still window is searched.
    still_gyr_rad_s
        A sample is still when the angular-rate norm is below this ...
    still_acc_rel
        ... and the accelerometer norm is within this fraction of g.
    remove_gyro_bias
        Subtract the mean angular rate over the still period (the still window extended while the
        sensor stays still, at most ``bias_window_max_s``) before filtering. A constant gyroscope
        bias is the main source of heading drift, which no accelerometer can correct.
    bias_window_max_s
        Longest still period averaged for the bias.
    max_gyro_bias_rad_s
        A larger "bias" is taken as motion, not bias: not removed (logged and recorded).
    """

    madgwick_gain: float = 0.033
    mahony_kp: float = 1.0
    mahony_ki: float = 0.3
    ekf_noises: tuple[float, float, float] = (0.3**2, 0.5**2, 0.8**2)
    still_window_s: float = 0.5
    still_search_s: float = 10.0
    still_gyr_rad_s: float = 0.1
    still_acc_rel: float = 0.1
    remove_gyro_bias: bool = True
    bias_window_max_s: float = 10.0
    max_gyro_bias_rad_s: float = float(np.deg2rad(3.0))


DEFAULT_FUSION_CONFIG = FusionConfig()


def estimate_gyro_bias(gyr_rad_s, acc_m_s2, sampling_rate_hz: float, start: int,
                       config: FusionConfig = DEFAULT_FUSION_CONFIG) -> tuple[np.ndarray, int]:
    """Mean angular rate over the still run that begins at ``start`` (at most ``bias_window_max_s``).

    Returns ``(bias (3,), n_samples averaged)``.

    Parameters
    ----------
    gyr_rad_s
        (N, 3) angular rate (rad/s).
    acc_m_s2
        (N, 3) accelerometer readings (m/s^2).
    sampling_rate_hz
        Sampling rate (Hz).
    start
        First sample of the still run (e.g. from :func:`find_still_window`).
    config
        Still-sample thresholds and ``bias_window_max_s``.

    Returns
    -------
    bias, n_samples
        (3,) mean angular rate (rad/s) over the ``n_samples`` samples averaged (at least 1).
    """
    stop = min(len(gyr_rad_s), start + int(round(config.bias_window_max_s * sampling_rate_hz)))
    still = still_mask(gyr_rad_s[start:stop], acc_m_s2[start:stop], config.still_gyr_rad_s, config.still_acc_rel)
    n = int(np.argmin(still)) if not still.all() else len(still)
    n = max(n, 1)
    return gyr_rad_s[start:start + n].mean(axis=0), n


def find_still_window(gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray, sampling_rate_hz: float,
                      config: FusionConfig = DEFAULT_FUSION_CONFIG) -> tuple[int, int, bool]:
    """First window of ``still_window_s`` within ``still_search_s`` where the sensor is still.

    Returns ``(start, stop, found)``; when no still window exists, the first window is returned with
    ``found=False`` (the caller logs and records it).

    Parameters
    ----------
    gyr_rad_s
        (N, 3) angular rate (rad/s).
    acc_m_s2
        (N, 3) accelerometer readings (m/s^2).
    sampling_rate_hz
        Sampling rate (Hz).
    config
        ``still_window_s``, ``still_search_s`` and the still-sample thresholds.

    Returns
    -------
    start, stop, found
        The window's samples ``[start, stop)`` and whether every sample in it is still.
    """
    n = len(gyr_rad_s)
    w = max(1, min(n, int(round(config.still_window_s * sampling_rate_hz))))
    limit = min(n, int(round(config.still_search_s * sampling_rate_hz)))
    still = still_mask(gyr_rad_s[:limit], acc_m_s2[:limit], config.still_gyr_rad_s, config.still_acc_rel)
    if still.size >= w:
        counts = np.convolve(still.astype(int), np.ones(w, dtype=int), mode="valid")
        hits = np.flatnonzero(counts == w)
        if hits.size:
            return int(hits[0]), int(hits[0]) + w, True
    return 0, w, False


class OrientationFusion(OrientationEstimator):
    """Sensor orientation from gyroscope + accelerometer with an ``ahrs`` filter.

    Parameters
    ----------
    method
        ``'madgwick'`` (default), ``'mahony'`` or ``'ekf'``.
    gain
        Madgwick: beta (default ``FusionConfig.madgwick_gain`` = 0.033); Mahony: k_P (default
        1.0); EKF: not used (must be None; its noise variances are in the config).
    sampling_rate_hz
        Default: the recording's.
    config
        :class:`FusionConfig`.

    Attributes (after :meth:`run`)
    ----------
    orientations_ : (T, 4) w-first, sensor to z-up Earth, heading 0 at the still window.
    initial_orientation_ : (4,) the tilt quaternion from the still window.
    still_window_ : (start, stop) sample range used, ``still_window_found_`` whether it was still.
    gyro_bias_rad_s_ : (3,) the gyroscope bias removed (zeros when not removed).
    provenance_ : dict (``source='ahrs'``, filter, gain(s), ahrs version, still window).

    Examples
    --------
    >>> fusion = OrientationFusion("madgwick", gain=0.033).run(recording)  # doctest: +SKIP
    >>> fusion.orientations_.shape  # doctest: +SKIP
    (46080, 4)
    """

    def __init__(self, method: str = "madgwick", gain: float | None = None,
                 sampling_rate_hz: float | None = None, config: FusionConfig = DEFAULT_FUSION_CONFIG) -> None:
        self.method = method
        self.gain = gain
        self.sampling_rate_hz = sampling_rate_hz
        self.config = config

    def _filter_kwargs(self) -> dict[str, Any]:
        m, c = self.method, self.config
        if m not in FUSION_METHODS:
            raise ValidationError("unknown fusion method", column="method", expected=" | ".join(FUSION_METHODS), actual=m)
        if self.gain is not None and not (np.isfinite(self.gain) and self.gain > 0):
            raise ValidationError("fusion gain must be positive (ahrs takes no zero gain)",
                                  column="gain", expected="> 0", actual=self.gain)
        if m == "madgwick":
            return {"gain": float(self.gain if self.gain is not None else c.madgwick_gain)}
        if m == "mahony":
            return {"k_P": float(self.gain if self.gain is not None else c.mahony_kp), "k_I": float(c.mahony_ki)}
        if self.gain is not None:
            raise ValidationError("the EKF takes no gain (set FusionConfig.ekf_noises)", column="gain",
                                  expected=None, actual=self.gain)
        return {"noises": list(c.ekf_noises), "frame": "NED"}

    def _run(self, gyr: np.ndarray, acc: np.ndarray, q0: np.ndarray, rate: float, kwargs: dict) -> np.ndarray:
        if len(gyr) == 0:
            return np.zeros((0, 4))
        cls = {"madgwick": Madgwick, "mahony": Mahony, "ekf": EKF}[self.method]
        return np.asarray(cls(gyr=gyr, acc=acc, frequency=rate, q0=q0, **kwargs).Q)

    def run(self, recording) -> OrientationFusion:
        """Estimate the orientation of every sample of ``recording``.

        Parameters
        ----------
        recording
            A :class:`~biofatigue.datasets.SensorRecording` or a DataFrame with the
            ``gyr_*_rad_s`` and ``acc_*_m_s2`` columns (then ``sampling_rate_hz`` must be set).
        """
        data = getattr(recording, "data", recording)
        rate = self.sampling_rate_hz or getattr(recording, "sampling_rate_hz", None)
        if not rate:
            raise ValidationError("sampling rate unknown: pass sampling_rate_hz", column="sampling_rate_hz")
        missing = [c for c in GYR_COLUMNS + ACC_COLUMNS if c not in data.columns]
        if missing:
            raise ValidationError("recording lacks gyroscope/accelerometer columns",
                                  path=getattr(recording, "path", None), expected=GYR_COLUMNS + ACC_COLUMNS, actual=missing)
        gyr = data[list(GYR_COLUMNS)].to_numpy(dtype=float)
        acc = data[list(ACC_COLUMNS)].to_numpy(dtype=float)
        if not (np.isfinite(gyr).all() and np.isfinite(acc).all()):
            raise ValidationError("NaN samples reach the fusion (read files with the biofatigue readers)",
                                  path=getattr(recording, "path", None))
        kwargs = self._filter_kwargs()
        start, stop, found = find_still_window(gyr, acc, rate, self.config)
        if not found:
            log.warning("%s: no still window in the first %.1f s; initial tilt from the first %.2f s anyway",
                        getattr(recording, "path", "recording"), self.config.still_search_s, self.config.still_window_s)
        q0 = tilt_from_gravity(acc[start:stop].mean(axis=0), up_axis="z").as_quat(scalar_first=True)
        bias, bias_note = np.zeros(3), "not removed (disabled)"
        if self.config.remove_gyro_bias:
            if not found:
                bias_note = "not removed (no still window)"
            else:
                b, n_b = estimate_gyro_bias(gyr, acc, rate, start, self.config)
                if np.linalg.norm(b) > self.config.max_gyro_bias_rad_s:
                    bias_note = f"not removed: {np.degrees(b).round(3).tolist()} deg/s exceeds the limit"
                    log.warning("%s: gyroscope offset over the still window %s deg/s is too large to be a bias; "
                                "not removed", getattr(recording, "path", "recording"), np.degrees(b).round(3))
                else:
                    bias = b
                    bias_note = (f"{np.degrees(b).round(4).tolist()} deg/s removed (mean over samples "
                                 f"[{start}, {start + n_b}))")
        gyr = gyr - bias
        forward = self._run(gyr[start:], acc[start:], q0, rate, kwargs)
        if start > 0:
            # samples before the still window: the same filter backwards in time from q0
            back = self._run(-gyr[start::-1], acc[start::-1], q0, rate, kwargs)[1:][::-1]
            q = np.concatenate([back, forward])
        else:
            q = forward
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        self.orientations_ = q
        self.initial_orientation_ = q0
        self.still_window_ = (start, stop)
        self.still_window_found_ = found
        self.gyro_bias_rad_s_ = bias
        try:
            ahrs_version = metadata.version("ahrs")
        except metadata.PackageNotFoundError:  # pragma: no cover - ahrs is a dependency
            ahrs_version = "unknown"
        self.provenance_ = {
            "source": "ahrs",
            "filter": self.method,
            **{k: v for k, v in kwargs.items() if k != "frame"},
            "ahrs_version": ahrs_version,
            "sampling_rate_hz": float(rate),
            "initial_orientation": "tilt from mean accelerometer over samples "
                                   f"[{start}, {stop}) ({'still' if found else 'NOT still'}), heading 0",
            "earth_frame": "z up, heading arbitrary (0 at the still window)",
            "gyro_bias": bias_note,
        }
        return self


class DeviceOrientation(OrientationEstimator):
    """The orientation the Physilog itself estimated (raw files' ``Quat W..Z`` columns).

    ``run(recording)`` copies the recording's quaternions; ``provenance_['source'] = 'raw'``.
    """

    def run(self, recording) -> DeviceOrientation:
        self.orientations_ = np.asarray(recording.quaternions, dtype=float)
        self.provenance_ = {"source": "raw", "filter": "device (Physilog on-board fusion)",
                            "file": str(recording.path)}
        return self


def fusion_config_dict(config: FusionConfig = DEFAULT_FUSION_CONFIG) -> dict[str, Any]:
    """The config as a plain dict (for run records)."""
    return asdict(config)
