"""Fatigue Tempo: encode stances into a 300-frame normalised domain and decode to any tempo.

See :mod:`biofatigue.tempo._grid` for the layout (stances, swings, lead/tail), the handling of
stances longer than the grid, the interpolation and angle unwrapping, and tempo transfer.
"""

from ._grid import TempoConfig, TempoMap, decode, encode, encode_stance_sets, encoded_length, grid_positions
from ._grid import __doc__ as _layout_doc
from ._profile import TempoProfile
from ._strides import foot_rows, read_foot_strides, stances_on_motion

__doc__ = (__doc__ or "") + "\n" + (_layout_doc or "")

__all__ = [
    "TempoConfig", "TempoMap", "TempoProfile", "decode", "encode", "encode_stance_sets", "encoded_length",
    "foot_rows", "grid_positions", "read_foot_strides", "stances_on_motion",
]
