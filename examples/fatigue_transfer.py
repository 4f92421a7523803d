"""A fatigued walk from a non-fatigued one with the library, step by step, then in one call.

Run: python examples/fatigue_transfer.py RUN_DIR [OUT_DIR]   (OUT_DIR default: the current folder)

RUN_DIR is a trained run: ``biofatigue demo demo`` makes ``demo/run`` (any run of ``biofatigue
train`` works; its first two subjects are used).

1. Loads the run's four trained models (:class:`biofatigue.fatiguefusion.FatigueFusion`) and the
   first subject's non-fatigued walk.
2. Runs the FatigueFusion chain on its stances one step at a time: Fatigue Tempo encode,
   surrogate ID (T_nf), CVAE with the second subject's fatigue profile (T_f, carried over at the
   walker's body size), 3CC-lambda at FI 20 % (T_f+), FusionAE, surrogate FD, and prints what each
   step changed.
3. Synthesizes the whole motion in one call (``FatigueFusion.synthesize``, the same chain and its
   post-processing), writes the ``.mot`` with its torques, model and run record, and prints the
   joint-angle change per coordinate, foot skate before and after its fix, and the largest
   frame-to-frame step against the source's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from biofatigue.fatiguefusion import (FatigueFusion, Q_COLUMNS, SynthesisConfig, load_source,
                                      source_model, write_outputs)


def main(run_dir: Path, out_dir: Path) -> dict:
    ff = FatigueFusion(run_dir)
    walker, profile = ff.subjects[0], ff.subjects[1]
    src = load_source(f"{walker}/st_control", run_dir=run_dir)
    model, _ = source_model(src)
    cfg = SynthesisConfig(profiles=((profile, 1.0),), intensity=0.2, tempo="source", seed=0)

    # -- the chain, one step at a time (each a method a subclass may replace) --------------------
    batch = ff.encode(src)                                  # stances -> 300 frames, right-foot form
    t_nf = ff.inverse_dynamics(batch, src)                  # surrogate ID: (N, 300, 15) N m
    (t_f,) = ff.fatigue_features(t_nf, cfg, src)            # CVAE decoder with the profile's label
    (t_fp,), info = ff.intensity([t_f], batch, src, cfg, t_nf)  # 3CC-lambda residual capacity
    t_fused = ff.fuse([t_fp], np.ones(1), cfg.use_fusion_ae)    # FusionAE (one profile: its pass)
    q_f = ff.forward_dynamics(t_fused, batch.duration_s, src)   # surrogate FD: (N, 300, 18)
    print(f"{walker}'s walk: {len(batch.q)} stances; profile {profile} "
          f"(size factor {ff.profile_scale(profile, src):.2f})")
    print(f"  |T_f - T_nf| mean {np.abs(t_f - t_nf).mean():.2f} N m; 3CC-lambda at FI 20 %: "
          f"lowest capacity {min(info['rc_d_min'].values()):.3f}")

    # -- the whole motion in one call: the same chain, then blending, smoothing, post-processing -
    result = ff.synthesize(src, cfg, model)
    np.testing.assert_allclose(result.stance_t, t_fused, rtol=1e-9, atol=1e-9)  # the steps above
    out = out_dir / f"{walker}_with_{profile}_fatigue.mot"
    paths = write_outputs(result, out, src, model, None)
    change = (result.motion[list(Q_COLUMNS)] - src.motion[list(Q_COLUMNS)]).abs().mean()
    rec = result.record
    print(f"wrote {paths['motion']} (open it in the OpenSim GUI with {paths['model'].name})")
    print("  largest mean |change| (deg): " + ", ".join(
        f"{c} {v:.2f}" for c, v in change.drop(["pelvis_tx", "pelvis_ty", "pelvis_tz"]).nlargest(4).items()))
    print(f"  foot skate {rec['foot_skate_before_fix']['ratio']:.1%} before the fix, "
          f"{rec['foot_skate_after_fix']['ratio']:.1%} after; largest step "
          f"{rec['largest_step_ratio']['max']:.2f}x the source's")
    print(f"  root: {rec['root']}")
    return {"paths": paths, "record": rec, "change_deg": change.to_dict(), "n_stances": len(batch.q),
            "t_nf": t_nf, "q_f": q_f, "stance_t": result.stance_t}


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__.split("\n\n")[1])
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else Path("."))
