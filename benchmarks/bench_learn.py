"""Learned stages: training time of the whole set, and surrogate ID speed against OpenSim ID.

1. ``train``: wall time of ``biofatigue.learn.train_models`` for the four models on RUN_DIR with a
   configuration (default ``pipelines/train.toml``; ``--epochs`` caps every model), per model,
   plus the headline metrics. Goal: <= 5 min for the demo preset on this CPU.
2. ``speed``: the surrogate ID (the trained ``RUN_DIR/models/id`` if present, else an untrained
   network of the configured size: inference cost does not depend on the weights) against
   OpenSim's ``InverseDynamicsSolver`` (``biofatigue.dynamics.InverseDynamics`` on
   ``biofatigue.model.load_model()``) on the same frames: the run's Tempo-normalised stances,
   concatenated. Reported: frames/s of the surrogate (batched, no autograd) and of the OpenSim
   solver loop alone and of the whole ID call. Goal: >= 100x.
3. ``--learning-curve 2,4,6``: the surrogate ID trained on the first N training subjects
   (``[data] max_train_subjects``), each time scored on the same held-out subjects: how its
   accuracy grows with the number of subjects. Trains in a temporary copy of RUN_DIR's layout
   (links to its trial folders), so RUN_DIR/models is left alone; skips 1. and 2.

Usage::

    /work/venv/bin/python benchmarks/bench_learn.py RUN_DIR [--config pipelines/train.toml]
        [--epochs N] [--threads 1] [--skip-train] [--max-stances 200] [--learning-curve 2,4,6]

Training writes RUN_DIR/models/ (as ``biofatigue train`` does).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def bench_train(run_dir: Path, cfg) -> dict:
    from biofatigue.learn import MODEL_NAMES, train_models

    times, heads = {}, {}
    t_all = time.perf_counter()
    for name in MODEL_NAMES:
        t0 = time.perf_counter()
        out = train_models(run_dir, cfg, [name])
        times[name] = time.perf_counter() - t0
        m = json.loads((out[name] / "metrics.json").read_text())
        heads[name] = {k: m[k] for k in ("r2_mean", "rmse_deg_mean", "rmse_deg_max",
                                         "conditioning_accuracy", "active_latent_dims",
                                         "output_variance_ratio") if k in m}
        heads[name]["epochs_run"] = m["training"]["epochs_run"]
    return {"total_s": time.perf_counter() - t_all, "per_model_s": times, "metrics": heads}


def bench_speed(run_dir: Path, cfg, max_stances: int, repeats: int = 3) -> dict:
    import torch

    from biofatigue.dynamics import InverseDynamics
    from biofatigue.learn import load_model, load_run
    from biofatigue.learn._data import DURATION_COLUMN, Normalizer
    from biofatigue.learn._models import SurrogateModel, build_net
    from biofatigue.model import load_model as load_osim_model

    st = load_run(run_dir, cfg.data.for_surrogates())
    st = st.subset(np.arange(min(len(st), max_stances)))
    q, durations = st.q, st.index[DURATION_COLUMN].to_numpy()
    mass = st.index["mass_kg"].to_numpy() if cfg.data.torques_per_kg else None
    height = st.index["height_m"].to_numpy() if cfg.data.torques_per_kg and cfg.data.torques_per_height else None
    n_frames = q.shape[0] * q.shape[1]
    folder = run_dir / "models" / "id"
    if (folder / "weights.pt").is_file():
        model, source = load_model(folder, "id"), "trained RUN_DIR/models/id"
    else:
        cols = (list(st.q_columns) + (list(st.a_columns) if cfg.data.acceleration_input else [])
                + ([DURATION_COLUMN] if cfg.data.include_stance_duration else []))
        shapes = {"n_in": len(cols), "n_out": len(st.t_columns), "n_frames": q.shape[1],
                  "input_columns": cols, "output_columns": list(st.t_columns)}
        norms = {"inputs": Normalizer.fit(st.features(cols), cols),
                 "outputs": Normalizer.fit(st.t, st.t_columns)}
        net = build_net("id", cfg.id, shapes).eval()
        model = SurrogateModel("id", folder, net, {"shapes": shapes, "data": {"torques_per_kg": False}},
                               norms, {}, "cpu")
        mass = height = None
        source = "untrained network of the configured size"
    x = st.features(model.input_columns)
    model.predict(x[:4], durations[:4], body_mass_kg=None if mass is None else mass[:4],
                  body_height_m=None if height is None else height[:4])  # warm-up
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.predict(x, durations, body_mass_kg=mass, body_height_m=height)
        best = min(best, time.perf_counter() - t0)
    surrogate_fps = n_frames / best

    # The same frames as one motion for OpenSim: stances concatenated at the grid spacing of
    # the median stance (the solver's cost per frame does not depend on the values).
    import pandas as pd

    dt = float(np.median(durations)) / q.shape[1]
    flat = q.reshape(-1, q.shape[2]).astype(np.float64)
    motion = pd.DataFrame(flat, index=pd.Index(np.arange(len(flat)) * dt, name="time"),
                          columns=list(st.q_columns))
    osim_model = load_osim_model()
    t0 = time.perf_counter()
    idyn = InverseDynamics().run(motion, osim_model, in_degrees=True)
    total_s = time.perf_counter() - t0
    solve_s = idyn.timings_s_.get("solve_s", total_s)
    return {
        "frames": n_frames, "stances": int(q.shape[0]), "surrogate": source,
        "surrogate_frames_per_s": surrogate_fps,
        "opensim_solver_frames_per_s": n_frames / solve_s,
        "opensim_id_call_frames_per_s": n_frames / total_s,
        "speedup_vs_solver_loop": surrogate_fps / (n_frames / solve_s),
        "speedup_vs_id_call": surrogate_fps / (n_frames / total_s),
        "torch_threads": torch.get_num_threads(),
    }


def bench_learning_curve(run_dir: Path, cfg, sizes: list[int]) -> dict:
    import dataclasses
    import shutil
    import tempfile

    from biofatigue.learn import train_models

    rows = {}
    with tempfile.TemporaryDirectory(prefix="learning-curve-") as tmp:
        view = Path(tmp) / "run"
        view.mkdir()
        for item in run_dir.iterdir():  # the run's layout without its models/
            if item.name != "models":
                (view / item.name).symlink_to(item.resolve(), target_is_directory=item.is_dir())
        for n in sizes:
            c = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, max_train_subjects=n))
            t0 = time.perf_counter()
            out = train_models(view, c, ["id"], restart=True)
            m = json.loads((out["id"] / "metrics.json").read_text())
            rows[n] = {"r2_mean": m["r2_mean"], "train_subjects": m["split"]["train_subjects"],
                       "test_subjects": m["test_subjects"], "seconds": time.perf_counter() - t0}
            shutil.rmtree(view / "models", ignore_errors=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--skip-train", action="store_true")
    ap.add_argument("--max-stances", type=int, default=200)
    ap.add_argument("--learning-curve", default=None,
                    help="comma-separated numbers of training subjects for the surrogate ID")
    args = ap.parse_args()

    from biofatigue.learn import load_config, with_overrides
    from biofatigue.progress import set_quiet
    from biofatigue.resources import pipeline_file

    set_quiet(True)
    cfg = load_config(args.config or pipeline_file("train"))
    cfg = with_overrides(cfg, epochs=args.epochs, threads=args.threads, seed=args.seed)
    if cfg.threads:
        import torch

        torch.set_num_threads(cfg.threads)
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    report = {}
    if args.learning_curve:
        sizes = [int(v) for v in args.learning_curve.split(",") if v.strip()]
        if not sizes or min(sizes) < 1:
            ap.error("--learning-curve: positive numbers of training subjects, e.g. 2,4,6")
        report["learning_curve"] = rows = bench_learning_curve(args.run_dir, cfg, sizes)
        for n, r in rows.items():
            print(f"surrogate ID, {n} training subjects {r['train_subjects']}: held-out R^2 "
                  f"{r['r2_mean']:.3f} on {r['test_subjects']} ({r['seconds']:.0f} s)")
        print(json.dumps(report, indent=2, default=float))
        return
    if not args.skip_train:
        report["train"] = bench_train(args.run_dir, cfg)
        r = report["train"]
        print(f"training, all four models: {r['total_s']:.1f} s (goal <= 300 s for the demo preset)")
        for name, s in r["per_model_s"].items():
            print(f"  {name:9s} {s:7.1f} s  {r['metrics'][name]}")
    report["speed"] = s = bench_speed(args.run_dir, cfg, args.max_stances)
    print(f"surrogate ID ({s['surrogate']}, {s['torch_threads']} threads): "
          f"{s['surrogate_frames_per_s']:.0f} frames/s on {s['frames']} frames ({s['stances']} stances)")
    print(f"OpenSim InverseDynamicsSolver loop: {s['opensim_solver_frames_per_s']:.0f} frames/s; "
          f"whole ID call: {s['opensim_id_call_frames_per_s']:.0f} frames/s")
    print(f"speed-up: {s['speedup_vs_solver_loop']:.1f}x vs the solver loop, "
          f"{s['speedup_vs_id_call']:.1f}x vs the ID call (goal >= 100x)")
    print(json.dumps(report, indent=2, default=float))


if __name__ == "__main__":
    main()
