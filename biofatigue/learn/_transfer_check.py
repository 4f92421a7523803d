"""A trained CVAE against true fatigue transfers (synthetic data with known ground truth).

The generator of ``biofatigue dataset synth`` can write, for every ordered pair of subjects
(A, B), A's fatigued walk regenerated with B's fatigue profile (A's body, gait style, course and
stride variability; only the fatigue is B's): ``truth/transfer/<A>__<B>/<visit>_fatigue_*``.
That is the true answer to "what would A's fatigued walking look like with B's fatigue", which is
what the decoder is asked when it decodes A's control stance with B's label.

Rule: for every held-out control stance of A (the CVAE's own split) and every subject B, the
stance is decoded with every label (z = 0). The case is correct when the label whose output is
closest (MSE over the normalised stance) to the mean true transfer stance A -> B is B. The
targets' torques are OpenSim inverse dynamics of the true motions (with the run's model of A and
the ID stage's defaults); their stances come from the true strides, treated like the run's
(heading-canonical, flagged strides excluded). B = A uses A's true fatigued walk.

A second rule compares fatigue *effects*, which removes what the IMU pipeline changes in both
conditions alike (IK and ID errors of the run's torques against torques of the true motion): the
target of A's stance x for B is ``x + (mean true A -> B stance - mean true control stance of A)``.

Two references come with it: the same rule for a decoder that ignores its input and returns label
L's mean fatigued training stance (subject identity alone), and, per case, R^2 of the decoded
stance and of the unchanged control stance against the target (does decoding move towards it?).
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from biofatigue.core.layout import ID_FILE, IK_FILE, MODEL_FILE, foot_strides_file
from biofatigue.errors import ValidationError
from biofatigue.learn._data import cvae_split, load_run
from biofatigue.core.metrics import r2_per_channel
from biofatigue.learn._pipeline import _nanmean, closest_label
from biofatigue.provenance import write_json_atomic, write_run_record, atomic_path
from biofatigue.dynamics import InverseDynamics
from biofatigue.io import read_table
from biofatigue.learn._models import load_model
from biofatigue.progress import progress

log = logging.getLogger(__name__)

RESULT_FILE = "cvae_transfer.json"
FIGURE_FILE = "cvae_transfer.png"


def truth_root_of(run_dir: Path) -> Path:
    """``<dataset_root>/truth`` of the tree a run directory was preprocessed from (``run.json``)."""
    record = run_dir / "run.json"
    try:
        root = json.loads(record.read_text(encoding="utf-8")).get("dataset_root")
    except (FileNotFoundError, json.JSONDecodeError):
        root = None
    if not root:
        raise ValidationError("cannot tell where the run's dataset is; give --truth", path=record,
                              column="dataset_root", expected="the dataset root of the run", actual=root)
    return Path(root) / "truth"


def _target_files(truth: Path, a: str, b: str | None, visit: str, feet: tuple[str, ...]
                  ) -> tuple[Path, dict[str, Path]]:
    """Motion and stride files of A's walk with B's fatigue (B = None: A's true control walk)."""
    folder = truth / a if b in (a, None) else truth / "transfer" / f"{a}__{b}"
    part = f"{visit}_control" if b is None else f"{visit}_fatigue"
    motion = folder / f"{part}_coordinates.mot"
    strides = {f: folder / f"{part}_{f}_foot_strides.csv" for f in feet}
    for path in (motion, *strides.values()):
        if not path.is_file():
            raise ValidationError("true transfer target missing", path=path,
                                  expected="a tree from `biofatigue dataset synth` with transfer motions "
                                           "(write_transfer_motions, on in the demo preset)",
                                  actual="absent")
    return motion, strides


def _write_target_trial(out: Path, motion: Path, strides: dict[str, Path], model: Path) -> None:
    """A run-directory trial of a true motion: ik.mot (the truth), id.sto (OpenSim ID), strides."""
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(motion, out / IK_FILE)
    stage = InverseDynamics().run(read_table(motion), model)
    stage.write(out / ID_FILE)
    for foot, path in strides.items():
        shutil.copyfile(path, out / foot_strides_file(foot))


def evaluate_transfer(run_dir: str | Path, truth_root: str | Path | None = None, *, visit: str = "st",
                      max_stances_per_subject: int = 20, seed: int = 0,
                      out_dir: str | Path | None = None,
                      keep_targets: str | Path | None = None) -> dict[str, Any]:
    """Score ``RUN_DIR/models/cvae`` against the true transfers of a synthetic tree.

    Parameters
    ----------
    run_dir
        Run directory with a trained CVAE (``biofatigue train``).
    truth_root
        The tree's ``truth/`` folder; default: ``<dataset_root>/truth`` from ``RUN_DIR/run.json``.
    visit
        Visit of the control stances and the targets.
    max_stances_per_subject
        Held-out control stances of each subject A used (seeded choice when there are more).
    seed
        Seed of that choice.
    out_dir
        Where ``cvae_transfer.json`` and ``cvae_transfer.png`` go; default ``RUN_DIR/models/evaluation``.
    keep_targets
        Write the targets there as a run directory (``<A>__<B>/<visit>_fatigue/`` and
        ``<A>__control/<visit>_control/`` with ik.mot, id.sto, strides) instead of a temporary one.

    Returns
    -------
    dict
        The figures written to ``cvae_transfer.json`` (module doc for the rule).
    """
    run_dir = Path(run_dir)
    truth = Path(truth_root) if truth_root is not None else truth_root_of(run_dir)
    cvae = _trained_cvae(run_dir)
    stances, pairs, split, chosen = _held_out_stances(cvae, run_dir, visit, max_stances_per_subject, seed)
    target_mean, groups = _true_target_means(truth, run_dir, cvae, chosen, visit, keep_targets)
    cases = _decoded_cases(cvae, stances, pairs, split, chosen, target_mean)
    if not len(cases["pred"]):
        raise ValidationError("no held-out control stances to decode", path=run_dir, column="visit",
                              expected=f"held-out control stances of visit '{visit}'", actual=0)
    scores = _scores(cases, cvae.subjects)
    rules = ("rule", "rule_effect")
    result = {
        **{k: scores[k] for k in rules},
        "visit": visit, "truth_root": str(truth), "subjects": cvae.subjects,
        **{k: v for k, v in scores.items() if k not in rules},
        "n_target_stances": {k: int(len(v)) for k, v in groups.items()},
        "goal": {"accuracy": ">= 0.8"},
    }
    out = Path(out_dir) if out_dir is not None else run_dir / "models" / "evaluation"
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / RESULT_FILE, result)
    _figure(out / FIGURE_FILE, np.asarray(result["confusion_true_target_by_chosen_label"]),
            cvae.subjects, result)
    write_run_record(out, {"command": "models transfer", "run_dir": str(run_dir),
                           "truth_root": str(truth), "visit": visit,
                           "max_stances_per_subject": max_stances_per_subject,
                           "keep_targets": str(keep_targets) if keep_targets else None},
                     seed=seed, name=RESULT_FILE.replace(".json", ".run.json"))
    return result


def _trained_cvae(run_dir: Path):
    """``RUN_DIR/models/cvae``, refused when trained on fewer than two subjects."""
    cvae = load_model(run_dir / "models" / "cvae", "cvae")
    if len(cvae.subjects) < 2:
        raise ValidationError("a fatigue transfer needs at least two subjects (A's walk with B's "
                              "fatigue profile)", path=run_dir / "models" / "cvae" / "config.json",
                              column="subjects", expected=">= 2 subjects the CVAE was trained on",
                              actual=f"{len(cvae.subjects)}: {', '.join(cvae.subjects)}")
    return cvae


def _held_out_stances(cvae, run_dir: Path, visit: str, max_stances_per_subject: int, seed: int):
    """The run's stances, the CVAE's pairs and split, and each subject's chosen held-out control
    stances of ``visit`` (a seeded choice of at most ``max_stances_per_subject``)."""
    data_cfg = cvae.data_config
    stances = load_run(run_dir, data_cfg, accelerations=False)
    pairs, split = cvae_split(stances, data_cfg, int(cvae.config["seed"]))
    subjects = cvae.subjects
    if list(pairs.subjects) != subjects:
        raise ValidationError("the run's subjects differ from the CVAE's labels", path=run_dir,
                              expected=subjects, actual=list(pairs.subjects))
    held = split.test if split.test.any() else split.val
    rng = np.random.default_rng(seed)
    chosen: dict[str, np.ndarray] = {}
    idx = stances.index
    for a in subjects:
        nf = np.unique(pairs.nf[held & (pairs.label == subjects.index(a))])
        nf = nf[(idx["visit"].to_numpy()[nf] == visit)]
        chosen[a] = np.sort(rng.permutation(nf)[:max_stances_per_subject])
    return stances, pairs, split, chosen


def _true_target_means(truth: Path, run_dir: Path, cvae, chosen: dict[str, np.ndarray], visit: str,
                       keep_targets: str | Path | None):
    """Mean true stance (N m) of every walk A -> B and A's control, through the same data
    assembly as the run's stances; also the target stances' rows per walk."""
    data_cfg = cvae.data_config
    subjects = cvae.subjects
    feet = (data_cfg.foot,) if data_cfg.foot != "both" else ("left", "right")
    if keep_targets is not None and Path(keep_targets).is_dir() and any(Path(keep_targets).iterdir()):
        raise ValidationError("--keep-targets folder is not empty", path=keep_targets,
                              expected="a new or empty folder", actual="existing files")
    with tempfile.TemporaryDirectory(prefix="biofatigue-transfer-") as tmp:
        tmp_run = Path(keep_targets) if keep_targets is not None else Path(tmp)
        jobs = [(a, b) for a in subjects if len(chosen[a]) for b in [*subjects, None]]
        for a, b in progress(jobs, desc="true transfer targets (OpenSim ID)", unit="walk"):
            motion, strides = _target_files(truth, a, b, visit, feet)
            model = run_dir / a / f"{visit}_fatigue" / MODEL_FILE
            trial = f"{visit}_control" if b is None else f"{visit}_fatigue"
            _write_target_trial(tmp_run / f"{a}__{b or 'control'}" / trial, motion, strides,
                                model if model.is_file() else truth / a / "model.osim")
        targets = load_run(tmp_run, data_cfg, accelerations=False)
    groups = targets.index.groupby("subject").groups
    empty = sorted(f"{a}__{b or 'control'}" for a, b in jobs if f"{a}__{b or 'control'}" not in groups)
    if empty:
        raise ValidationError("a true target walk has no usable stance", path=truth, column="strides",
                              expected="straight strides that are not flagged", actual=", ".join(empty))
    target_mean = {key: targets.t[np.asarray(rows)].astype(np.float64).mean(axis=0)
                   for key, rows in groups.items()}  # N m
    return target_mean, groups


def _decoded_cases(cvae, stances, pairs, split, chosen: dict[str, np.ndarray],
                   target_mean: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per held-out stance of A and label B: the label whose decoding is closest to the target
    (``pred``), to the fatigue-effect target (``pred_eff``), the input-ignoring reference's choice
    (``pred_ref``), A's index per row and the R^2 figures."""
    subjects = cvae.subjects
    norm = cvae.normalization["torques"]
    # the input-ignoring reference: label L's mean fatigued training stance
    tn_run = norm.transform(stances.t)
    ref_means = np.stack([tn_run[np.unique(pairs.f[split.train & (pairs.label == k)])].mean(axis=0)
                          for k in range(len(subjects))])
    n_lab = len(subjects)
    pred, pred_eff, pred_ref, a_of_row = [], [], [], []
    r2_decoded, r2_unchanged = [], []
    for k_a, a in enumerate(subjects):
        rows = chosen[a]
        if not len(rows):
            continue
        x = stances.t[rows].astype(np.float64)
        decoded = np.stack([norm.transform(cvae.generate(x, k, mean=True)) for k in range(n_lab)], axis=1)
        true_f = np.stack([target_mean[f"{a}__{b}"] for b in subjects])  # (B, F, J) N m
        tgt = norm.transform(true_f)
        pred.append(closest_label(decoded, tgt))
        effect = true_f - target_mean[f"{a}__control"]  # true fatigue effect of each B on A
        pred_eff.append(closest_label(decoded, norm.transform(x[:, None] + effect[None])))
        pred_ref.append(closest_label(np.broadcast_to(ref_means, (len(rows),) + ref_means.shape), tgt))
        a_of_row.append(np.full(len(rows), k_a))
        xn = norm.transform(x)
        for b in range(n_lab):
            for i in range(len(rows)):
                r2_decoded.append(_nanmean(r2_per_channel(tgt[b], decoded[i, b])))
                r2_unchanged.append(_nanmean(r2_per_channel(tgt[b], xn[i])))
    return {"pred": pred, "pred_eff": pred_eff, "pred_ref": pred_ref, "a_of_row": a_of_row,
            "r2_decoded": r2_decoded, "r2_unchanged": r2_unchanged}


def _scores(cases: dict[str, Any], subjects: list[str]) -> dict[str, Any]:
    """Accuracies (all cases, other subjects', own subject's), baseline, R^2 and confusion."""
    n_lab = len(subjects)
    pred, pred_eff, pred_ref = (np.concatenate(cases[k]) for k in ("pred", "pred_eff", "pred_ref"))
    true = np.broadcast_to(np.arange(n_lab), pred.shape)
    own = true == np.concatenate(cases["a_of_row"])[:, None]
    confusion = np.zeros((n_lab, n_lab), dtype=int)  # [true B, chosen label]
    np.add.at(confusion, (true.ravel(), pred.ravel()), 1)

    def shares(p: np.ndarray) -> dict[str, float]:
        ok = p == true

        def share(x: np.ndarray) -> float | None:  # None, not nan, for no case at all
            return float(x.mean()) if x.size else None

        return {"all": share(ok), "other_subjects": share(ok[~own]), "own_subject": share(ok[own])}

    return {
        "rule": ("for each held-out control stance of A and each subject B: decode with every label "
                 "(z = 0); correct when the output closest (MSE, normalised) to the mean true "
                 "transfer stance A -> B (A's walk regenerated with B's fatigue profile, OpenSim ID) "
                 "is label B's"),
        "rule_effect": ("the same with the target x + (mean true A -> B stance - mean true control "
                        "stance of A): fatigue effects compared, the pipeline's errors common to both "
                        "conditions removed"),
        "n_control_stances": int(len(pred)), "n_cases": int(pred.size),
        "accuracy": shares(pred)["all"], "accuracy_split": shares(pred),
        "accuracy_effect": shares(pred_eff)["all"], "accuracy_effect_split": shares(pred_eff),
        "chance": 1.0 / n_lab,
        "baseline_subject_mean": shares(pred_ref)["all"],
        "baseline_note": "the first rule for a decoder that ignores its input and returns label L's "
                         "mean fatigued training stance",
        "r2_decoded_vs_target_mean": float(np.mean(cases["r2_decoded"])),
        "r2_unchanged_control_vs_target_mean": float(np.mean(cases["r2_unchanged"])),
        "per_target_subject_accuracy": {b: float(np.mean(pred[:, k] == k)) for k, b in enumerate(subjects)},
        "confusion_true_target_by_chosen_label": confusion.tolist(),
    }


def _figure(path: Path, confusion: np.ndarray, subjects: list[str], result: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.8))
    share = confusion / np.maximum(confusion.sum(axis=1, keepdims=True), 1)
    im = ax.imshow(share, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(len(subjects)), subjects, rotation=60, fontsize=7)
    ax.set_yticks(range(len(subjects)), subjects, fontsize=7)
    ax.set_xlabel("label whose decoding is closest")
    ax.set_ylabel("true target: A's walk with this subject's fatigue")
    ax.set_title(f"CVAE vs true transfers: {100 * result['accuracy']:.0f} % "
                 f"(subject-mean decoder {100 * result['baseline_subject_mean']:.0f} %)", fontsize=9)
    fig.colorbar(im, ax=ax, label="share of cases")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
