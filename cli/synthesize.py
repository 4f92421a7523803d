"""``biofatigue synthesize``: a fatigued walk from a non-fatigued one (FatigueFusion)."""

from __future__ import annotations

from pathlib import Path

import click

from biofatigue.errors import ValidationError
from biofatigue.provenance import refuse_overwriting_inputs


@click.command("synthesize")
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("source")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The synthesized motion (.mot); <stem>_torques.sto, <stem>_model.osim and "
                   "<out>.run.json are written beside it.")
@click.option("--profile", "profile", required=True, metavar="LABEL[=W,...]",
              help="Spatial fatigue profile(s): a subject of the run (sub_05), or several with "
                   "fusion weights summing to 1 (sub_05=0.6,sub_07=0.4).")
@click.option("--progressive", is_flag=True,
              help="Fatigue grows over the motion: the weights move from the source's own "
                   "non-fatigued state to the profile(s).")
@click.option("--schedule", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Weights over time from a CSV (time_s, source, one column per profile label; "
                   "rows sum to 1) instead of --progressive.")
@click.option("--tempo", default="profile", show_default=True,
              help="Temporal profile: 'profile' (the fatigued stance timing of the profile with the "
                   "largest weight), 'source' (keep the source's timing), a subject label, or a "
                   "stride-table CSV (DUO-GAIT columns).")
@click.option("--intensity", type=float, default=0.2, show_default=True,
              help="Fatigue intensity FI in [0, 1]: the joints' torque capacity falls progressively "
                   "to 1 - FI over the motion (3CC-lambda; 0.2 = floor 80 %).")
@click.option("--no-fusion-ae", is_flag=True, help="Skip the FusionAE (weighted mean of the torques).")
@click.option("--no-intensity", is_flag=True, help="Skip the 3CC-lambda Fatigue Intensity module.")
@click.option("--no-tempo", is_flag=True, help="Keep the source's timing (same as --tempo source).")
@click.option("--no-cvae-correction", is_flag=True,
              help="CVAE: the profile label's fatigue profile applied to the source's torques alone, "
                   "without the decoder's correction from z (learned on that subject's own stances; "
                   "measured against true transfers in biofatigue evaluate).")
@click.option("--mode", type=click.Choice(["residual", "paper"]), default="residual", show_default=True,
              help="residual: the source plus FD(T') - FD(T'_nf) (the surrogates' own errors cancel); "
                   "paper: FD's output as the motion (the paper's chain).")
@click.option("--kinematic-weight", type=float, default=0.0, show_default=True,
              help="Share of the synthesized change taken from the profiles' own measured kinematic "
                   "fatigue change (mean fatigued minus non-fatigued stance in the run); the chain's "
                   "change has the rest. 0: the chain alone; 1: a kinematic offset transfer. "
                   "Measured in biofatigue evaluate (the hybrid rows).")
@click.option("--z", "z", type=click.Choice(["sample", "mean"]), default="sample", show_default=True,
              help="CVAE latent: drawn from N(0, I) with --seed, or its mean.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the CVAE's latent draw.")
@click.option("--model", "model", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="The subject's .osim (mass and height are read from it unless given); default: "
                   "the trial's model in a run, else the project's model scaled to --height-cm/--mass-kg.")
@click.option("--mass-kg", type=float, default=None, help="Body mass (kg).")
@click.option("--height-cm", type=float, default=None, help="Body height (cm).")
@click.option("--in-degrees", type=click.Choice(["yes", "no"]), default=None,
              help="For a .mot whose header lacks inDegrees: whether its angles are in degrees.")
@click.option("--no-skate-fix", is_flag=True, help="Leave the root path as the source's (foot skate "
                                                     "is still measured).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
def synthesize(run_dir: Path, source: str, out: Path, profile: str, progressive: bool, schedule: Path | None,
               tempo: str, intensity: float, no_fusion_ae: bool, no_intensity: bool, no_tempo: bool,
               no_cvae_correction: bool, mode: str, kinematic_weight: float, z: str, seed: int, model: Path | None, mass_kg: float | None,
               height_cm: float | None, in_degrees: str | None, no_skate_fix: bool, device: str) -> None:
    """Synthesize a fatigued version of a non-fatigued walk.

    RUN_DIR holds the trained models (biofatigue train). SOURCE is a trial folder of a run
    (sub_01/st_control, relative to RUN_DIR or absolute) or any OpenSim .mot on a
    Rajagopal-type model (give --mass-kg and --height-cm, or --model). The output is the whole
    motion, every frame of the source, in its coordinate names and units; it opens in the
    OpenSim GUI with the model written beside it.
    """
    import numpy as np  # lazy: --help imports every command module
    from biofatigue.fatiguefusion import FatigueFusion, SynthesisConfig, load_source, outputs_of, parse_profiles, source_model, write_outputs  # lazy: --help imports every command module

    for option, value, lo, hi, unit in (("--mass-kg", mass_kg, 10.0, 300.0, "kg"),
                                        ("--height-cm", height_cm, 50.0, 250.0, "cm")):
        if value is not None and not (np.isfinite(value) and lo <= value <= hi):
            raise ValidationError("body size out of range", column=option, expected=f"{lo:g}..{hi:g} {unit}",
                                  actual=value)
    if seed < 0:
        raise ValidationError("the seed must be >= 0", column="--seed", expected=">= 0", actual=seed)
    if out.suffix.lower() != ".mot":
        raise ValidationError("the synthesized motion must be a .mot file", path=out, expected=".mot",
                              actual=out.suffix or "no suffix")
    if progressive and schedule is not None:
        raise click.UsageError("--progressive and --schedule exclude each other")
    cfg = SynthesisConfig(profiles=parse_profiles(profile), progressive=progressive,
                          schedule=str(schedule) if schedule else None, tempo=tempo,
                          intensity=intensity, use_fusion_ae=not no_fusion_ae,
                          use_intensity=not no_intensity, use_tempo=not no_tempo,
                          cvae_correction=not no_cvae_correction, mode=mode, z=z,
                          kinematic_weight=kinematic_weight,
                          seed=seed, foot_skate_fix=not no_skate_fix)
    ff = FatigueFusion(run_dir, device=device)
    ff.check_labels(cfg.labels)
    if cfg.tempo not in ("profile", "source") and not cfg.tempo.lower().endswith(".csv"):
        ff._fatigue_trial(cfg.tempo)
    src = load_source(source, run_dir=run_dir, model=model, mass_kg=mass_kg, height_cm=height_cm,
                      in_degrees=None if in_degrees is None else in_degrees == "yes")
    refuse_overwriting_inputs(
        {"source motion": src.path, "model": src.model_path, "weight schedule": schedule,
         "tempo stride table": cfg.tempo if cfg.tempo.lower().endswith(".csv") else None},
        {f"output {p.name}": p for p in outputs_of(out, model)})
    osim_model, _ = source_model(src)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = ff.synthesize(src, cfg, osim_model)
    # the model the motion opens with goes beside it unless the user gave one (a run trial's
    # own model is copied, so that the folder of synthesized motions is self-contained)
    given = model
    paths = write_outputs(result, out, src, osim_model, given)
    rec = result.record
    click.echo(f"synthesized motion: {paths['motion']} ({rec['frames_output']} frames, "
               f"{rec['frames_output'] / rec['sampling_rate_hz']:.1f} s; source {rec['frames_source']} frames)")
    click.echo(f"  torques: {paths['torques']}")
    click.echo(f"  model:   {paths.get('model', given)}")
    click.echo(f"  record:  {paths['record']}")
    sk0, sk1 = rec["foot_skate_before_fix"], rec.get("foot_skate_after_fix")
    skate = f"foot skate {sk0['ratio']:.1%} before the fix" + (f", {sk1['ratio']:.1%} after" if sk1 else "")
    step = rec["largest_step_ratio"]
    click.echo(f"  {skate}; largest step {step['max']:.2f}x the source's ({step['coordinate']}); "
               f"tempo {rec['tempo_used']}")
    scaled = {lab: f for lab, f in rec["profile_scale"].items() if f != 1.0}
    if scaled:
        click.echo("  fatigue profiles scaled to the source's body size: "
                   + ", ".join(f"{lab} x{f:.2f}" for lab, f in scaled.items()))
    if rec["model_locked_kept"]:
        click.echo(f"  locked in the model, kept as the source's: {', '.join(rec['model_locked_kept'])}")
    if rec["coordinates_carried_over"]:
        click.echo(f"  carried over from the source: {len(rec['coordinates_carried_over'])} coordinates "
                   f"({', '.join(rec['coordinates_carried_over'][:4])}{', ...' if len(rec['coordinates_carried_over']) > 4 else ''})")
