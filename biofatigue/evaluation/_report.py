"""Writing an evaluation: tables (CSV, Markdown), the compared arrays, figures, run record."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from biofatigue.evaluation._columns import ANGLE_COLUMNS, SYNTHETIC_NOTE
from biofatigue.provenance import atomic_path, write_json_atomic, write_run_record, write_text_atomic

#: Coordinates drawn in the curve figures.
FIGURE_COORDINATES: tuple[str, ...] = ("hip_flexion_r", "hip_adduction_r", "knee_angle_r", "ankle_angle_r",
                                       "lumbar_extension", "lumbar_bending")


def _fmt(mean: float, sd: float, digits: int = 2) -> str:
    if not np.isfinite(mean):
        return "nan"
    return f"{mean:.{digits}f} +- {sd:.{digits}f}" if sd > 0 else f"{mean:.{digits}f}"


def table_one_markdown(table: pd.DataFrame) -> str:
    """Table I as Markdown (mean +- sd over seeds)."""
    head = ("| row | FSF | FTF | FI | mode | MAE GT_A (deg) | r GT_A | MAE GT_B (deg) | r GT_B | "
            "MAE true target (deg) | r true target | MAE true effect (deg) | fatigue-effect r | closer to GT_B |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for _, r in table.iterrows():
        name = f"{r['experiment']}" if r["kind"] == "FatigueFusion" else f"{r['kind']}: {r['experiment']}"
        lines.append("| " + " | ".join([
            name, str(r["fsf"]), str(r["ftf"]), f"{100 * r['fi']:.0f} %", str(r["mode"]),
            _fmt(r["mae_gt_a_mean"], r["mae_gt_a_sd"]), _fmt(r["r_gt_a_mean"], r["r_gt_a_sd"]),
            _fmt(r["mae_gt_b_mean"], r["mae_gt_b_sd"]), _fmt(r["r_gt_b_mean"], r["r_gt_b_sd"]),
            _fmt(r["mae_true_mean"], r["mae_true_sd"]), _fmt(r["r_true_mean"], r["r_true_sd"]),
            _fmt(r.get("mae_effect_mean", np.nan), r.get("mae_effect_sd", 0.0)),
            _fmt(r["effect_r_mean"], r["effect_r_sd"]), f"{100 * r['share_closer_to_gt_b']:.0f} %"]) + " |")
    return head + "\n".join(lines) + "\n"


def table_two_markdown(table: pd.DataFrame) -> str:
    """Table II as Markdown."""
    head = "| version | CVAE | AE | 3CC | Tempo | mode | FID | Diversity |\n|---|---|---|---|---|---|---|---|\n"
    lines = [f"| {r['version']} | {r['cvae']} | {r['ae']} | {r['3cc']} | {r['tempo']} | {r['mode']} | "
             f"{r['fid']:.3f} | {r['diversity']:.3f} |" for _, r in table.iterrows()]
    return head + "\n".join(lines) + "\n"


def write_evaluation(out: Path, table1: pd.DataFrame, table2: pd.DataFrame, per_pair: pd.DataFrame,
                     arrays: dict, summary: dict, cfg: Any, run_dir: Path, truth: Path, sources: dict,
                     gt: dict, true_t: dict) -> dict[str, Path]:
    """Write everything :func:`biofatigue.evaluation.evaluate` computed into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for name, table in (("table_I", table1), ("table_II", table2), ("table_I_per_pair", per_pair)):
        with atomic_path(out / f"{name}.csv") as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
        paths[name] = out / f"{name}.csv"
    note = f"> {SYNTHETIC_NOTE}\n\n"
    write_text_atomic(out / "table_I.md", "# Table I: synthesized vs ground-truth fatigued motions\n\n" + note
                      + "Mean stance (101 points, joint angles in degrees) of A's held-out non-fatigued stances "
                        "after synthesis, against A's and B's fatigued walks (GT_A, GT_B, from the run) and the "
                        "true target (A's walk with the profile subject's fatigue, from the generator). "
                        "MAE true effect: the synthesized change (synthesized minus source) against the true "
                        "change (true target minus A's true non-fatigued walk), i.e. the error against the true "
                        "target seen from the source, without the source's own IK error that the MAE to the true "
                        "target carries (its floor is the reference row's). "
                        "Mean +- sd over seeds; every ordered pair (A, B != A). Modes: paper (FD's output is the "
                        "motion), residual (the source plus FD(T') - FD(T'_nf)), residual, profile only (without "
                        "the CVAE decoder's correction), hybrid (that variant's change mixed "
                        f"{1 - cfg.kinematic_weight:g} : {cfg.kinematic_weight:g} with the profile subject's "
                        "measured kinematic fatigue change, its mean fatigued minus non-fatigued stance in the "
                        "run: `biofatigue synthesize --no-cvae-correction --kinematic-weight "
                        f"{cfg.kinematic_weight:g}`).\n\n" + table_one_markdown(table1))
    write_text_atomic(out / "table_II.md", "# Table II: ablation (FID, Diversity)\n\n" + note
                      + "FID and Diversity in a motion-feature space trained on the run's real stances, "
                        "against the run's fatigued stances (ground truth: one half against the other). "
                        "Every synthesized set starts from the held-out non-fatigued source stances "
                        "(source stances: those stances as given), so its Diversity is bounded by theirs; the "
                        "reference row adds the true fatigue effect of every profile subject to them (what a "
                        "faithful synthesis from those stances reaches). "
                        "Modes: paper (FD's output is the motion), residual (the source plus FD(T') - FD(T'_nf)), "
                        "hybrid (the residual change mixed "
                        f"{1 - cfg.kinematic_weight:g} : {cfg.kinematic_weight:g} with the profile subject's "
                        "measured kinematic fatigue change, `--kinematic-weight "
                        f"{cfg.kinematic_weight:g}`; that change is taken from the same real fatigued stances "
                        "the FID is measured against).\n\n"
                      + table_two_markdown(table2))
    paths["table_I_md"], paths["table_II_md"] = out / "table_I.md", out / "table_II.md"
    # the arrays compared: per row the synthesized mean stances of every pair and seed; the
    # references once per pair (references.npz)
    cols = np.array(ANGLE_COLUMNS)
    folder = out / "compared" / "table_I"
    folder.mkdir(parents=True, exist_ok=True)
    pair_keys = sorted({(a, b) for _, a, b in arrays})
    first = {}
    for (row, a, b), arr in arrays.items():
        first.setdefault((a, b), arr)
    refs = {k: np.stack([first[p][k] for p in pair_keys]) for k in ("source", "gt_a", "gt_b", "true_control_a")}
    with atomic_path(folder / "references.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, columns=cols, pairs=np.array([f"{a}__{b}" for a, b in pair_keys]), **refs)
    for row in dict.fromkeys(r for r, _, _ in arrays):
        keys = [p for p in pair_keys if (row, *p) in arrays]
        data = {"synthesized": np.stack([arrays[(row, *p)]["synthesized"] for p in keys]),
                "seeds": arrays[(row, *keys[0])]["seeds"],
                "true_target": np.stack([arrays[(row, *p)]["true_target"] for p in keys]),
                "source": np.stack([arrays[(row, *p)]["source"] for p in keys])}
        with atomic_path(folder / f"{row}.npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, columns=cols, pairs=np.array([f"{a}__{b}" for a, b in keys]), **data)
    write_text_atomic(folder / "README.txt",
                      "Arrays each Table I figure was computed from (numpy .npz; 101 points of the stance x the "
                      "joint-angle columns, degrees).\n<row>.npz: pairs (A__B), seeds, synthesized (pair, seed, "
                      "point, column): the mean synthesized stance of A's held-out stances; source: A's mean "
                      "held-out non-fatigued stance; true_target: A's walk with the profile subject's fatigue "
                      "(generator's truth; A's own true fatigued walk for FSF -> A rows).\nreferences.npz: per "
                      "pair gt_a, gt_b (the run's mean fatigued stances of A and B), source, true_control_a (A's "
                      "true non-fatigued walk).\n")
    paths["compared"] = out / "compared"
    write_json_atomic(out / "summary.json", summary)
    paths["summary"] = out / "summary.json"
    paths["curves_figure"] = curves_figure(out / "curves_table_I.png", arrays, cols)
    write_run_record(out, {"command": "evaluate", "run_dir": str(run_dir), "truth_root": str(truth),
                           **dataclasses.asdict(cfg)}, seed=list(cfg.seeds)[0], name="evaluation.run.json",
                     note=SYNTHETIC_NOTE)
    return paths


def curves_figure(path: Path, arrays: dict, columns: np.ndarray) -> Path:
    """Joint-angle curves over the stance of one pair: synthesized (both modes, mean +- sd over
    seeds) vs GT_A, GT_B and the true target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in arrays if k[0] == "V_residual"]
    if not keys:
        return path
    _, a, b = keys[0]
    res, pap = arrays[("V_residual", a, b)], arrays.get(("V_paper", a, b))
    names = [c for c in FIGURE_COORDINATES if c in list(columns)]
    fig, axes = plt.subplots(2, 3, figsize=(11, 6), sharex=True)
    x = np.linspace(0, 100, res["source"].shape[0])
    for ax, name in zip(axes.ravel(), names):
        j = list(columns).index(name)
        ax.plot(x, res["source"][:, j], color="0.5", lw=1, label=f"source ({a} non-fatigued)")
        ax.plot(x, res["gt_a"][:, j], color="tab:blue", lw=1.2, label=f"GT_A ({a} fatigued)")
        ax.plot(x, res["gt_b"][:, j], color="tab:green", lw=1.2, label=f"GT_B ({b} fatigued)")
        ax.plot(x, res["true_target"][:, j], "k--", lw=1.2, label=f"true target ({a} with {b}'s fatigue)")
        for arr, color, lab in ((res, "tab:red", "synthesized, residual"), (pap, "tab:orange", "synthesized, paper")):
            if arr is None:
                continue
            m, s = arr["synthesized"][:, :, j].mean(axis=0), arr["synthesized"][:, :, j].std(axis=0)
            ax.plot(x, m, color=color, lw=1.5, label=lab)
            ax.fill_between(x, m - s, m + s, color=color, alpha=0.25)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("% stance")
        ax.set_ylabel("deg")
    axes.ravel()[0].legend(fontsize=6, loc="best")
    fig.suptitle(f"Experiment V (FSF -> B, FTF -> B): {a} synthesized with {b}'s fatigue (synthetic data)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def progressive_figure(path: Path, source: pd.DataFrame, synthesized: pd.DataFrame, weights_time_s: np.ndarray,
                       weights: np.ndarray, labels: list[str], title: str) -> Path:
    """A progressive synthesis over time: a few coordinates of the source and the synthesized
    motion, and the fusion weights of the stances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [c for c in ("knee_angle_r", "hip_adduction_r", "lumbar_bending") if c in source.columns]
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(10, 2.0 * (len(names) + 1)), sharex=True)
    for ax, name in zip(axes, names):
        ax.plot(source.index, source[name], color="0.5", lw=0.8, label="source (non-fatigued)")
        ax.plot(synthesized.index, synthesized[name], color="tab:red", lw=0.8, label="synthesized")
        ax.set_ylabel(f"{name}\n(deg)", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    for j, lab in enumerate(labels):
        axes[-1].plot(weights_time_s, weights[:, j], marker=".", lw=1, label=lab)
    axes[-1].set_ylabel("fusion weight", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[-1].legend(fontsize=7, loc="center right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
