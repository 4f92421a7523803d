"""From DUO-GAIT IMU files to joint angles, gait events and torques, checked against truth.

Run: python examples/imu_to_torques.py [OUT_DIR]

1. Generates a small synthetic DUO-GAIT tree (one subject, a few seconds of walking per
   condition) whose true joint angles, events and torques are known.
2. Runs the declared preprocessing pipeline (pipelines/duo_gait.toml): calibration, thigh-less
   OpenSense IK, foot-IMU gait events, OpenSim inverse dynamics.
3. Compares the IK joint angles with the truth and prints the RMSE per coordinate.
4. Applies the Fatigue Intensity module (3CC-lambda, FI = 30 %) to the torques and
   stance-normalises the motion with Fatigue Tempo (300 frames per stance, exact round trip).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from biofatigue import intensity, tempo
from biofatigue.consts import DEFAULT_JOINT_COORDINATES
from biofatigue.events import read_strides_csv
from biofatigue.io import read_table, write_table
from biofatigue.pipeline import Preprocess
from biofatigue.generator import SynthConfig, generate_dataset


def main(out_dir: Path, minutes: float = 0.1) -> dict:
    root = generate_dataset(out_dir / "data", SynthConfig(subjects=("sub_01",), visits=("st",),
                                                           minutes_per_condition=minutes, seed=7))
    run = Preprocess("duo_gait").run(root, out_dir / "run")
    print(run.summary_[["subject", "visit", "condition", "status"]].to_string(index=False))
    trial = out_dir / "run" / "sub_01" / "st_control"

    ik = read_table(trial / "ik.mot").data
    truth = read_table(root / "truth" / "sub_01" / "st_control_coordinates.mot").data
    truth = truth.reindex(ik.index, method="nearest", tolerance=1e-6)
    rmse = {c: float(np.sqrt(np.nanmean((ik[c] - truth[c]) ** 2))) for c in DEFAULT_JOINT_COORDINATES}
    print("IK RMSE vs truth (deg): " + ", ".join(f"{c} {v:.2f}" for c, v in rmse.items()))

    torques = read_table(trial / "id.sto").data
    fatigued = intensity.apply(torques, level=0.3)
    write_table(trial / "id_fatigued_30.sto", fatigued, in_degrees=False,
                header="example: 3CC-lambda, FI 30 percent")
    knee = "knee_angle_r_moment"
    ratio = float(np.abs(fatigued[knee]).sum() / np.abs(torques[knee]).sum())
    print(f"knee moment after FI = 30 %: {ratio:.3f} of the non-fatigued magnitude")

    strides = read_strides_csv(trial / "strides.csv")
    right = strides[(strides["foot"] == "right") & ~strides["is_outlier"]]
    start = ik.index[0]
    rate = 1.0 / float(np.median(np.diff(ik.index)))
    stances = [(int(round((ic - start) * rate)), int(round((fo - start) * rate)))
               for ic, fo in zip(right["ic_times"], right["fo_times"])]
    stances = [(a, b) for a, b in stances if 0 <= a < b <= len(ik)]
    encoded, tempo_map = tempo.encode(ik[list(DEFAULT_JOINT_COORDINATES)], stances)
    decoded = tempo.decode(encoded, tempo_map)
    err = float(np.max(np.abs(decoded.to_numpy() - ik[list(DEFAULT_JOINT_COORDINATES)].to_numpy())))
    print(f"Fatigue Tempo: {len(stances)} stances -> {len(encoded)} frames; round-trip error {err:.1e}")
    return {"rmse_deg": rmse, "knee_ratio": ratio, "tempo_error": err, "n_stances": len(stances),
            "status": list(run.summary_["status"])}


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="biofatigue_"))
    main(out)
