"""The shipped normative gait cycle reproduces the trial it was fitted on."""

from __future__ import annotations

import numpy as np

from biofatigue.generator import load_normative_gait
from biofatigue.generator._normative_fit import fit_normative_gait


def test_shipped_coefficients_match_a_fresh_fit(reference_gait_path):
    fresh = fit_normative_gait(reference_gait_path)
    shipped = load_normative_gait()
    assert abs(fresh["stride_time_s"] - shipped.stride_time_s) < 1e-9
    phase = np.linspace(0, 1, 101)
    for name, c in fresh["curves"].items():
        a, b = np.asarray(c["a"]), np.asarray(c["b"])
        k = np.arange(1, a.size + 1)
        y = np.cos(2 * np.pi * phase[:, None] * k) @ a + np.sin(2 * np.pi * phase[:, None] * k) @ b
        np.testing.assert_allclose(shipped.evaluate(name, phase), y, atol=1e-3)
    assert max(fresh["fit_rms_deg"].values()) < 0.5      # 8 harmonics fit the trial closely


def test_normative_curves_are_plausible():
    g = load_normative_gait()
    phase = np.linspace(0, 1, 200, endpoint=False)
    knee = g.mean("knee_angle_r") + g.evaluate("knee_angle_r", phase)
    hip = g.mean("hip_flexion_r") + g.evaluate("hip_flexion_r", phase)
    assert 55 < knee.max() < 75 and knee.min() < 10          # swing flexion peak, near-extension
    assert 35 < np.ptp(hip) < 50                             # hip range of walking
    assert 0.6 < phase[np.argmax(knee)] < 0.8                # knee peak in swing
    assert 0.45 < g.left_ic_phase < 0.55
