"""Inverse-dynamics throughput: OpenSim's InverseDynamicsTool vs biofatigue's stage.

Both run on the same motion (an analytic walk of biofatigue's Rajagopal model, 128 Hz), the same
model, 6 Hz low-pass, muscles/actuators excluded, explicit time range. Reported: frames/s of the
whole call (file reading, filtering, solving, writing for the tool; the same minus writing for
the stage) and of the solver loop alone, plus the largest difference of the joint moments
between the two away from the ends (they filter and differentiate differently).

Usage::

    /work/venv/bin/python benchmarks/bench_id.py [--seconds 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _motion(seconds: float, rate_hz: float):
    from biofatigue.ik._virtual import WalkingMotion
    from biofatigue.io import to_degrees
    from biofatigue.model import load_model

    model = load_model()
    model.initSystem()
    cset = model.getCoordinateSet()
    names = [cset.get(i).getName() for i in range(cset.getSize())]
    motion = WalkingMotion(static_s=1.0, walk_s=seconds - 1.0)
    t = np.arange(0.0, motion.duration_s, 1.0 / rate_hz)
    coords = motion.coordinates(t, names)
    coords.index.name = "time"
    return model, to_degrees(coords, model)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="motion length (s)")
    ap.add_argument("--rate-hz", type=float, default=128.0)
    ap.add_argument("--repeats", type=int, default=3, help="best of N")
    args = ap.parse_args()

    from biofatigue._opensim import opensim
    from biofatigue.dynamics import InverseDynamics
    from biofatigue.io import read_table, write_table
    from biofatigue.model import write_model

    osim = opensim()
    model, coords = _motion(args.seconds, args.rate_hz)
    n = len(coords)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        mot = write_table(tmp / "walk.mot", coords, in_degrees=True)
        model_path = write_model(model, tmp / "model.osim")
        t0, t1 = float(coords.index[0]), float(coords.index[-1])

        tool_s = []
        for _ in range(args.repeats):
            m = osim.Model(str(model_path))
            m.initSystem()
            tool = osim.InverseDynamicsTool()
            tool.setModel(m)
            tool.setCoordinatesFileName(str(mot))
            tool.setLowpassCutoffFrequency(6.0)
            tool.setStartTime(t0)  # explicit range (opensim-notes pitfall 1)
            tool.setEndTime(t1)
            excluded = osim.ArrayStr()
            excluded.append("Muscles")
            excluded.append("Actuators")
            tool.setExcludedForces(excluded)
            tool.setResultsDir(str(tmp))
            tool.setOutputGenForceFileName("tool.sto")
            devnull = os.open(os.devnull, os.O_WRONLY)
            saved = os.dup(1)
            os.dup2(devnull, 1)  # the tool prints its model summary to stdout
            tic = time.perf_counter()
            try:
                tool.run()
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
                os.close(devnull)
                os.close(saved)
            tool_s.append(time.perf_counter() - tic)
        ref = read_table(tmp / "tool.sto").data

        stage_s, solve_s = [], []
        for _ in range(args.repeats):
            tic = time.perf_counter()
            stage = InverseDynamics().run(mot, model_path)
            stage_s.append(time.perf_counter() - tic)
            solve_s.append(stage.timings_s_["solve_s"])
        ours = stage.forces_

    inner = slice(int(args.rate_hz), -int(args.rate_hz))
    diffs = {}
    for col in ("hip_flexion_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment"):
        a, b = ours[col].to_numpy()[inner], ref[col].to_numpy()[inner]
        diffs[col] = (float(np.max(np.abs(a - b))), float(np.max(np.abs(b))))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"motion: {n} frames ({args.seconds:g} s at {args.rate_hz:g} Hz), 39 coordinates")
    print(f"InverseDynamicsTool (file in, file out): {n / min(tool_s):8.0f} frames/s (best of {args.repeats})")
    print(f"biofatigue InverseDynamics (whole call): {n / min(stage_s):8.0f} frames/s")
    print(f"biofatigue InverseDynamics (solver loop): {n / min(solve_s):8.0f} frames/s")
    for col, (d, scale) in diffs.items():
        print(f"  max |ours - tool| {col}: {d:.3f} N m (peak {scale:.1f} N m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
