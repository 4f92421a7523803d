"""The paper's experiments on a trained run: Table I (transfer), Table II (ablation), baselines.

What is compared
----------------
For every subject A, the source stances are A's held-out non-fatigued (control) right-foot
stances: those of the CVAE's test pairs, which ``DataConfig.evaluation_holdout`` keeps out of
every model's training (:func:`biofatigue.learn.evaluation_stances`). The chain runs on A's
whole control trial (the 3CC-lambda integrates over the walk's real time) and the synthesized
held-out stances are compared, as their mean stance on 101 points of the stance-normalised
domain (motions of different tempo compare there), over the joint-angle coordinates, with:

- ``GT_A``, ``GT_B``: the mean fatigued stance of A and of B, from the run itself (the
  pipeline's IMU-derived IK, as the paper's ground truth comes from its dataset);
- the **true target**: A's walk regenerated with the spatial-profile subject's fatigue
  (``truth/transfer/<A>__<B>/``; A's own true fatigued walk for the profile A), only known on
  synthetic data. Its coordinates are the generator's, not the IMU pipeline's, so every method
  (identity included) carries the pipeline's IK error against it alike;
- the **fatigue effect**: the synthesized change (synthesized minus source, mean stances)
  against the true change (true target minus A's true control walk), as Pearson r and as MAE.
  The effect MAE is the error against the true target seen from the source (the source plus
  the true change): it leaves out the source's own IK error, which the raw MAE to the true
  target carries (about 1.6 deg on the demo preset, twice the true effect) and which no
  synthesis from that source can remove.

Rows (Table I): the paper's six experiments I-VI (spatial features FSF -> A or B, temporal
features FTF -> A or B, fatigue intensity FI 0/20/30 %), each in the ``paper`` mode (FD's
output is the motion) and the ``residual`` mode (the source plus FD(T') - FD(T'_nf)), the
residual mode's variant with the CVAE label's fatigue profile alone (``residual, profile
only``: without the decoder's correction from (T_nf, z, L), which is learned on the label's own
subject's stances only and does not carry over to another subject's; one seed, as z plays no
part there), the ``hybrid`` (that variant's change mixed with the profile subject's measured
kinematic fatigue change, ``EvaluationConfig.kinematic_weight``, half by default; at 1 the FSF ->
B rows would be the offset transfer below), and the baselines: identity (A's non-fatigued stance returned), Fatigue-PINN style (3CC-lambda at FI
20 % on A's own torques through the surrogate FD, both modes), B's mean fatigued stance (a
decoder that ignores A), the per-phase mean kinematic offset transfer (A plus B's mean
fatigued-minus-non-fatigued stance), and that offset times the hybrid's kinematic weight (the
hybrid without the chain: what shrinking a noisy offset alone gains). One reference row, ``source + true fatigue effect``, is
what a synthesis that knew the truth would return: its MAE to the true target is the floor every
method shares, and its "closer to GT_B" share is the paper's pattern as the truth has it (on the
generator's data the true target, A's walk with B's fatigue, stays closer to A's fatigued walk
than to B's in every pair: subjects differ more than fatigue changes them). Metrics are averaged over the ordered pairs (A, B != A)
for each seed (the CVAE's z draw); tables give mean and sd over the seeds.

Table II: FID and Diversity of the synthesized stances of every ordered pair (B = A included)
against the run's real fatigued stances, in features of a classifier trained on the run's real
stances (:class:`MotionFeatures`); the real-vs-real row splits the real fatigued stances in two.
Each version in the ``paper``, ``residual`` and ``hybrid`` (residual mixed with the kinematic
change, as above) modes. Reference rows: the source stances themselves, and the source stances
plus the true fatigue effect of every profile subject (what a faithful synthesis from those few
stances reaches: the Diversity of a set that repeats each source stance once per profile).

The kinematic change of a subject is its mean fatigued minus mean non-fatigued stance of the
visit (:meth:`FatigueFusion.kinematic_profile`): for the FSF -> A rows it includes A's own
held-out source stances in the non-fatigued mean, as a user's own walk in the run would.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from biofatigue.errors import ValidationError
from biofatigue.evaluation._columns import ANGLE_COLUMNS, SYNTHETIC_NOTE
from biofatigue.evaluation._features import FeatureConfig, MotionFeatures
from biofatigue.evaluation._report import progressive_figure, write_evaluation
from biofatigue.core.metrics import (diversity, fid, mae, pearson_flat, pearson_per_coordinate,
                                            to_percent)
from biofatigue.fatiguefusion import (FatigueFusion, StanceBatch, SynthesisConfig, load_source, mix_kinematic,
                                      source_model)
from biofatigue.fatiguefusion import Q_COLUMNS
from biofatigue.io import read_table
from biofatigue.learn import (
    canonical_heading,
    encode_stances,
    truth_root_of,
    evaluation_stances,
    load_run,
)
from biofatigue.tempo import stances_on_motion
from biofatigue.progress import progress

log = logging.getLogger(__name__)

_ANGLES = [Q_COLUMNS.index(c) for c in ANGLE_COLUMNS]
#: The paper's Table I experiments: (number, FSF, FTF, FI).
EXPERIMENTS: tuple[tuple[str, str, str, float], ...] = (
    ("I", "A", "A", 0.2), ("II", "A", "A", 0.0), ("III", "B", "A", 0.0),
    ("IV", "B", "B", 0.3), ("V", "B", "B", 0.0), ("VI", "A", "B", 0.2))
#: Table II's model versions: (number, AE, 3CC, Tempo) on top of the CVAE.
ABLATIONS: tuple[tuple[str, bool, bool, bool], ...] = (
    ("I", False, False, False), ("II", True, False, False), ("III", True, False, True),
    ("IV", False, True, False), ("V", True, True, False), ("VI", True, True, True))
ABLATION_FI = 0.2
#: Table I's variant: the residual mode with the CVAE label's fatigue profile alone (no decoder
#: correction), ``biofatigue synthesize --no-cvae-correction``.
PROFILE_MODE = "residual, profile only"
PROFILE_ONLY = -1  # seed key of that variant's job (z plays no part)
#: Table I's hybrid: that variant's change mixed with the profile subject's measured kinematic
#: fatigue change (``biofatigue synthesize --no-cvae-correction --kinematic-weight W``).
HYBRID_MODE = "hybrid"


@dataclass(frozen=True)
class EvaluationConfig:
    """Settings of :func:`evaluate` (defaults in one place).

    Attributes
    ----------
    seeds
        Seeds of the CVAE's z draws (mean +- sd over them).
    visit
        Visit whose control trials are the sources and whose fatigued walks are the references.
    max_stances_per_subject
        Held-out source stances of each subject A used (all when fewer).
    pinn_fi
        Fatigue intensity of the Fatigue-PINN-style baseline.
    kinematic_weight
        The hybrid rows' share of the profile subject's measured kinematic fatigue change
        (``SynthesisConfig.kinematic_weight``): half, the two estimates weighted alike.
    features
        The FID feature extractor.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    visit: str = "st"
    max_stances_per_subject: int = 20
    pinn_fi: float = 0.2
    kinematic_weight: float = 0.5
    features: FeatureConfig = FeatureConfig()

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ValidationError("at least one seed", column="seeds", expected=">= 1 seed", actual=())
        if not 0.0 < self.kinematic_weight < 1.0:
            raise ValidationError("the hybrid rows' kinematic weight lies strictly between 0 and 1",
                                  column="kinematic_weight", expected="0 < w < 1 (at 0 the hybrid is the residual, "
                                  "profile only row; at 1, on the FSF -> B rows, the offset transfer)", actual=self.kinematic_weight)
        if self.max_stances_per_subject < 1:
            raise ValidationError("max_stances_per_subject must be >= 1", column="max_stances_per_subject",
                                  expected=">= 1", actual=self.max_stances_per_subject)


# ------------------------------------------------------------------------------------------
# references

def _mean_stance(q: np.ndarray) -> np.ndarray:
    return to_percent(np.asarray(q, np.float64)[..., _ANGLES]).mean(axis=0)


def true_stances(motion: Path, strides: Path, frames_per_stance: int) -> np.ndarray:
    """(N, G, 18) canonical right-foot stances of a true motion, assembled as the run's are."""
    for p in (motion, strides):
        if not p.is_file():
            raise ValidationError("true target missing", path=p,
                                  expected="a tree from `biofatigue dataset synth` with transfer motions")
    table = read_table(motion)
    data = table.data.loc[:, list(Q_COLUMNS)]
    rows = pd.read_csv(strides)
    if {"plan_ic_times", "plan_fo_times"} <= set(rows.columns):
        # the stance partition the joint angles follow (the plan's IC and FO): the run's IMU
        # events fall within a few samples of it, while the truth's physical contact ends up to
        # 20 samples earlier (the generator's foot has no toes and lifts before its rotation
        # ends), which would compare differently normalised stances
        t = data.index.to_numpy(float)
        rows = rows.assign(ic_times=rows["plan_ic_times"], fo_times=rows["plan_fo_times"],
                           ic_samples=np.abs(t[None, :] - rows["plan_ic_times"].to_numpy()[:, None]).argmin(1),
                           fo_samples=np.abs(t[None, :] - rows["plan_fo_times"].to_numpy()[:, None]).argmin(1))
    st, _ = stances_on_motion(rows, data.index.to_numpy(float), 5, path=strides)
    if not st:
        raise ValidationError("a true walk without a usable stance", path=strides,
                              expected="straight, unflagged strides", actual=0)
    enc = encode_stances(data.reset_index(drop=True), st, frames_per_stance)
    return np.stack([canonical_heading(e, Q_COLUMNS)[0] for e in enc])


# ------------------------------------------------------------------------------------------
# the chain on one source subject, cached

class _Job(NamedTuple):
    """One synthesis of A's held-out stances: profile label (None: A's own torques), z seed,
    fatigue intensity, FusionAE on, tempo ratio, the CVAE decoder's correction on."""

    label: str | None
    seed: int
    fi: float
    ae: bool
    ratio: float
    correction: bool = True


class _Subject:
    """One source subject A: its control trial, the held-out stances, the chain's parts.

    The chain is run in batches: :meth:`prepare` integrates the 3CC-lambda of every (profile,
    FI) asked for in one vectorised system per FI, :meth:`run` passes every job's T'
    through the surrogate FD in one call. Each job is exactly the chain of
    :meth:`FatigueFusion.stance_chain` on A's walk, taken at the held-out stances.
    """

    def __init__(self, ff: FatigueFusion, run_dir: Path, subject: str, visit: str, held_ic: set[int]) -> None:
        self.ff, self.name = ff, subject
        self.src = load_source(run_dir / subject / f"{visit}_control", run_dir=run_dir)
        self.batch = ff.encode(self.src)
        rows = [k for k, (f, (a, _)) in enumerate(zip(self.batch.foot, self.batch.spans))
                if f == "right" and a in held_ic]
        self.rows = np.asarray(rows, dtype=int)
        self.sub = _subset(self.batch, self.rows)
        self.t_nf = ff.inverse_dynamics(self.batch, self.src)
        self._t_f: dict[tuple[str, int | None, bool], np.ndarray] = {}
        self._rc: dict[tuple[str | None, float, bool], np.ndarray] = {}
        self._own: dict[bool, np.ndarray] = {}

    @property
    def source_q(self) -> np.ndarray:
        return self.sub.q

    def t_f(self, label: str | None, seed: int | None, correction: bool = True) -> np.ndarray:
        """T_f on the held-out stances (seed None: the decoder's mean, on the whole walk, the
        3CC's load); label None: A's own T_nf (the Fatigue-PINN baseline); ``correction``: the
        CVAE decoder's correction (False: the label's profile alone)."""
        if label is None:
            return self.t_nf if seed is None else self.t_nf[self.rows]
        key = (label, seed, correction)
        if key not in self._t_f:
            t_nf = self.t_nf if seed is None else self.t_nf[self.rows]
            cfg = SynthesisConfig(profiles=((label, 1.0),), seed=seed or 0, z="mean" if seed is None else "sample",
                                  cvae_correction=correction)
            self._t_f[key] = self.ff.fatigue_features(t_nf, cfg, self.src)[0]
        return self._t_f[key]

    def prepare(self, jobs: list[_Job]) -> None:
        """Integrate the 3CC-lambda for every job's (label, FI > 0, correction)."""
        self._integrate({(j.label, j.fi, j.correction) for j in jobs if j.fi > 0})

    def _integrate(self, keys: set[tuple[str | None, float, bool]]) -> None:
        """RC_d for every (label, FI, correction) not done yet, per FI at once (its load is the
        decoder's mean, as in the chain: the same for every seed)."""
        cfg = SynthesisConfig(profiles=(("source", 1.0),))
        todo = sorted((k for k in keys if k not in self._rc), key=lambda k: (k[1], k[0] or "", k[2]))
        for fi in sorted({j[1] for j in todo}):
            keys = [j for j in todo if j[1] == fi]
            curves = self.ff.capacity_curves([self.t_f(lab, None, corr) for lab, _, corr in keys], self.batch,
                                             self.src, fi, cfg)
            for key, (rc, _) in zip(keys, curves):
                self._rc[key] = rc[self.rows]

    def torques(self, label: str | None, seed: int, fi: float, correction: bool = True) -> np.ndarray:
        """T_f+ on the held-out stances: T_f, times RC_d where FI > 0."""
        t = self.t_f(label, seed, correction)
        if fi > 0:
            self._integrate({(label, fi, correction)})
            t = t * self._rc[(label, fi, correction)]
        return t

    def own(self, use_ae: bool) -> np.ndarray:
        """FD(T'_nf) on the held-out stances (the residual mode's reference)."""
        if use_ae not in self._own:
            t = self.ff.fuse([self.t_nf[self.rows]], np.ones(1), use_ae)
            self._own[use_ae] = self.ff.forward_dynamics(t, self.sub.duration_s, self.src)
        return self._own[use_ae]

    def run(self, jobs: list[_Job]) -> list[dict[str, np.ndarray]]:
        """Held-out stances (n, G, 18) in both modes for each job."""
        self.prepare(jobs)
        n = len(self.rows)
        t = np.concatenate([self.torques(j.label, j.seed, j.fi, j.correction) for j in jobs])
        with_ae = np.repeat(np.array([j.ae for j in jobs]), n)
        if with_ae.any():  # the FusionAE (one input: its reconstruction) on every job that has it
            t[with_ae] = self.ff.fuse([t[with_ae]], np.ones(1), True)
        d = np.concatenate([self.sub.duration_s * j.ratio for j in jobs])
        q_f = self.ff.forward_dynamics(t, d, self.src)
        out = []
        for k, j in enumerate(jobs):
            q = q_f[k * n:(k + 1) * n]
            out.append({"paper": q, "residual": self.sub.q + q - self.own(j.ae)})
        return out


def _hybrid(source_q: np.ndarray, synthesized: np.ndarray, kinematic: np.ndarray, weight: float) -> np.ndarray:
    """The held-out stances of a hybrid: the synthesized change mixed with the profile's
    kinematic change (:func:`biofatigue.fatiguefusion.mix_kinematic`, as the chain does)."""
    return source_q + mix_kinematic(synthesized - source_q, kinematic[None], weight)


def _subset(batch: StanceBatch, rows: np.ndarray) -> StanceBatch:
    return StanceBatch(batch.q[rows], batch.a[rows], [batch.foot[i] for i in rows],
                       [batch.spans[i] for i in rows], batch.heading_rad[rows], batch.duration_s[rows])


# ------------------------------------------------------------------------------------------

def evaluate(run_dir: str | Path, truth_root: str | Path | None = None, out_dir: str | Path | None = None,
             config: EvaluationConfig | None = None, *, device: str = "cpu") -> dict[str, Any]:
    """Reproduce the paper's Table I and Table II on a trained run (module doc).

    Parameters
    ----------
    run_dir
        A run directory with trained models (``biofatigue train``).
    truth_root
        ``<dataset>/truth`` of a synthetic tree; default: from ``RUN_DIR/run.json``.
    out_dir
        Where the tables, ``compared/`` arrays and figures go; default ``RUN_DIR/evaluation``.
    config
        :class:`EvaluationConfig`.
    device
        Torch device.

    Returns
    -------
    dict
        ``{"table_I": DataFrame, "table_II": DataFrame, "summary": dict, "paths": dict}``.
    """
    cfg = config or EvaluationConfig()
    t_start = time.perf_counter()
    run_dir = Path(run_dir)
    truth = Path(truth_root) if truth_root is not None else truth_root_of(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir / "evaluation"
    ff = FatigueFusion(run_dir, device=device)
    cvae = ff.models["cvae"]
    data_cfg = cvae.data_config
    if data_cfg.foot != "right":
        raise ValidationError("the evaluation takes the CVAE's right-foot stances", path=run_dir / "models" / "cvae",
                              column="data.foot", expected="right", actual=data_cfg.foot)
    stances = load_run(run_dir, data_cfg, accelerations=False, torques=False)
    idx = stances.index
    held = evaluation_stances(stances, data_cfg, int(cvae.config["seed"]))
    if not data_cfg.evaluation_holdout:
        log.warning("the models were trained without the evaluation holdout: source stances were seen in training")
    subjects = [s for s in ff.subjects]
    if len(subjects) < 2:
        raise ValidationError("the evaluation needs at least two subjects", path=run_dir,
                              expected=">= 2 subjects with control and fatigue walks", actual=len(subjects))
    rng = np.random.default_rng(0)
    visit = cfg.visit
    in_visit = idx["visit"].to_numpy() == visit
    fat = (idx["condition"].to_numpy() == "fatigue") & in_visit
    ctl = (idx["condition"].to_numpy() == "control") & in_visit
    sub_of = idx["subject"].to_numpy()
    gt = {s: _mean_stance(stances.q[fat & (sub_of == s)]) for s in subjects}
    gt_ctl = {s: _mean_stance(stances.q[ctl & (sub_of == s)]) for s in subjects}
    dur = idx["stance_duration_s"].to_numpy()
    med_f = {s: float(np.median(dur[fat & (sub_of == s)])) for s in subjects}
    med_c = {s: float(np.median(dur[ctl & (sub_of == s)])) for s in subjects}
    held_ic: dict[str, set[int]] = {}
    for s in subjects:
        rows = held[(sub_of[held] == s) & ctl[held]]
        rows = np.sort(rng.permutation(rows)[:cfg.max_stances_per_subject])
        held_ic[s] = set(int(x) for x in idx["ic_sample"].to_numpy()[rows])
    missing = [s for s in subjects if not held_ic[s]]
    if missing:
        raise ValidationError("subjects without held-out control stances", path=run_dir, column="visit",
                              expected=f"held-out control stances of visit '{visit}' (train with evaluation_holdout)",
                              actual=", ".join(missing))

    # true targets (generator's truth) through the same stance assembly
    g = ff.frames_per_stance
    true_t: dict[tuple[str, str], np.ndarray] = {}
    true_c: dict[str, np.ndarray] = {}
    for a in progress(subjects, desc="true targets", unit="subject"):
        true_c[a] = _mean_stance(true_stances(truth / a / f"{visit}_control_coordinates.mot",
                                              truth / a / f"{visit}_control_right_foot_strides.csv", g))
        for b in subjects:
            folder = truth / a if b == a else truth / "transfer" / f"{a}__{b}"
            true_t[(a, b)] = _mean_stance(true_stances(folder / f"{visit}_fatigue_coordinates.mot",
                                                       folder / f"{visit}_fatigue_right_foot_strides.csv", g))

    # each subject's measured kinematic fatigue change (the hybrid rows and the offset transfer)
    kinematic = {s: ff.kinematic_profile(s, visit, stances)[0] for s in subjects}
    sources = {a: _Subject(ff, run_dir, a, visit, held_ic[a])
               for a in progress(subjects, desc="source walks", unit="subject")}
    pairs = [(a, b) for a in subjects for b in subjects if b != a]
    rows: list[dict[str, Any]] = []
    arrays: dict[tuple[str, str, str], dict[str, np.ndarray]] = {}

    def score(row: str, a: str, b: str, target: str, seed_synth: dict[int, np.ndarray], *,
              mean_given: bool = False, **meta) -> None:
        """Metrics of one row and pair, per seed; the compared arrays kept (``mean_given``: the
        values are mean stances already)."""
        src_mean = _mean_stance(sources[a].source_q)
        true_target = true_t[(a, target)]
        true_effect = true_target - true_c[a]
        means = {seed: (q if mean_given else _mean_stance(q)) for seed, q in seed_synth.items()}
        per_seed = []
        for seed, m in means.items():
            effect = m - src_mean
            per_seed.append({"row": row, "A": a, "B": b, "seed": seed,
                             "mae_gt_a": mae(m, gt[a]), "r_gt_a": pearson_per_coordinate(m, gt[a]),
                             "mae_gt_b": mae(m, gt[b]), "r_gt_b": pearson_per_coordinate(m, gt[b]),
                             "mae_true": mae(m, true_target), "r_true": pearson_per_coordinate(m, true_target),
                             "mae_effect": mae(effect, true_effect),
                             "effect_r": pearson_flat(effect, true_effect) if np.ptp(effect) > 0 else np.nan,
                             **meta})
        rows.extend(per_seed)
        arrays[(row, a, b)] = {"synthesized": np.stack(list(means.values())).astype(np.float32),
                               "seeds": np.array(list(seed_synth)), "source": src_mean.astype(np.float32),
                               "gt_a": gt[a].astype(np.float32), "gt_b": gt[b].astype(np.float32),
                               "true_target": true_target.astype(np.float32),
                               "true_control_a": true_c[a].astype(np.float32)}

    for a in progress(subjects, desc="Table I", unit="source subject"):
        sa = sources[a]
        jobs, keys = [], []
        for b in subjects:
            if b == a:
                continue
            for num, fsf, ftf, fi in EXPERIMENTS:
                label = a if fsf == "A" else b
                ratio = (med_f[a] if ftf == "A" else med_f[b]) / med_c[a]
                for seed in cfg.seeds:
                    jobs.append(_Job(label, seed, fi, True, ratio))
                    keys.append((b, num, fsf, ftf, fi, label, seed))
                # the label's profile alone (no decoder correction: z plays no part, one seed)
                jobs.append(_Job(label, cfg.seeds[0], fi, True, ratio, correction=False))
                keys.append((b, num, fsf, ftf, fi, label, PROFILE_ONLY))
        jobs.append(_Job(None, 0, cfg.pinn_fi, False, 1.0))
        results = sa.run(jobs)
        pinn = results.pop()
        by_row: dict[tuple[str, str], dict[int, dict[str, np.ndarray]]] = {}
        meta: dict[tuple[str, str], tuple] = {}
        profile_only: dict[tuple[str, str], dict[str, np.ndarray]] = {}
        for (b, num, fsf, ftf, fi, label, seed), res in zip(keys, results):
            if seed == PROFILE_ONLY:
                profile_only[(b, num)] = res
                continue
            by_row.setdefault((b, num), {})[seed] = res
            meta[(b, num)] = (fsf, ftf, fi, label)
        for b in subjects:
            if b == a:
                continue
            for num, *_ in EXPERIMENTS:
                fsf, ftf, fi, label = meta[(b, num)]
                for mode in ("paper", "residual"):
                    score(f"{num}_{mode}", a, b, label, {s: v[mode] for s, v in by_row[(b, num)].items()},
                          kind="FatigueFusion", experiment=num, fsf=fsf, ftf=ftf, fi=fi, mode=mode)
                alone = profile_only[(b, num)]["residual"]
                score(f"{num}_{PROFILE_MODE}", a, b, label, {cfg.seeds[0]: alone},
                      kind="FatigueFusion", experiment=num, fsf=fsf, ftf=ftf, fi=fi, mode=PROFILE_MODE)
                hybrid = _hybrid(sa.source_q, alone, kinematic[label], cfg.kinematic_weight)
                score(f"{num}_{HYBRID_MODE}", a, b, label, {cfg.seeds[0]: hybrid},
                      kind="FatigueFusion", experiment=num, fsf=fsf, ftf=ftf, fi=fi, mode=HYBRID_MODE)
            # what a synthesis that knew the truth would return from this source: A's held-out
            # stances plus the true fatigue effect of B's profile on A (the floor of the MAE to the
            # true target, which carries the source's own IK error, and the pattern the truth has)
            score("reference_true_effect", a, b, b, {0: _mean_stance(sa.source_q) + true_t[(a, b)] - true_c[a]},
                  mean_given=True, kind="reference", experiment="source + true fatigue effect",
                  fsf="B", ftf="-", fi=0.0, mode="-")
            score("baseline_identity", a, b, b, {0: sa.source_q}, kind="baseline", experiment="identity",
                  fsf="-", ftf="-", fi=0.0, mode="-")
            for mode in ("paper", "residual"):
                score(f"baseline_fatigue_pinn_{mode}", a, b, b, {0: pinn[mode]}, kind="baseline",
                      experiment="Fatigue-PINN (3CC on A's torques, FD)", fsf="-", ftf="-", fi=cfg.pinn_fi,
                      mode=mode)
            mean_b = stances.q[fat & (sub_of == b)]
            score("baseline_subject_mean_B", a, b, b, {0: mean_b}, kind="baseline",
                  experiment="B's mean fatigued stance", fsf="B", ftf="-", fi=0.0, mode="-")
            offset = kinematic[b]  # B's mean fatigued minus control stance
            score("baseline_offset_transfer", a, b, b, {0: sa.source_q + offset[None]}, kind="baseline",
                  experiment="A + B's mean fatigued-minus-control stance", fsf="B", ftf="-", fi=0.0, mode="-")
            # the hybrid without the chain (its change 0, the identity's): how much of the hybrid's
            # gain is the shrinking of a noisy offset alone
            w = cfg.kinematic_weight
            score("baseline_offset_transfer_weighted", a, b, b, {0: sa.source_q + w * offset[None]}, kind="baseline",
                  experiment=f"A + {w:g} x B's mean fatigued-minus-control stance (the hybrid without the chain)",
                  fsf="B", ftf="-", fi=0.0, mode="-")

    per_pair = pd.DataFrame(rows)
    table1 = _table_one(per_pair)

    # Table II: FID / Diversity
    feats = MotionFeatures(cfg.features)
    real_mask = in_visit
    labels = pd.factorize(idx["subject"].astype(str) + "/" + idx["condition"].astype(str))[0]
    q_pct = to_percent(stances.q[..., _ANGLES])
    feats.fit(q_pct[real_mask], dur[real_mask], labels[real_mask])
    # features in units of the real fatigued stances' spread per dimension (FID then reads as
    # squared standard deviations)
    real_raw = feats.features(q_pct[fat], dur[fat])
    f_scale = np.where(real_raw.std(axis=0) > 1e-9, real_raw.std(axis=0), 1.0)
    real_f = real_raw / f_scale
    table2_rows = []
    perm = np.random.default_rng(1).permutation(len(real_f))
    half = len(real_f) // 2
    table2_rows.append({"version": "ground truth", "cvae": "-", "ae": "-", "3cc": "-", "tempo": "-", "mode": "-",
                        "fid": fid(real_f[perm[:half]], real_f[perm[half:]]),
                        "diversity": diversity(real_f, seed=0), "n_generated": len(real_f)})
    # the synthesized sets start from the held-out source stances only (a few per subject):
    # their own spread bounds what any synthesis from them can show
    src_f = feats.features(np.concatenate([to_percent(sources[a].source_q[..., _ANGLES]) for a in subjects]),
                           np.concatenate([sources[a].sub.duration_s for a in subjects])) / f_scale
    table2_rows.append({"version": "source stances", "cvae": "-", "ae": "-", "3cc": "-", "tempo": "-", "mode": "-",
                        "fid": fid(real_f, src_f), "diversity": diversity(src_f, seed=0),
                        "n_generated": len(src_f)})
    # what a synthesis that knew the truth would give from those stances: each plus the true
    # fatigue effect of every profile subject, at that subject's fatigued tempo (the full
    # chain's set, one copy per profile): the Diversity and FID a faithful synthesis reaches
    ref_q = [to_percent(sources[a].source_q[..., _ANGLES]) + (true_t[(a, b)] - true_c[a])[None]
             for a in subjects for b in subjects]
    ref_d = [sources[a].sub.duration_s * med_f[b] / med_c[a] for a in subjects for b in subjects]
    ref_f = feats.features(np.concatenate(ref_q), np.concatenate(ref_d)) / f_scale
    table2_rows.append({"version": "reference: source stances + true fatigue effect", "cvae": "-", "ae": "-",
                        "3cc": "-", "tempo": "x", "mode": "-", "fid": fid(real_f, ref_f),
                        "diversity": diversity(ref_f, seed=0), "n_generated": len(ref_f)})
    gen: dict[tuple[str, str], list[np.ndarray]] = {}
    gen_d: dict[tuple[str, str], list[np.ndarray]] = {}
    for a in progress(subjects, desc="Table II", unit="source subject"):
        sa = sources[a]
        jobs, keys = [], []
        for b in subjects:
            for num, ae, cc, tempo in ABLATIONS:
                ratio = med_f[b] / med_c[a] if tempo else 1.0
                for s in cfg.seeds:
                    jobs.append(_Job(b, s, ABLATION_FI if cc else 0.0, ae, ratio))
                    keys.append((num, ratio, b))
        for (num, ratio, b), out_q in zip(keys, sa.run(jobs)):
            out_q[HYBRID_MODE] = _hybrid(sa.source_q, out_q["residual"], kinematic[b], cfg.kinematic_weight)
            for mode, q in out_q.items():
                gen.setdefault((num, mode), []).append(to_percent(q[..., _ANGLES]))
                gen_d.setdefault((num, mode), []).append(sa.sub.duration_s * ratio)
    for num, ae, cc, tempo in ABLATIONS:
        for mode in ("paper", "residual", HYBRID_MODE):
            f = feats.features(np.concatenate(gen[(num, mode)]), np.concatenate(gen_d[(num, mode)])) / f_scale
            table2_rows.append({"version": num, "cvae": "x", "ae": "x" if ae else "-", "3cc": "x" if cc else "-",
                                "tempo": "x" if tempo else "-", "mode": mode, "fid": fid(real_f, f),
                                "diversity": diversity(f, seed=0), "n_generated": len(f)})
    table2 = pd.DataFrame(table2_rows)
    summary = _summary(table1, per_pair, table2)
    summary["feature_extractor"] = {"train_accuracy": feats.train_accuracy_, "n_classes": feats.n_classes_,
                                    "config": dataclasses.asdict(cfg.features)}
    summary["n_source_stances"] = {a: int(len(sources[a].rows)) for a in subjects}
    summary["diagnosis"] = _diagnosis(subjects, gt, gt_ctl, true_t, true_c)
    summary["seconds"] = time.perf_counter() - t_start
    paths = write_evaluation(out, table1, table2, per_pair, arrays, summary, cfg, run_dir, truth, sources, gt,
                             true_t)
    paths["progressive_figure"] = _progressive_example(ff, sources[pairs[0][0]], pairs[0][1],
                                                       out / "progressive_synthesis.png", cfg.seeds[0])
    return {"table_I": table1, "table_II": table2, "summary": summary, "paths": paths, "per_pair": per_pair}


_METRICS = ("mae_gt_a", "r_gt_a", "mae_gt_b", "r_gt_b", "mae_true", "r_true", "mae_effect", "effect_r")


def _table_one(per_pair: pd.DataFrame) -> pd.DataFrame:
    """Per row: mean and sd over seeds of the pair-averaged metrics; pattern shares."""
    meta_cols = ["kind", "experiment", "fsf", "ftf", "fi", "mode"]
    out = []
    for row, grp in per_pair.groupby("row", sort=False):
        by_seed = grp.groupby("seed")[list(_METRICS)].mean()
        rec: dict[str, Any] = {"row": row, **{c: grp[c].iloc[0] for c in meta_cols}}
        for m in _METRICS:
            rec[f"{m}_mean"] = float(by_seed[m].mean())
            rec[f"{m}_sd"] = float(by_seed[m].std(ddof=0))
        pair_mean = grp.groupby(["A", "B"])[["mae_gt_a", "mae_gt_b"]].mean()
        closer_b = float((pair_mean["mae_gt_b"] < pair_mean["mae_gt_a"]).mean())
        rec["share_closer_to_gt_b"] = closer_b
        rec["n_pairs"] = int(len(pair_mean))
        rec["n_seeds"] = int(len(by_seed))
        out.append(rec)
    return pd.DataFrame(out)


def _summary(table1: pd.DataFrame, per_pair: pd.DataFrame, table2: pd.DataFrame) -> dict[str, Any]:
    t = table1.set_index("row")
    fusion = t[t["kind"] == "FatigueFusion"]
    base = t[t["kind"] == "baseline"]
    # the true-target comparison on the transfer rows (FSF -> B): the chain's best vs every baseline
    transfer = fusion[fusion["fsf"] == "B"]
    best = transfer["mae_true_mean"].idxmin()
    goals = {
        "pattern_fsf_b_closer_to_gt_b": {r: float(t.loc[r, "share_closer_to_gt_b"]) for r in fusion.index
                                         if t.loc[r, "fsf"] == "B"},
        "pattern_fsf_a_closer_to_gt_a": {r: 1.0 - float(t.loc[r, "share_closer_to_gt_b"]) for r in fusion.index
                                         if t.loc[r, "fsf"] == "A"},
        "goal_pattern": ">= 0.8 of the pairs",
        "true_target_best_fatiguefusion_row": best,
        "true_target_mae_best_fatiguefusion": float(transfer.loc[best, "mae_true_mean"]),
        "true_target_mae_baselines": {r: float(base.loc[r, "mae_true_mean"]) for r in base.index},
        "true_target_best_beats_every_baseline": bool(transfer.loc[best, "mae_true_mean"]
                                                      < base["mae_true_mean"].min()),
        "true_target_mae_paper_mode_rows": {r: float(transfer.loc[r, "mae_true_mean"]) for r in transfer.index
                                            if r.endswith("_paper")},
        "effect_r_best_row": float(transfer.loc[best, "effect_r_mean"]),
        "goal_effect_r": ">= 0.5",
    }
    # how much of that is the few source stances' noise: the pairs' differences to the best
    # baseline, their share below it, and a bootstrap over the source subjects (a subject's
    # pairs share its source stances, so they are resampled together; seeded)
    best_base = base["mae_true_mean"].idxmin()
    per = per_pair.groupby(["row", "A", "B"])["mae_true"].mean()
    diff = per.loc[best] - per.loc[best_base]
    by_a = diff.groupby(level="A").agg(["sum", "count"])
    draw = np.random.default_rng(0).integers(0, len(by_a), size=(2000, len(by_a)))
    boot = by_a["sum"].to_numpy()[draw].sum(axis=1) / by_a["count"].to_numpy()[draw].sum(axis=1)
    goals["true_target_best_vs_best_baseline"] = {
        "baseline": best_base, "mean_difference_deg": float(diff.mean()),
        "bootstrap_95_over_source_subjects_deg": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))],
        "share_of_pairs_below": float(np.mean(diff.to_numpy() < 0)), "n_pairs": int(len(diff)),
        "n_source_subjects": int(len(by_a)),
        "note": "the source subjects resampled with all their pairs; the row is the best of the transfer rows, "
                "picked on these same pairs, which the interval does not allow for"}
    if "reference_true_effect" in t.index:
        ref = t.loc["reference_true_effect"]
        goals["reference_true_effect"] = {
            "what": "A's held-out stances plus the true fatigue effect: what a synthesis that knew the truth returns",
            "share_closer_to_gt_b": float(ref["share_closer_to_gt_b"]),
            "mae_true_target_floor": float(ref["mae_true_mean"])}
    eff_best = transfer["mae_effect_mean"].idxmin()
    goals["effect_mae_best_fatiguefusion_row"] = eff_best
    goals["effect_mae_best_fatiguefusion"] = float(transfer.loc[eff_best, "mae_effect_mean"])
    goals["effect_mae_baselines"] = {r: float(base.loc[r, "mae_effect_mean"]) for r in base.index}
    goals["effect_mae_best_beats_every_baseline"] = bool(transfer.loc[eff_best, "mae_effect_mean"]
                                                         < base["mae_effect_mean"].min())
    t2 = table2.set_index(["version", "mode"])
    gt_div = float(table2.loc[table2["version"] == "ground truth", "diversity"].iloc[0])
    goals["table_II"] = {
        mode: {"fid_full": float(t2.loc[("VI", mode), "fid"]), "fid_cvae_only": float(t2.loc[("I", mode), "fid"]),
               "full_below_cvae_only": bool(t2.loc[("VI", mode), "fid"] < t2.loc[("I", mode), "fid"]),
               "diversity_full_vs_real": float(t2.loc[("VI", mode), "diversity"] / gt_div)}
        for mode in ("paper", "residual", HYBRID_MODE)}
    src = table2[table2["version"] == "source stances"]
    if len(src):
        goals["table_II"]["diversity_source_stances_vs_real"] = float(src["diversity"].iloc[0] / gt_div)
    ref = table2[table2["version"].astype(str).str.startswith("reference")]
    if len(ref):
        goals["table_II"]["reference_true_effect"] = {
            "what": "the source stances plus the true fatigue effect of every profile subject: what a faithful "
                    "synthesis from them reaches",
            "fid": float(ref["fid"].iloc[0]), "diversity_vs_real": float(ref["diversity"].iloc[0] / gt_div)}
    goals["note"] = SYNTHETIC_NOTE
    return goals


def _progressive_example(ff: FatigueFusion, sa: _Subject, b: str, path: Path, seed: int) -> Path:
    """The paper's progressive experiment on A's whole walk: A's non-fatigued state to B's
    fatigue, 30 % intensity; figure of the source and the synthesized motion over time."""
    model, _ = source_model(sa.src)
    cfg = SynthesisConfig(profiles=((b, 1.0),), progressive=True, intensity=0.3, seed=seed)
    result = ff.synthesize(sa.src, cfg, model)
    w = ff.stance_weights(result.batch, sa.src, cfg)
    mids = sa.src.time_s[[int((x + y) // 2) for x, y in result.batch.spans]]
    order = np.argsort(mids)
    return progressive_figure(path, sa.src.motion, result.motion, mids[order], w[order],
                              [f"{sa.name} (non-fatigued)", f"{b}'s fatigue"],
                              f"Progressive fatigue: {sa.name}'s walk gaining {b}'s fatigue, FI 30 % "
                              f"(synthetic data)")


def _diagnosis(subjects, gt, gt_ctl, true_t, true_c) -> dict[str, Any]:
    """How large the true fatigue effects are against the pipeline's own session-to-session
    differences (what every model trained on the run's IMU-derived data learns as "fatigue")."""
    per = {}
    for a in subjects:
        session = (gt[a] - true_t[(a, a)]) - (gt_ctl[a] - true_c[a])
        per[a] = {"true_effect_deg": float(np.mean([np.abs(true_t[(a, b)] - true_c[a]).mean() for b in subjects])),
                  "pipeline_session_difference_deg": float(np.abs(session).mean()),
                  "pipeline_error_control_deg": float(np.abs(gt_ctl[a] - true_c[a]).mean()),
                  "largest_session_difference": {
                      "coordinate": ANGLE_COLUMNS[int(np.argmax(np.abs(session).mean(axis=0)))],
                      "deg": float(np.abs(session).mean(axis=0).max())}}
    keys = ("true_effect_deg", "pipeline_session_difference_deg", "pipeline_error_control_deg")
    return {"what": ("mean |true fatigue effect| (true target minus A's true control walk) against the run's "
                     "session-to-session difference of its own IK error (A's fatigued minus control walk, each "
                     "against its truth): a pipeline-derived fatigue effect carries both"),
            "mean": {k: float(np.mean([v[k] for v in per.values()])) for k in keys}, "per_subject": per}
