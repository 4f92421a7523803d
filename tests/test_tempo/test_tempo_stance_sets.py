"""Fatigue Tempo: the stances alone, as encode() gives them."""

from __future__ import annotations

import numpy as np


def test_encode_stance_sets_are_the_stance_slices_of_encode_to_the_bit():
    """Both feet's stances from one spline: every value that of encode()'s stance slices, for
    a stance longer than the grid, wrapped angle columns and the linear method too."""
    import pandas as pd

    from biofatigue.tempo import encode, encode_stance_sets

    rng = np.random.default_rng(3)
    t = np.arange(900)
    data = pd.DataFrame({"hip_rotation_r": (170.0 + 30 * np.sin(t / 40.0) + 180.0) % 360.0 - 180.0,
                         "knee_angle_r": 40 * np.sin(t / 25.0) + rng.normal(0, 0.2, len(t)),
                         "pelvis_tx": np.cumsum(rng.normal(0.01, 0.001, len(t)))})
    right = [(10, 90), (150, 480), (520, 600)]       # the second longer than a 300-frame grid
    left = [(60, 130), (300, 380), (700, 899)]
    for method in ("cubic", "linear"):
        sets = encode_stance_sets(data, [right, left], 300, method=method)
        for stances, got in zip((right, left), sets):
            enc, tmap = encode(data, stances, 300, method=method)
            expect = np.stack([enc.to_numpy()[s] for s in tmap.encoded_stance_slices()])
            assert got.shape == (len(stances), 300, 3)
            np.testing.assert_array_equal(got, expect)
