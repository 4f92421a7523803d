"""OpenSim file I/O: ``.mot``/``.sto`` numeric tables and OpenSense orientation tables.

Values read and written through OpenSim's tables and adapters, presented as pandas DataFrames
(time index in s, model coordinate names as columns) plus metadata; write -> read is bit-exact.
"""

from biofatigue.io._storage import (
    OrientationTable,
    Table,
    check_finite,
    data_line,
    read_orientations,
    read_table,
    to_degrees,
    to_radians,
    write_orientations,
    write_table,
)

__all__ = [
    "OrientationTable",
    "Table",
    "check_finite",
    "data_line",
    "read_orientations",
    "read_table",
    "to_degrees",
    "to_radians",
    "write_orientations",
    "write_table",
]
