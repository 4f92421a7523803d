"""``biofatigue train``: data assembly, training and evaluation of the four learned models.

Writes ``RUN_DIR/models/<name>/`` per model (see :mod:`biofatigue.learn._checkpoint`),
``RUN_DIR/models/fatigue_profile/`` and ``RUN_DIR/models/data_summary.json``. The resumable
training state lives in ``RUN_DIR/models/.training/<name>/`` until the model is complete.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any
import shutil

import numpy as np

from biofatigue import consts
from biofatigue.errors import ValidationError
from biofatigue.learn._checkpoint import save_model
from biofatigue.learn._config import MODEL_NAMES, LearnConfig
from biofatigue.learn._data import (DURATION_COLUMN, Normalizer, Split, StanceSet, cvae_split,
                                    evaluation_stances, load_run, overlapping, save_fatigue_profile, stance_split, stances_of_foot,
                                    surrogate_split, write_data_summary)
from biofatigue.core.metrics import r2_per_channel, rmse_per_channel
from biofatigue.learn._train import config_key, fit
from biofatigue.learn._models import build_net
from biofatigue.intensity import joint_columns

log = logging.getLogger(__name__)


def resolve_device(device: str) -> str:
    """``cpu`` or an available CUDA device; asking for CUDA without one is a ValidationError."""
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValidationError("CUDA requested but torch sees no GPU", column="device",
                              expected="cpu (no CUDA device available)", actual=device)
    return device


def parse_models(text: str | Iterable[str]) -> list[str]:
    """``"id,fd"`` -> ["id", "fd"] in training order; unknown names are a ValidationError."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text) if n.strip()]
    for n in names:
        if n not in MODEL_NAMES:
            raise ValidationError("unknown model", column="models", expected=f"any of {MODEL_NAMES}",
                                  actual=n)
    if not names:
        raise ValidationError("no model to train", column="models", expected=MODEL_NAMES, actual=text)
    return [n for n in MODEL_NAMES if n in names]


def _per(columns, values) -> dict[str, float]:
    return {c: float(v) for c, v in zip(columns, values)}


def _nanmean(values) -> float:
    v = np.asarray(values, float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")


# ------------------------------------------------------------------------------------------
# One model each

def _tensors(device: str, *arrays: np.ndarray):
    import torch

    return tuple(torch.as_tensor(np.ascontiguousarray(a), device=device) for a in arrays)


def _mse_loss(net, batch, _epochs, _training):
    import torch

    x, y = batch
    loss = torch.nn.functional.mse_loss(net(x), y)
    return loss, {}


def _predict(net, x: np.ndarray, device: str, batch: int = 256) -> np.ndarray:
    import torch

    net.eval()
    out = []
    with torch.no_grad():
        for s in range(0, len(x), batch):
            out.append(net(_tensors(device, x[s:s + batch])[0]).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0,) + x.shape[1:])


def _seeded_net(name: str, section, shapes: dict, seed: int):
    """Build a network with its initial weights drawn from ``seed`` (not from prior RNG use)."""
    import torch

    torch.manual_seed(seed)
    return build_net(name, section, shapes)


def _data_key(*arrays: np.ndarray) -> list[float]:
    return [round(float(np.asarray(a, np.float64).sum()), 3) for a in arrays] + [a.shape[0] for a in arrays]


class _Context:
    """Shared state of one ``train`` run."""

    def __init__(self, run_dir: Path, cfg: LearnConfig, device: str, restart: bool,
                 epoch_callback: Callable[[str, int, dict], None] | None) -> None:
        self.run_dir, self.cfg, self.device, self.restart = run_dir, cfg, device, restart
        self.epoch_callback = epoch_callback
        self.models_dir = run_dir / "models"
        #: mask over the conditional models' stances kept out of training (evaluation holdout)
        self.held_out: np.ndarray | None = None

    def fit(self, name: str, net, loss_fn, train, val, section, key_extra, min_epochs: int = 0):
        state_dir = self.models_dir / ".training" / name
        if self.restart:
            shutil.rmtree(state_dir, ignore_errors=True)
        key = config_key({"name": name, "section": {**dataclasses.asdict(section),
                                                    "train": {**dataclasses.asdict(section.train), "epochs": None}},
                          "data": dataclasses.asdict(self.cfg.data), "seed": self.cfg.seed,
                          "extra": key_extra})
        cb = None if self.epoch_callback is None else (lambda e, row: self.epoch_callback(name, e, row))
        import torch

        torch.manual_seed(self.cfg.seed)
        return fit(net, loss_fn, train, val, section.train, seed=self.cfg.seed, device=self.device,
                   state_dir=state_dir, key=key, desc=f"train {name}", epoch_callback=cb,
                   min_epochs=min_epochs)

    def save(self, name: str, net, section, shapes, normalization, metrics, result, split: Split | None):
        metrics = {**metrics, "training": {
            "epochs_run": result.epochs_run, "best_epoch": result.best_epoch,
            "best_val_loss": result.best_val_loss, "stopped_early": result.stopped_early,
            "resumed_from_epoch": result.resumed_from_epoch, "history": result.history,
        }}
        if split is not None:
            metrics["split"] = split.to_dict()
        return save_model(self.models_dir / name, name, net.state_dict(), section=section, shapes=shapes,
                          normalization=normalization, metrics=metrics, seed=self.cfg.seed,
                          data=dataclasses.asdict(self.cfg.data), extra={"device_trained": self.device})


def _surrogate(ctx: _Context, name: str, stances: StanceSet, split: Split) -> Path:
    section = ctx.cfg.model(name)
    use_d = ctx.cfg.data.include_stance_duration
    per_kg, per_height = ctx.cfg.data.torques_per_kg, ctx.cfg.data.torques_per_height
    # torques per kg of body mass (and m of height; DataConfig); metrics below are in N m again
    scale = stances.torque_scale(per_kg, per_height, f"surrogate {name.upper()} with torques per kg"
                                 + (" and m" if per_height else ""))[:, None, None]
    t = (stances.t / scale).astype(np.float32)
    if name == "id":
        x_cols, y, y_cols = list(stances.q_columns), t, list(stances.t_columns)
        if ctx.cfg.data.acceleration_input:
            x_cols += list(stances.a_columns)
        x = stances.features(x_cols)
    else:
        x, y, x_cols, y_cols = t, stances.q, list(stances.t_columns), list(stances.q_columns)
    if use_d:
        x = np.concatenate([x, stances.duration()], axis=2)
        x_cols = x_cols + [DURATION_COLUMN]
    nx, ny = Normalizer.fit(x[split.train], x_cols), Normalizer.fit(y[split.train], y_cols)
    xn, yn = nx.transform(x), ny.transform(y)
    shapes = {"n_in": len(x_cols), "n_out": len(y_cols), "n_frames": int(x.shape[1]),
              "input_columns": x_cols, "output_columns": y_cols}
    net = _seeded_net(name, section, shapes, ctx.cfg.seed)
    result = ctx.fit(name, net, _mse_loss, _tensors(ctx.device, xn[split.train], yn[split.train]),
                     _tensors(ctx.device, xn[split.val], yn[split.val]), section,
                     {"split": split.to_dict(), "data": _data_key(x[split.train], y[split.train])})
    test = split.test if split.test.any() else split.val
    y_hat = ny.inverse(_predict(net, xn[test], ctx.device))
    y_true = y[test]
    if name == "id":  # back to N m
        y_hat, y_true = y_hat * scale[test], stances.t[test]
    r2, rmse = r2_per_channel(y_true, y_hat), rmse_per_channel(y_true, y_hat)
    metrics: dict[str, Any] = {
        "evaluated_on": "held-out subjects" if split.test.any() else
                        "validation stances of the training subjects (only one subject)",
        "test_subjects": list(split.test_subjects), "n_test_stances": int(test.sum()),
        "feet": sorted(set(stances.index["foot"])),
        "mirrored_stances": int(stances.index["mirrored"].sum()),
        "r2": _per(y_cols, r2), "r2_mean": _nanmean(r2), "rmse": _per(y_cols, rmse),
    }
    if name == "id":
        metrics["rmse_unit"] = "N m (N for pelvis forces)"
        metrics["trained_on"] = ("torques per kg body mass and m body height" if per_kg and per_height
                                 else "torques per kg body mass" if per_kg else "torques in N m")
        metrics["goal"] = {"r2_mean": ">= 0.9"}
    else:
        rot = [i for i, c in enumerate(y_cols) if c not in consts.TRANSLATIONAL_COORDINATES]
        tra = [i for i, c in enumerate(y_cols) if c in consts.TRANSLATIONAL_COORDINATES]
        metrics["rmse_deg"] = {y_cols[i]: float(rmse[i]) for i in rot}
        metrics["rmse_deg_mean"] = float(np.mean(rmse[rot])) if rot else float("nan")
        metrics["rmse_deg_max"] = float(np.max(rmse[rot])) if rot else float("nan")
        metrics["rmse_m"] = {y_cols[i]: float(rmse[i]) for i in tra}
        metrics["goal"] = {"rmse_deg_mean": "<= 3"}
    log.info("%s: mean R^2 %.3f on %s", name, metrics["r2_mean"], metrics["evaluated_on"])
    return ctx.save(name, net, section, shapes, {"inputs": nx.to_dict(), "outputs": ny.to_dict()},
                    metrics, result, split)


def _cvae_loss(beta_max: float, warmup_epochs: int, n_elements: int):
    def loss_fn(net, batch, epochs_done, _training):
        import torch

        from biofatigue.learn._nets import kl_per_dim

        t_nf, t_f, lab = batch
        t_hat, mu, logvar = net(t_nf, t_f, lab)
        rec = torch.nn.functional.mse_loss(t_hat, t_f)
        # KL of the whole latent per sample, scaled like the per-element MSE (ELBO / (F * J)).
        kl = kl_per_dim(mu, logvar).sum(dim=1).mean() / n_elements
        beta = beta_max if not math.isfinite(epochs_done) else (
            beta_max * min(1.0, epochs_done / warmup_epochs) if warmup_epochs > 0 else beta_max)
        return rec + beta * kl, {"rec": float(rec.detach()), "kl": float(kl.detach()), "beta": beta}
    return loss_fn


def _cvae(ctx: _Context, stances: StanceSet) -> Path:
    from biofatigue.learn._nets import kl_per_dim

    section = ctx.cfg.cvae
    pairs, split = cvae_split(stances, ctx.cfg.data, ctx.cfg.seed)
    cols = list(stances.t_columns)
    train_idx = np.unique(np.concatenate([pairs.nf[split.train], pairs.f[split.train]]))
    norm = Normalizer.fit(stances.t[train_idx], cols)
    tn = norm.transform(stances.t)
    a_nf, a_f, lab = tn[pairs.nf], tn[pairs.f], pairs.label.astype(np.int64)
    shapes = {"n_channels": len(cols), "n_frames": int(tn.shape[1]), "n_labels": len(pairs.subjects),
              "columns": cols, "subjects": list(pairs.subjects)}
    net = _seeded_net("cvae", section, shapes, ctx.cfg.seed)
    net.set_normalization(norm.mean, norm.std)
    if section.label_profile:
        net.init_label_profile(*_tensors("cpu", a_nf[split.train], a_f[split.train], lab[split.train]))
    n_el = tn.shape[1] * tn.shape[2]
    result = ctx.fit("cvae", net, _cvae_loss(section.beta_max, section.beta_warmup_epochs, n_el),
                     _tensors(ctx.device, a_nf[split.train], a_f[split.train], lab[split.train]),
                     _tensors(ctx.device, a_nf[split.val], a_f[split.val], lab[split.val]),
                     section, {"split": split.to_dict(), "data": _data_key(a_nf[split.train], a_f[split.train])},
                     min_epochs=section.beta_warmup_epochs)
    net.eval()
    test = split.test if split.test.any() else split.val
    metrics = _cvae_metrics(net, section, ctx.device, a_nf[test], a_f[test], lab[test], tn, stances,
                            pairs, split, norm, ctx.cfg.seed, kl_per_dim)
    metrics["pairing"] = ("control and fatigue stances of the same subject, visit and foot, matched by "
                          "normalised progress through the session (n = max(n_control, n_fatigue))")
    metrics["n_pairs"] = int(len(pairs.nf))
    return ctx.save("cvae", net, section, shapes, {"torques": norm.to_dict()}, metrics, result, split)


def _cvae_metrics(net, section, device, t_nf, t_f, lab, tn, stances, pairs, split, norm, seed,
                  kl_per_dim) -> dict[str, Any]:
    import torch

    x_nf, x_f, x_l = _tensors(device, t_nf, t_f, lab)
    with torch.no_grad():
        mu, logvar = net.encode(x_nf, x_f, x_l)
        kl = kl_per_dim(mu, logvar).mean(dim=0).cpu().numpy()
        recon = net.decode(mu, x_nf, x_l).cpu().numpy()
        prior_mean = net.decode(torch.zeros_like(mu), x_nf, x_l).cpu().numpy()
        gen = torch.Generator().manual_seed(seed)
        samples = np.stack([
            net.decode(torch.randn(mu.shape, generator=gen).to(device), x_nf, x_l).cpu().numpy()
            for _ in range(section.n_z_samples)])
    cols = list(stances.t_columns)
    phys = lambda a: norm.inverse(a)  # noqa: E731
    r2_post = r2_per_channel(phys(t_f), phys(recon))
    r2_prior = r2_per_channel(phys(t_f), phys(prior_mean))
    z_var = float(samples.var(axis=0).mean())
    data_var = float(t_f.reshape(-1, t_f.shape[-1]).var(axis=0).mean())
    accuracy, n_cases = _conditioning_accuracy(net, device, t_nf, tn, pairs, split, seed)
    own_accuracy = _own_stance_conditioning(net, device, t_nf, t_f, lab)
    baseline_own = _subject_mean_baseline(tn, pairs, split, t_f, lab)
    return {
        "evaluated_on": "held-out pairs of every subject", "n_test_pairs": int(len(t_nf)),
        "r2_posterior": _per(cols, r2_post), "r2_posterior_mean": _nanmean(r2_post),
        "r2_prior_mean_z0": _per(cols, r2_prior), "r2_prior_mean_z0_mean": _nanmean(r2_prior),
        "identity_baseline_r2_mean": _nanmean(r2_per_channel(phys(t_f), phys(t_nf))),
        "kl_per_dim": kl.tolist(), "kl_total": float(kl.sum()),
        "active_latent_dims": int((kl > 0.01).sum()),
        "output_variance_across_z": z_var, "data_variance": data_var,
        "output_variance_ratio": z_var / data_var if data_var > 0 else float("nan"),
        "posterior_collapse_note": ("variance of decoder outputs over z ~ N(0, I) (normalised units) "
                                    "relative to the data's variance; near 0 = collapsed"),
        "conditioning_accuracy": accuracy, "conditioning_cases": n_cases,
        "conditioning_chance": 1.0 / len(pairs.subjects),
        "conditioning_rule": ("for each held-out control stance (subject A) and each subject B: decode "
                              "with every label (z = 0); correct when the label whose output is closest "
                              "(MSE) to B's mean held-out fatigued stance is B"),
        "conditioning_accuracy_own_stance": own_accuracy,
        "conditioning_rule_own_stance": ("for each held-out pair (control stance, fatigued stance) "
                                         "of subject B: decode the control stance with every label "
                                         "(z = 0); correct when the output closest (MSE) to the "
                                         "paired true fatigued stance is label B's"),
        "baseline_own_stance_subject_mean": baseline_own,
        "baseline_note": ("the own-stance rule scored for a decoder that ignores its input and returns "
                          "the label's mean fatigued training stance: how far subject identity alone "
                          "goes on this data"),
        "goal": {"conditioning_accuracy": ">= 0.8", "conditioning_accuracy_own_stance": ">= 0.8"},
    }


def _label_mean_fatigued(tn, pairs, mask, fallback=None) -> np.ndarray:
    """(S, F, J) mean of each label's fatigued stances among the pairs in ``mask`` (else among
    those in ``fallback``; inf where a label has none)."""
    means = []
    for b in range(len(pairs.subjects)):
        idx = np.unique(pairs.f[mask & (pairs.label == b)])
        if len(idx) == 0 and fallback is not None:
            idx = np.unique(pairs.f[fallback & (pairs.label == b)])
        means.append(tn[idx].mean(axis=0) if len(idx) else np.full(tn.shape[1:], np.inf))
    return np.stack(means)


def closest_label(decoded: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The conditioning rules' decision: per stance and target, the label decoded closest.

    Parameters
    ----------
    decoded
        (n, L, F, J): each stance decoded with each of the L labels (normalised units).
    targets
        (n, B, F, J) or (B, F, J): B targets per stance (or the same B for every stance).

    Returns
    -------
    numpy.ndarray
        (n, B) integer: for each stance and target, the label whose decoding is closest (MSE)
        to it; a case is correct where that is the target's own label.
    """
    decoded = np.asarray(decoded, np.float64)
    targets = np.asarray(targets, np.float64)
    if targets.ndim == 3:
        targets = np.broadcast_to(targets, (decoded.shape[0],) + targets.shape)
    if decoded.ndim != 4 or targets.shape[0] != decoded.shape[0] or targets.shape[2:] != decoded.shape[2:]:
        raise ValidationError("decodings and targets do not match", expected="(n, L, F, J) and (n, B, F, J)",
                              actual=(decoded.shape, targets.shape))
    d = decoded.reshape(decoded.shape[0], decoded.shape[1], -1)
    t = targets.reshape(targets.shape[0], targets.shape[1], -1)
    # dist[i, l, b] = |d_il - t_ib|^2, expanded so that no (n, L, B, F, J) array is formed
    dist = ((d ** 2).sum(axis=2)[:, :, None] - 2.0 * np.einsum("nlk,nbk->nlb", d, t)
            + (t ** 2).sum(axis=2)[:, None, :])
    return dist.argmin(axis=1)


def _subject_mean_baseline(tn, pairs, split, t_f, lab) -> float:
    """Own-stance rule for the input-ignoring decoder 'mean fatigued training stance of label L'."""
    means = _label_mean_fatigued(tn, pairs, split.train)  # (S, F, J)
    if not len(t_f):
        return float("nan")
    best = closest_label(np.broadcast_to(means, (len(t_f),) + means.shape), t_f[:, None])[:, 0]
    return float(np.mean(best == lab))


def _decode_with_every_label(net, device, t_nf) -> np.ndarray:
    """(n, n_labels, F, J) decodings of (n, F, J) control stances, one per label, at z = 0."""
    import torch

    out = []
    with torch.no_grad():
        for i in range(len(t_nf)):
            x = torch.as_tensor(t_nf[i:i + 1], device=device).expand(net.n_labels, -1, -1)
            out.append(net.decode(torch.zeros(net.n_labels, net.latent_dim, device=device), x,
                                  torch.arange(net.n_labels, device=device)).cpu().numpy())
    return np.stack(out)


def _own_stance_conditioning(net, device, t_nf, t_f, lab) -> float:
    """Share of held-out pairs whose own fatigued stance is decoded best with their own label."""
    if not len(t_nf):
        return float("nan")
    best = closest_label(_decode_with_every_label(net, device, t_nf), t_f[:, None])[:, 0]
    return float(np.mean(best == lab))


def _conditioning_accuracy(net, device, t_nf, tn, pairs, split, seed, max_per_subject=20):
    subjects = list(pairs.subjects)
    # each subject's mean held-out fatigued stance (all its pairs when none is held out)
    refs = _label_mean_fatigued(tn, pairs, split.test, fallback=np.ones(len(pairs.nf), bool))
    rng = np.random.default_rng(seed)
    test_lab = pairs.label[split.test if split.test.any() else split.val]
    chosen = []
    for b in range(len(subjects)):
        i = np.flatnonzero(test_lab == b)
        chosen.extend(rng.permutation(i)[:max_per_subject].tolist())
    if not chosen:
        return float("nan"), 0
    # best[i, b]: the label decoded closest to subject b's reference, for stance i
    best = closest_label(_decode_with_every_label(net, device, t_nf[sorted(chosen)]), refs)
    return float(np.mean(best == np.arange(len(subjects)))), int(best.size)


def _fusion_ae(ctx: _Context, stances: StanceSet) -> Path:
    section = ctx.cfg.fusion_ae
    split = stance_split(stances.index["subject"].to_numpy(), ctx.cfg.data, ctx.cfg.seed)
    held = ctx.held_out
    if held is not None and held.any():  # the evaluation's stances (DataConfig.evaluation_holdout)
        split = dataclasses.replace(split, train=split.train & ~held, val=split.val & ~held)
    cols = list(stances.t_columns)
    norm = Normalizer.fit(stances.t[split.train], cols)
    tn = norm.transform(stances.t)
    shapes = {"n_channels": len(cols), "n_frames": int(tn.shape[1]), "columns": cols}
    net = _seeded_net("fusion_ae", section, shapes, ctx.cfg.seed)
    x_train = tn[split.train]
    if section.capacity_floor < 1.0:
        x_train = np.concatenate([x_train, norm.transform(
            capacity_scaled(stances.t[split.train], cols, section.capacity_floor, ctx.cfg.seed))])
    if section.linear_path:
        import torch

        net.init_linear_path(torch.as_tensor(x_train))
    result = ctx.fit("fusion_ae", net, _mse_loss, _tensors(ctx.device, x_train, x_train),
                     _tensors(ctx.device, tn[split.val], tn[split.val]), section,
                     {"split": split.to_dict(), "data": _data_key(x_train)})
    test = split.test if split.test.any() else split.val
    rec = norm.inverse(_predict(net, tn[test], ctx.device))
    r2 = r2_per_channel(stances.t[test], rec)
    metrics = {"evaluated_on": "held-out stances of every subject", "n_test_stances": int(test.sum()),
               "r2": _per(cols, r2), "r2_mean": _nanmean(r2),
               "rmse": _per(cols, rmse_per_channel(stances.t[test], rec)),
               "goal": {"r2_mean": ">= 0.95"}}
    return ctx.save("fusion_ae", net, section, shapes, {"torques": norm.to_dict()}, metrics, result, split)


def capacity_scaled(t: np.ndarray, columns: list[str], floor: float, seed: int) -> np.ndarray:
    """(N, F, C) torques with each stance's joint torques times a factor per joint drawn
    uniformly from [floor, 1] (what the 3CC-lambda's RC_d does within a stance: its time
    constants are minutes); the other columns (pelvis residuals) unchanged. Seeded."""
    joints = [columns.index(c) for c in joint_columns(columns)]
    rng = np.random.default_rng([int(seed), 3])
    scale = np.ones((t.shape[0], 1, t.shape[2]))
    scale[:, 0, joints] = rng.uniform(floor, 1.0, size=(t.shape[0], len(joints)))
    return (t * scale).astype(t.dtype)


def train_models(run_dir: str | Path, cfg: LearnConfig | None = None,
                 models: Iterable[str] | str = MODEL_NAMES, *, restart: bool = False,
                 epoch_callback: Callable[[str, int, dict], None] | None = None) -> dict[str, Path]:
    """Train the requested models on a run directory; return {name: model folder}.

    Parameters
    ----------
    run_dir
        A preprocessing run directory (``<subject>/<visit>_<condition>/{ik.mot,id.sto,strides.csv}``).
    cfg
        Training configuration (:func:`biofatigue.learn.load_config`); defaults when ``None``.
    models
        Any of ``id, fd, cvae, fusion_ae``.
    restart
        Discard a saved training state instead of resuming from it.
    epoch_callback
        ``callback(model_name, epoch, history_row)`` after every epoch (after the state is saved).
    """
    cfg = cfg or LearnConfig()
    run_dir = Path(run_dir)
    names = parse_models(models)
    device = resolve_device(cfg.device)
    if cfg.threads:
        import torch

        torch.set_num_threads(cfg.threads)
    # the surrogates may use other feet than the conditional models (DataConfig.surrogate_foot),
    # and only the surrogate ID takes the accelerations; the run directory is read once when the
    # conditional models' stances are a subset of the surrogates'
    stances = sur_stances = None
    if {"id", "fd"} & set(names):
        sur_stances = load_run(run_dir, cfg.data.for_surrogates(),
                               accelerations=cfg.data.acceleration_input and "id" in names)
        stances = stances_of_foot(sur_stances, cfg.data.for_surrogates(), cfg.data)
    if stances is None:
        stances = load_run(run_dir, cfg.data, accelerations=False)
    sur_stances = stances if sur_stances is None else sur_stances
    ctx = _Context(run_dir, cfg, device, restart, epoch_callback)
    sur_split = surrogate_split(sur_stances, cfg.data, cfg.seed)
    # the evaluation's source stances are kept out of every model's training (DataConfig)
    held = evaluation_stances(stances, cfg.data, cfg.seed)
    if held.size:
        out_of = overlapping(sur_stances, stances, held)
        sur_split = dataclasses.replace(sur_split, train=sur_split.train & ~out_of, val=sur_split.val & ~out_of)
    ctx.held_out = overlapping(stances, stances, held)
    out: dict[str, Path] = {}
    conditions = set(stances.index["condition"])
    if {"control", "fatigue"} <= conditions:
        save_fatigue_profile(ctx.models_dir / "fatigue_profile", stances)
    write_data_summary(ctx.models_dir / "data_summary.json", stances, {"surrogates": sur_split},
                       surrogate_stances=sur_stances)
    for name in names:
        if name in ("id", "fd"):
            out[name] = _surrogate(ctx, name, sur_stances, sur_split)
        elif name == "cvae":
            out[name] = _cvae(ctx, stances)
        else:
            out[name] = _fusion_ae(ctx, stances)
    return out
