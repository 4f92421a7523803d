"""Time of ``biofatigue report`` on a run directory, and the kinematic path against truth.

Runs the command as a user does (a fresh process: imports, reading every trial, figures,
page), ``--repeats`` times into fresh folders, and prints the wall time, the CPU time of the
command and its children, the per-part seconds the report records (``report.run.json``) and
the machine's load. Goal: under 30 s on 2 cores for the main job's run.

With ``--kinematic-check TRUTH`` (the ``truth`` folder of a synthetic dataset) it also runs
the kinematic event path (forward kinematics of the subject's true model, heel and toe points,
:func:`biofatigue.events.detect_strides_from_motion`: what synthesized motions get) on every
true walk ``<subject>/<visit>_<condition>_coordinates.mot`` and compares it stride by stride
with the generator's strides (goals: stride and stance time within 2 samples, median; stride
length within 2 cm).

Usage::

    .venv/bin/python benchmarks/bench_report.py RUN_DIR [--synthesized DIR] [--evaluation DIR]
        [--reference SPEC] [--repeats 2] [--workers 2] [--kinematic-check TRUTH]

Measured on a 2-core machine shared with other test suites and an evaluation run, the main
job's run (8 subjects, 16 trials, 4 trained models) with its synthesized motion and
``--reference DATA/truth``: CPU 33-45 s (the command and its worker processes together; the
main process 12-16 s); wall 31.4 s at a 1-minute load average of 2.6, 37-42 s at 3.0-3.4,
41-73 s at 4.5-6 (the report's 3 processes then get well under 2 cores). An idle 2-core
machine gives about CPU / 2 = 17-22 s; the 30 s goal was not shown here as a wall time. ``--kinematic-check`` on the demo truth
(16 true walks, medians over walks): stride time 0.29 samples, stance time 0.53 samples (bias
-1.8 ms), IC 0.40 samples, stride length 0.11 cm, maximal clearance 0.64 cm (worst walk: stride
time 1.25, stance 1.04 samples, stride length 2.5 cm); goals met. Before the detector's default
refined its events by the contact height (speed criterion alone): stride time 2.66, stance
6.75, IC 7.21 samples, stride length 0.84 cm.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

BIN = Path(sys.executable).with_name("biofatigue")
GOAL_S = 30.0


def time_report(run: Path, extra: list[str], out: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    tic = time.perf_counter()
    proc = subprocess.run([str(BIN), "-q", "report", str(run), "--out", str(out), *extra],
                          capture_output=True, text=True)
    wall = time.perf_counter() - tic
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-3000:] + proc.stderr[-3000:])
        raise SystemExit(f"biofatigue report failed ({proc.returncode})")
    rec = json.loads((out / "report.run.json").read_text(encoding="utf-8"))
    cfg = rec.get("config", rec)
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "load_before": load0, "load_after": os.getloadavg()[0], "parts_s": cfg.get("seconds", {}),
            "sections": cfg.get("sections", []), "html_mb": (out / "report.html").stat().st_size / 1e6,
            "printed_path": proc.stdout.strip().splitlines()[-1]}


def kinematic_check(truth: Path) -> pd.DataFrame:
    from biofatigue.events import read_strides_csv
    from biofatigue.report._synthesized import _kinematic_strides, kinematic_vs_truth

    rows = []
    for sub_dir in sorted(p for p in truth.iterdir() if p.is_dir() and (p / "model.osim").is_file()):
        for mot in sorted(sub_dir.glob("*_coordinates.mot")):
            walk = mot.name[: -len("_coordinates.mot")]
            files = [sub_dir / f"{walk}_{f}_foot_strides.csv" for f in ("left", "right")]
            if not all(f.is_file() for f in files):
                continue
            ts = pd.concat([read_strides_csv(f).assign(foot=foot) for f, foot in zip(files, ("left", "right"))],
                           ignore_index=True)
            kin, deg = _kinematic_strides(sub_dir / "model.osim", mot)
            sample = float(np.median(np.diff(deg.index.to_numpy())))
            chk = kinematic_vs_truth(kin, ts, sample).set_index("parameter")
            rows.append({"walk": f"{sub_dir.name}/{walk}", "paired": int(chk.loc["stride_times", "n"]),
                         "stride_time_samples": chk.loc["stride_times", "median_abs_error_samples"],
                         "stance_time_samples": chk.loc["stance_times", "median_abs_error_samples"],
                         "stance_time_bias_ms": 1000 * chk.loc["stance_times", "median_error"],
                         "IC_samples": chk.loc["IC time", "median_abs_error_samples"],
                         "stride_length_cm": 100 * chk.loc["stride_lengths", "median_abs_error"],
                         "clearance_max_cm": 100 * chk.loc["clearances_max", "median_abs_error"]})
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--synthesized", type=Path)
    ap.add_argument("--evaluation", type=Path)
    ap.add_argument("--reference", action="append", default=[])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--kinematic-check", type=Path, metavar="TRUTH")
    args = ap.parse_args()
    extra = ["--workers", str(args.workers)]
    for flag, val in (("--synthesized", args.synthesized), ("--evaluation", args.evaluation)):
        if val is not None:
            extra += [flag, str(val)]
    for r in args.reference:
        extra += ["--reference", r]
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()}")
    tmp = Path(tempfile.mkdtemp(prefix="bench_report_"))
    try:
        results = [time_report(args.run_dir, extra, tmp / f"r{i}") for i in range(args.repeats)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for i, r in enumerate(results):
        print(f"run {i + 1}: wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s (command and children), "
              f"load {r['load_before']:.1f} -> {r['load_after']:.1f}, page {r['html_mb']:.1f} MB, "
              f"sections {', '.join(r['sections'])}")
        print("   parts (s): " + ", ".join(f"{k} {v:.1f}" for k, v in r["parts_s"].items()))
    best = min(r["wall_s"] for r in results)
    print(f"best wall time {best:.1f} s; goal < {GOAL_S:.0f} s on 2 cores: "
          f"{'met' if best < GOAL_S else 'NOT met'}; CPU/2 = {min(r['cpu_s'] for r in results) / 2:.1f} s "
          "(the wall time of an otherwise idle 2-core machine is about max(CPU / 2, main process))")
    if args.kinematic_check is not None:
        t = kinematic_check(args.kinematic_check)
        with pd.option_context("display.width", 200, "display.max_columns", 20):
            print(t.round(2).to_string(index=False))
        med = t.median(numeric_only=True)
        print(f"median over walks: stride time {med['stride_time_samples']:.2f} samples (goal <= 2), "
              f"stance time {med['stance_time_samples']:.2f} samples (goal <= 2), stride length "
              f"{med['stride_length_cm']:.2f} cm (goal <= 2), clearance {med['clearance_max_cm']:.1f} cm")


if __name__ == "__main__":
    main()
