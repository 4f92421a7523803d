"""Gait events (IC, FO), stance/swing, strides and turns from a foot IMU or from kinematics.

Detectors (configured in the constructor, ``run(...)`` returns self, results in ``*_``):
:class:`ImuEventDetector` (foot IMU, after DUO-GAIT / Tunca et al. 2017: IC at the first
toes-down peak of the sagittal rate after heel strike, FO at the end of the push-off rotation)
and :class:`KinematicEventDetector` (model calcaneus/toe positions by forward kinematics; contact
while the foot's lowest point is within 5 mm of its stance level), and
:class:`RelativeEventDetector` (the feet relative to the pelvis, Zeni et al. 2008, for a motion
whose root does not travel, as IMU IK gives it). All give
``strides_``, the per-stride table with DUO-GAIT's columns plus ``foot`` (definitions in
:mod:`biofatigue.events._strides`); :func:`write_strides_csv` writes it atomically (the table's
columns, CSV form and outlier rules are in :mod:`biofatigue.core.strides`).
"""

from biofatigue.events._imu import ImuEventConfig, ImuEventDetector, detect_strides
from biofatigue.events._kinematic import (
    KinematicEventConfig,
    KinematicEventDetector,
    detect_strides_from_motion,
    foot_points_from_motion,
)
from biofatigue.events._relative import (
    ON_THE_SPOT_OUTLIERS,
    ROOT_AT_REST_M_S,
    RelativeEventConfig,
    RelativeEventDetector,
    detect_strides_relative,
    root_at_rest,
    walking_direction,
)
from biofatigue.core.strides import read_strides_csv, write_strides_csv
from biofatigue.events._strides import stride_table
from biofatigue.core.imu import heading_from_quaternions
from biofatigue.events.base import FEET, STRIDE_TABLE_COLUMNS, BaseEventDetector

__all__ = [
    "FEET",
    "ON_THE_SPOT_OUTLIERS",
    "ROOT_AT_REST_M_S",
    "STRIDE_TABLE_COLUMNS",
    "BaseEventDetector",
    "ImuEventConfig",
    "ImuEventDetector",
    "KinematicEventConfig",
    "KinematicEventDetector",
    "RelativeEventConfig",
    "RelativeEventDetector",
    "detect_strides",
    "detect_strides_from_motion",
    "detect_strides_relative",
    "foot_points_from_motion",
    "heading_from_quaternions",
    "read_strides_csv",
    "root_at_rest",
    "stride_table",
    "walking_direction",
    "write_strides_csv",
]
