"""DUO-GAIT data: Physilog raw exports and interim cut files (read and write), orientation from
the device or from gyroscope + accelerometer fusion (``ahrs``), a cheap index of a dataset tree,
and conversion of a subject folder to an OpenSense orientation file.

All samples are SI after reading (rad/s, m/s^2, s); quaternions are w-first, sensor frame to a
z-up Earth frame.
"""

from biofatigue.datasets._fusion import (
    DEFAULT_FUSION_CONFIG,
    FUSION_METHODS,
    DeviceOrientation,
    FusionConfig,
    OrientationFusion,
    estimate_gyro_bias,
    find_still_window,
)
from biofatigue.datasets._index import (
    INDEX_COLUMNS,
    PHYSIOLOGY_COLUMNS,
    SUBJECT_INFO_COLUMNS,
    dataset_root_of_segment,
    index_dataset,
    raw_folder,
    read_subject_info,
    segment_folder,
    sensor_file_stats,
    summarize_index,
)
from biofatigue.datasets._interim import (
    DEFAULT_INTERIM_FORMAT,
    INTERIM_HEADER,
    InterimFormat,
    is_interim_file,
    read_interim,
    write_interim,
)
from biofatigue.datasets._opensense import (
    ORIENTATION_SOURCES,
    SensorOrientations,
    convert_orientations,
    device_orientation_for_segment,
    parse_labels,
    raw_counterpart,
    read_sensor_file,
    sensor_orientations,
)
from biofatigue.datasets._orientation_error import OrientationErrorReport, orientation_error
from biofatigue.datasets._physilog import (
    DEFAULT_PHYSILOG_FORMAT,
    PhysilogFormat,
    read_physilog,
    read_physilog_header,
    write_physilog,
)
from biofatigue.datasets._recording import (
    DEFAULT_READ_CONFIG,
    PRESSURE_COLUMN,
    TEMPERATURE_COLUMN,
    ReadConfig,
    Repair,
    SensorRecording,
)
from biofatigue.datasets.base import OrientationEstimator

__all__ = [
    "DEFAULT_FUSION_CONFIG", "DEFAULT_INTERIM_FORMAT", "DEFAULT_PHYSILOG_FORMAT", "DEFAULT_READ_CONFIG",
    "FUSION_METHODS", "INDEX_COLUMNS", "INTERIM_HEADER", "ORIENTATION_SOURCES", "PHYSIOLOGY_COLUMNS",
    "PRESSURE_COLUMN", "SUBJECT_INFO_COLUMNS", "TEMPERATURE_COLUMN",
    "DeviceOrientation", "FusionConfig", "InterimFormat", "OrientationErrorReport", "OrientationEstimator",
    "OrientationFusion", "PhysilogFormat", "ReadConfig", "Repair", "SensorOrientations", "SensorRecording",
    "convert_orientations", "dataset_root_of_segment", "device_orientation_for_segment", "estimate_gyro_bias", "find_still_window", "index_dataset",
    "is_interim_file", "orientation_error", "parse_labels", "raw_counterpart", "raw_folder", "read_interim",
    "read_physilog", "read_physilog_header", "read_sensor_file", "read_subject_info", "sensor_file_stats",
    "segment_folder", "sensor_orientations", "summarize_index", "write_interim", "write_physilog",
]
