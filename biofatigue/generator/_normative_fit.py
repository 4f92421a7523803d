"""Development step: fit the normative gait cycle (Fourier series) from one real walking trial.

Run once by a developer; the result is ``biofatigue/generator/data/normative_gait.json`` (shipped).
The input trial itself is never copied into the project, only the fitted coefficients::

    python -m biofatigue.generator._normative_fit ../shared/reference/gait2354_subject01_walk1_ik.mot

Method. The trial holds about one cycle of marker-based IK (gait2354 coordinate names, degrees,
60 Hz). The stride period is the one that minimises the residual of a joint least-squares Fourier
fit over all leg and pelvis coordinates. Initial contact (IC) of each leg is 0.05 cycles after the knee's
terminal-swing extension minimum (where the heel reaches the ground on the Rajagopal model). Leg curves are expressed in their own leg's phase (0 = that
leg's IC); pelvis and lumbar curves in the right leg's phase. Sign conventions are converted to
the Rajagopal model: gait2354 knee flexion is negative, Rajagopal's positive. Coordinates the
trial holds locked (subtalar, mtp) and the gait2354 lumbar offset (its torso is defined ~20 deg
flexed relative to Rajagopal's) are replaced by zero-mean values: only their cyclic part is kept.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

N_HARMONICS = 8
#: heel contact follows the knee's terminal-swing extension minimum: on the Rajagopal model
#: posed with this trial, the leading heel reaches the trailing foot's height 0.04-0.06 cycles
#: after it (measured with biofatigue.model.frame_kinematics)
IC_AFTER_KNEE_EXTENSION_CYCLES = 0.05
_PERIOD_GRID_S = np.arange(1.0, 1.4, 0.0025)
_LEG = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle", "subtalar_angle")
_TRUNK = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "lumbar_extension", "lumbar_bending",
          "lumbar_rotation")
#: Rajagopal = sign * gait2354
_SIGN = {"knee_angle": -1.0}
#: only the cyclic part is kept (locked in the trial, or a model-specific offset)
_ZERO_MEAN = ("subtalar_angle", "lumbar_extension", "pelvis_rotation", "lumbar_rotation")


def _read_mot(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader") + 1
    names = lines[start].split()
    data = np.array([[float(v) for v in line.split()] for line in lines[start + 1:] if line.strip()])
    return names, data


def _design(phase: np.ndarray, n: int) -> np.ndarray:
    cols = [np.ones_like(phase)]
    for k in range(1, n + 1):
        cols += [np.cos(2 * np.pi * k * phase), np.sin(2 * np.pi * k * phase)]
    return np.column_stack(cols)


def fit_normative_gait(mot_path: str | Path, n_harmonics: int = N_HARMONICS) -> dict:
    """Fit the Fourier coefficients of one gait cycle; returns the JSON-ready dictionary."""
    names, data = _read_mot(Path(mot_path))
    col = {n: data[:, i] for i, n in enumerate(names)}
    t = col["time"]
    fit_names = [f"{c}_{s}" for c in _LEG for s in "rl" if c != "subtalar_angle"] + list(_TRUNK[:3])
    X = np.column_stack([col[n] for n in fit_names])
    residuals = []
    for period in _PERIOD_GRID_S:
        A = _design(t / period, n_harmonics)
        coef = np.linalg.lstsq(A, X, rcond=None)[0]
        residuals.append(np.sqrt(np.mean((A @ coef - X) ** 2)))
    period_s = float(_PERIOD_GRID_S[int(np.argmin(residuals))])

    # IC: knee extension minimum (gait2354 knee is negative in flexion -> maximum of the value)
    fine_t = np.linspace(t[0], t[0] + period_s, 2000, endpoint=False)
    ic_s = {}
    for side in "rl":
        c = np.linalg.lstsq(_design(t / period_s, n_harmonics), col[f"knee_angle_{side}"], rcond=None)[0]
        knee_min_s = float(fine_t[np.argmax(_design(fine_t / period_s, n_harmonics) @ c)])
        ic_s[side] = knee_min_s + IC_AFTER_KNEE_EXTENSION_CYCLES * period_s
    coords = {}
    for base in _LEG:
        for side in "rl":
            coords[f"{base}_{side}"] = (base, side)
    for name in _TRUNK:
        coords[name] = (name, "r")
    curves = {}
    rms = {}
    for name, (base, side) in coords.items():
        y = _SIGN.get(base, 1.0) * col[name]
        phase = (t - ic_s[side]) / period_s
        A = _design(phase, n_harmonics)
        c = np.linalg.lstsq(A, y, rcond=None)[0]
        rms[name] = float(np.sqrt(np.mean((A @ c - y) ** 2)))
        if base in _ZERO_MEAN:
            c[0] = 0.0
        curves[name] = {"a0": round(float(c[0]), 5),
                        "a": [round(float(v), 5) for v in c[1::2]],
                        "b": [round(float(v), 5) for v in c[2::2]]}
    left_ic_phase = ((ic_s["l"] - ic_s["r"]) / period_s) % 1.0
    return {
        "format": "biofatigue-normative-gait",
        "format_version": 1,
        "source": ("Fourier fit (biofatigue/generator/_normative_fit.py) of one gait cycle of "
                   "marker-based IK: OpenSim example gait2354_subject01_walk1_ik.mot (60 Hz, "
                   "gait2354 names mapped to Rajagopal names; knee sign flipped; subtalar, "
                   "lumbar extension and rotation offsets and pelvis heading mean removed)"),
        "units": "degrees",
        "model": "f(phase) = a0 + sum_k a[k-1] cos(2 pi k phase) + b[k-1] sin(2 pi k phase)",
        "phase": ("leg coordinates (*_r, *_l): that leg's own gait phase, 0 = its initial contact; "
                  "pelvis and lumbar coordinates: right-leg phase"),
        "n_harmonics": n_harmonics,
        "stride_time_s": round(period_s, 4),
        "ic_definition": (f"{IC_AFTER_KNEE_EXTENSION_CYCLES} cycles after the knee's terminal-swing "
                          "extension minimum (heel contact on the Rajagopal model)"),
        "foot_off_phase": 0.6,
        "foot_off_phase_note": "conventional 60 % stance (trial has no force plates)",
        "left_ic_phase": round(float(left_ic_phase), 4),
        "fit_rms_deg": {k: round(v, 3) for k, v in rms.items()},
        "curves": curves,
    }


def main(argv: list[str]) -> int:
    out = Path(__file__).with_name("data") / "normative_gait.json"
    result = fit_normative_gait(argv[0])
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}: period {result['stride_time_s']} s, left IC at phase {result['left_ic_phase']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
