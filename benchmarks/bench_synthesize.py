"""Synthesis speed against the walk's own duration (``x real time``), on this machine's CPU.

    python benchmarks/bench_synthesize.py RUN_DIR [--source sub_01/st_control] [--minutes 1] [--repeat 3]

RUN_DIR: a trained run (``biofatigue demo``'s ``OUT/run``). Without ``--source`` a walk of
``--minutes`` is generated (the synthetic generator's true motion of one new subject, a foreign
``.mot`` with real pelvis translations) so that the figure is for a walk of that length. Reported,
per run, for the whole ``FatigueFusion.synthesize`` call and for its parts: the learned chain
(tempo encode, surrogate ID, CVAE, 3CC-lambda, FusionAE, surrogate FD, stance blending) and the
post-processing (tempo decode, model ranges, the model's forward kinematics of the feet for the
foot-skate measurement and fix). Model loading and file I/O are timed separately.

Measured on the 2-core VM (65-s walk, 8329 frames at 128 Hz), idle, the main job's run of
1c2f116, median of 5 per run: 0.567-0.599 s = 109-115x real time with one torch thread in four
of six runs, 0.813-0.858 s = 76-80x in the other two; 0.579 s = 112x with two. The VM's speed
varies up to 1.6x between runs of the same code; see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _walk(minutes: float, folder: Path) -> Path:
    from biofatigue.generator import CourseConfig, SynthConfig, generate_dataset

    cfg = SynthConfig(subjects=("sub_18",), minutes_per_condition=minutes, visits=("st",), seed=5,
                      course=CourseConfig(straight_length_m=(20.0, 25.0)))
    generate_dataset(folder / "walk", cfg, workers=1)
    return folder / "walk" / "truth" / "sub_18" / "st_control_coordinates.mot"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--source", default=None)
    ap.add_argument("--minutes", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", default="sub_02")
    ap.add_argument("--kinematic-weight", type=float, default=0.0,
                    help="the hybrid (with --no-cvae-correction: Table I's hybrid rows); the profile's "
                         "walks are read once before the timed runs, timed apart")
    ap.add_argument("--no-cvae-correction", action="store_true")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch CPU threads (1: the figure per core; `biofatigue synthesize` uses torch's default)")
    args = ap.parse_args()

    import torch

    from biofatigue.fatiguefusion import FatigueFusion, SynthesisConfig, load_source, source_model

    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        source = args.source or str(_walk(args.minutes, Path(tmp)))
        t_gen = time.perf_counter() - t
        t = time.perf_counter()
        ff = FatigueFusion(args.run_dir)
        t_load = time.perf_counter() - t
        t = time.perf_counter()
        src = load_source(source, run_dir=args.run_dir, mass_kg=None if args.source else 70.0,
                          height_cm=None if args.source else 175.0)
        model, _ = source_model(src)
        t_src = time.perf_counter() - t
        walk_s = float(src.time_s[-1] - src.time_s[0])
        cfg = SynthesisConfig(profiles=((args.profile, 1.0),), intensity=0.2, kinematic_weight=args.kinematic_weight,
                              cvae_correction=not args.no_cvae_correction)
        t = time.perf_counter()
        if cfg.kinematic_weight > 0:
            ff.kinematic_profile(args.profile)
        t_kin = time.perf_counter() - t
        totals, chains = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            res = ff.synthesize(src, cfg, model)
            totals.append(time.perf_counter() - t)
            chains.append(res.record["timing_s"]["chain"])
    tot, ch = float(np.median(totals)), float(np.median(chains))
    print(f"walk: {walk_s:.1f} s, {len(src.motion)} frames at {src.sampling_rate_hz:g} Hz "
          f"({'generated' if not args.source else args.source}; generation {t_gen:.1f} s)")
    print(f"model loading {t_load:.2f} s; reading the source, its model and events {t_src:.2f} s"
          + (f"; the profile's walks (kinematic change) {t_kin:.2f} s" if args.kinematic_weight > 0 else ""))
    print(f"settings: kinematic weight {cfg.kinematic_weight:g}, CVAE correction {cfg.cvae_correction}")
    print(f"synthesize (median of {args.repeat}): {tot:.3f} s = {walk_s / tot:.0f}x real time")
    print(f"  learned chain and blending: {ch:.3f} s = {walk_s / ch:.0f}x real time")
    print(f"  post-processing (tempo decode, ranges, forward kinematics of the feet, skate fix): {tot - ch:.3f} s")
    print("goal: >= 100x real time on the CPU")


if __name__ == "__main__":
    main()
