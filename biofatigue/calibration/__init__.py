"""Orientation preparation and OpenSense calibration.

Sensor orientations are rotated from the sensors' Earth frame into OpenSim ground
(sensor-to-OpenSim rotation), heading-corrected (walking direction, or a base sensor's axis
projected on the horizontal plane), and the model's ``<body>_imu`` frames are calibrated with
OpenSim's IMUPlacer on the mean orientation over a static window. A later segment of one
continuous recording can first have each sensor's heading drift since the first segment removed
(``CalibrationConfig.drift_reference``).
"""

from biofatigue.calibration._calibrate import (
    DRIFT_LEFT_AS_IS,
    DRIFT_REFERENCES,
    HEADING_METHODS,
    PHYSILOG_SENSOR_TO_OPENSIM_RAD,
    CalibrationConfig,
    CalibrationResult,
    ImuCalibration,
)
from biofatigue.calibration._heading import (
    correction_for_heading,
    heading_from_base_axis,
    heading_of_vector,
    walking_heading,
)
from biofatigue.core.rotations import mean_quaternion
from biofatigue.calibration._static import check_window, detect_static_window

__all__ = [
    "DRIFT_LEFT_AS_IS",
    "DRIFT_REFERENCES",
    "HEADING_METHODS",
    "PHYSILOG_SENSOR_TO_OPENSIM_RAD",
    "CalibrationConfig",
    "CalibrationResult",
    "ImuCalibration",
    "check_window",
    "correction_for_heading",
    "detect_static_window",
    "heading_from_base_axis",
    "heading_of_vector",
    "mean_quaternion",
    "walking_heading",
]
