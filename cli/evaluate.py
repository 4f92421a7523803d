"""``biofatigue evaluate``: the paper's Table I and Table II on a trained run."""

from __future__ import annotations

from pathlib import Path

import click

from biofatigue.errors import ValidationError


@click.command("evaluate")
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--truth", "truth", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="The synthetic tree's truth/ folder [default: <dataset_root>/truth from RUN_DIR/run.json].")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output folder [default: RUN_DIR/evaluation].")
@click.option("--seeds", default="0,1,2", show_default=True, help="Seeds of the CVAE's z draws (mean +- sd).")
@click.option("--visit", default="st", show_default=True, help="Visit of the source and reference walks.")
@click.option("--max-stances", type=int, default=20, show_default=True,
              help="Held-out source stances per subject.")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
def evaluate(run_dir: Path, truth: Path | None, out: Path | None, seeds: str, visit: str, max_stances: int,
             device: str) -> None:
    """Table I (every ordered subject pair: MAE and correlation against GT_A, GT_B and the true
    target, with baselines) and Table II (FID, Diversity of the ablations).

    Writes table_I.csv/.md, table_II.csv/.md, summary.json, compared/ (the arrays each figure was
    computed from) and figures into the output folder and prints the tables. On synthetic data
    only: these are not the paper's experiment on the real DUO-GAIT recordings.
    """
    from biofatigue.evaluation import EvaluationConfig, SYNTHETIC_NOTE, evaluate as run_evaluation, table_one_markdown, table_two_markdown  # lazy: --help imports every command module

    try:
        seed_list = tuple(int(s) for s in seeds.split(",") if s.strip())
    except ValueError:
        raise ValidationError("seeds must be integers", column="--seeds", expected="0,1,2", actual=seeds) from None
    if not seed_list or min(seed_list) < 0 or len(set(seed_list)) != len(seed_list):
        raise ValidationError("seeds must be distinct integers >= 0", column="--seeds", expected="0,1,2",
                              actual=seeds)
    if max_stances < 1:
        raise ValidationError("at least one source stance per subject", column="--max-stances",
                              expected=">= 1", actual=max_stances)
    result = run_evaluation(run_dir, truth, out, EvaluationConfig(seeds=seed_list, visit=visit,
                                                                  max_stances_per_subject=max_stances),
                            device=device)
    click.echo(f"\n{SYNTHETIC_NOTE}\n")
    click.echo("Table I (MAE in degrees; mean +- sd over seeds):\n" + table_one_markdown(result["table_I"]))
    click.echo("Table II:\n" + table_two_markdown(result["table_II"]))
    s = result["summary"]
    click.echo(f"true target: best FatigueFusion row {s['true_target_best_fatiguefusion_row']} MAE "
               f"{s['true_target_mae_best_fatiguefusion']:.2f} deg (beats every baseline: "
               f"{s['true_target_best_beats_every_baseline']}), fatigue-effect r {s['effect_r_best_row']:.2f}")
    vs = s["true_target_best_vs_best_baseline"]
    lo, hi = vs["bootstrap_95_over_source_subjects_deg"]
    click.echo(f"  against {vs['baseline']}: {vs['mean_difference_deg']:+.3f} deg (95 % bootstrap over the source "
               f"subjects {lo:+.3f} .. {hi:+.3f}), "
               f"below it in {vs['share_of_pairs_below']:.0%} of {vs['n_pairs']} pairs")
    click.echo(f"true effect: best FatigueFusion row {s['effect_mae_best_fatiguefusion_row']} MAE "
               f"{s['effect_mae_best_fatiguefusion']:.2f} deg (identity: "
               f"{s['effect_mae_baselines'].get('baseline_identity', float('nan')):.2f}; beats every baseline: "
               f"{s['effect_mae_best_beats_every_baseline']})")
    click.echo(f"evaluation written to {result['paths']['summary'].parent}")
