"""A tiny fixed run directory for the report tests (built on tests/test_learn/learn_rundir.py).

(Helpers live in a uniquely named module, as in tests/test_learn: several test folders have a
conftest.py.)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test_learn"))
from learn_rundir import make_run_dir  # noqa: E402


def make_report_run(root: Path) -> Path:
    """3 subjects x control/fatigue (learn_rundir's motions and torques), with the files a
    preprocessed and trained run has besides: run.json, summary.csv, trial.json, a metrics.json
    and fatigue-profile curves. Every number is fixed (seeded)."""
    run = make_run_dir(root, n_subjects=3, n_strides=12, seed=3)
    # stride tables: lengths and times that differ per subject and condition (fixed values)
    rng = np.random.default_rng(11)
    rows = []
    for k, sub in enumerate(("sub_01", "sub_02", "sub_03")):
        for cond in ("control", "fatigue"):
            folder = run / sub / f"st_{cond}"
            t = pd.read_csv(folder / "strides.csv")
            n = len(t)
            t["stride_lengths"] = np.round(1.30 - 0.06 * (cond == "fatigue") + 0.02 * k
                                           + rng.normal(0, 0.015, n), 4)
            t["clearances_max"] = np.round(0.10 - 0.008 * (cond == "fatigue") + rng.normal(0, 0.003, n), 4)
            t["clearances_min"] = np.round(0.015 + rng.normal(0, 0.002, n), 4)
            t.to_csv(folder / "strides.csv", index=False)
            (folder / "trial.json").write_text(json.dumps({
                "trial": {"subject": sub, "visit": "st", "condition": cond, "problems": []},
                "status": "ok",
                "stages": [{"stage": "events", "status": "ok", "message": "", "warnings":
                            (["2 strides near the end cut"] if (sub, cond) == ("sub_02", "fatigue") else [])}]}))
            rows.append({"subject": sub, "visit": "st", "condition": cond, "status": "ok",
                         "frames": 1500, "strides": n, "seconds": 1.0, "message": ""})
    pd.DataFrame(rows).to_csv(run / "summary.csv", index=False)
    (run / "run.json").write_text(json.dumps({
        "created_utc": "2026-01-01T00:00:00+00:00", "command": ["biofatigue", "preprocess", "DATA"],
        "config": {"pipeline": {"name": "duo_gait", "stages": {"events": {"uses": "foot_imu_events"}}}},
        "versions": {"python": "3.11", "biofatigue": "0.1.0"}, "dataset_root": str(root / "no_data"),
        "workers": 1}))
    (run / "models" / "id").mkdir(parents=True)
    (run / "models" / "id" / "metrics.json").write_text(json.dumps({
        "evaluated_on": "held-out subjects", "test_subjects": ["sub_03"], "r2_mean": 0.9,
        "r2": {"hip_flexion_r_moment": 0.95, "knee_angle_r_moment": 0.85},
        "rmse": {"hip_flexion_r_moment": 3.0, "knee_angle_r_moment": 1.0},
        "goal": {"r2_mean": ">= 0.9"},
        "training": {"epochs_run": 3, "history": [{"epoch": e, "train_loss": 1.0 / e, "val_loss": 1.2 / e}
                                                  for e in (1, 2, 3)]},
        "split": {"n_train": 10, "n_test": 4}}))
    prof = run / "models" / "fatigue_profile"
    prof.mkdir(parents=True)
    pct = np.arange(101)
    curves = [pd.DataFrame({"subject": sub, "coordinate": c, "stance_percent": pct,
                            "ratio": 1 + 0.1 * (i + 1) * np.sin(pct / 100 * np.pi * (j + 1))})
              for i, sub in enumerate(("sub_01", "sub_02", "sub_03"))
              for j, c in enumerate(("hip_flexion_r", "knee_angle_r", "ankle_angle_r"))]
    pd.concat(curves).to_csv(prof / "fatigue_profile_curves.csv", index=False)
    return run


def reference_from_run(trial_dir: Path, offset_s: float, stance_bias_s: float, path: Path,
                       optogait: bool) -> Path:
    """A reference of one trial made from its own strides: the clock shifted by ``offset_s``,
    stance times longer by ``stance_bias_s``; as an OptoGait export or a DUO-GAIT stride table."""
    t = pd.read_csv(trial_dir / "strides.csv")
    t = t[~t["turning_step"].astype(str).str.lower().isin(("true", "1"))]
    if not optogait:
        ref = t[["foot", "ic_times", "stride_times", "stance_times"]].copy()
        ref["ic_times"] += offset_s
        ref["stance_times"] += stance_bias_s
        ref.to_csv(path, index=False)
        return path
    rows = []
    for foot, code in (("left", "L"), ("right", "R")):
        g = t[t["foot"] == foot].sort_values("ic_times")
        ic = g["ic_times"].to_numpy()
        # OptoGait's stride of a contact is its IC to the next IC: add the last IC too
        ic = np.r_[ic, ic[-1] + g["stride_times"].iloc[-1]]
        st = np.r_[g["stance_times"].to_numpy(), g["stance_times"].iloc[-1]]
        rows += [{"L/R": code, "Split": x + offset_s, "TContact": s + stance_bias_s} for x, s in zip(ic, st)]
    o = pd.DataFrame(rows).sort_values("Split").reset_index(drop=True)
    o.insert(0, "#", np.arange(1, len(o) + 1))
    o.insert(0, "", np.arange(1, len(o) + 1))
    o.to_csv(path, index=False)
    return path


def make_evaluation(folder: Path) -> Path:
    """An evaluation folder as ``biofatigue evaluate`` writes one (a Markdown table, its CSV,
    summary.json and a figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True)
    (folder / "table_I.md").write_text(
        "# Table I: synthesized vs fatigued\n\n> synthetic data\n\n| row | MAE (deg) | r |\n"
        "|---|---:|---:|\n| I | **1.21** +- 0.01 | 0.98 |\n", encoding="utf-8")
    (folder / "table_I.csv").write_text("row,mae_deg,r\nI,1.21,0.98\n", encoding="utf-8")
    (folder / "summary.json").write_text(json.dumps({"pairs": 2, "mae_deg": {"mean": 1.21}}))
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(folder / "curves_table_I.png", dpi=50, metadata={"Software": None})
    plt.close(fig)
    return folder
