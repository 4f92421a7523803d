"""Tilt error and heading drift of an orientation estimate against a reference orientation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from biofatigue.core.rotations import twist_angle_rad
from biofatigue.errors import ValidationError


@dataclass(frozen=True)
class OrientationErrorReport:
    """Errors of an estimated orientation vs a reference (both sensor -> z-up Earth, w-first).

    Attributes
    ----------
    tilt_error_deg
        (T,) angle between the estimated and the reference up direction seen from the sensor
        (independent of heading).
    heading_error_deg
        (T,) unwrapped rotation about Earth z of ``R_est R_ref^T`` (its swing-twist twist).
    tilt_rmse_deg, tilt_max_deg
        Summary of ``tilt_error_deg``.
    heading_offset_deg
        ``heading_error_deg[0]``: the constant heading difference (the estimate's heading is
        arbitrary; only its change is drift).
    heading_drift_deg_per_min
        Slope of a least-squares line through ``heading_error_deg`` over time.
    heading_change_deg
        Last minus first heading error.
    duration_s
        Time span covered.
    """

    tilt_error_deg: np.ndarray
    heading_error_deg: np.ndarray
    tilt_rmse_deg: float
    tilt_max_deg: float
    heading_offset_deg: float
    heading_drift_deg_per_min: float
    heading_change_deg: float
    duration_s: float

    def summary(self) -> dict[str, float]:
        """The scalar figures, for printing/recording."""
        return {
            "tilt_rmse_deg": self.tilt_rmse_deg,
            "tilt_max_deg": self.tilt_max_deg,
            "heading_offset_deg": self.heading_offset_deg,
            "heading_drift_deg_per_min": self.heading_drift_deg_per_min,
            "heading_change_deg": self.heading_change_deg,
            "duration_s": self.duration_s,
        }


def orientation_error(estimate, reference, sampling_rate_hz: float | None = None,
                      time_s=None) -> OrientationErrorReport:
    """Split the error of ``estimate`` vs ``reference`` into tilt and heading.

    Parameters
    ----------
    estimate, reference
        (T, 4) w-first quaternions, sensor frame to a z-up Earth frame.
    sampling_rate_hz, time_s
        Time base (one of them) for the drift rate.

    Returns
    -------
    OrientationErrorReport
    """
    est = np.asarray(estimate, dtype=float)
    ref = np.asarray(reference, dtype=float)
    if est.shape != ref.shape or est.ndim != 2 or est.shape[1] != 4:
        raise ValidationError("estimate and reference must both be (T, 4)", expected=ref.shape, actual=est.shape)
    n = len(est)
    if time_s is None:
        if not sampling_rate_hz:
            raise ValidationError("orientation_error needs sampling_rate_hz or time_s")
        time_s = np.arange(n) / float(sampling_rate_hz)
    time_s = np.asarray(time_s, dtype=float)
    r_est = Rotation.from_quat(est, scalar_first=True)
    r_ref = Rotation.from_quat(ref, scalar_first=True)
    up_est = r_est.inv().apply([0.0, 0.0, 1.0])
    up_ref = r_ref.inv().apply([0.0, 0.0, 1.0])
    cos = np.clip(np.sum(up_est * up_ref, axis=1), -1.0, 1.0)
    tilt = np.degrees(np.arccos(cos))
    q_err = (r_est * r_ref.inv()).as_quat(scalar_first=True)  # Earth-frame error
    twist = twist_angle_rad(q_err, "z")
    heading = np.unwrap((twist + np.pi) % (2.0 * np.pi) - np.pi)
    heading = np.degrees(heading)
    minutes = (time_s - time_s[0]) / 60.0
    slope = float(np.polyfit(minutes, heading, 1)[0]) if n >= 2 and minutes[-1] > 0 else 0.0
    return OrientationErrorReport(
        tilt_error_deg=tilt,
        heading_error_deg=heading,
        tilt_rmse_deg=float(np.sqrt(np.mean(tilt**2))),
        tilt_max_deg=float(tilt.max()),
        heading_offset_deg=float(heading[0]),
        heading_drift_deg_per_min=slope,
        heading_change_deg=float(heading[-1] - heading[0]),
        duration_s=float(time_s[-1] - time_s[0]),
    )
