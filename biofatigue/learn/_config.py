"""Configuration of the learned stages: one dataclass per part, defaults in one place.

The defaults are the paper's training settings where it states them (Adam, learning rate 1e-3,
ReduceLROnPlateau, batch 32, 50 epochs for the CVAE, 20 for the FusionAE, 3 encoder blocks with
10 attention heads for the surrogates) and this project's choices where it does not (stated in
the field comments and in ``pipelines/train.toml``, which declares the same values).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
import math

from biofatigue import consts
from biofatigue.core.config import build_params, read_toml
from biofatigue.errors import ValidationError

MODEL_NAMES = ("id", "fd", "cvae", "fusion_ae")
#: Bumped when the meaning of a saved checkpoint changes; loading checks it.
CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class DataConfig:
    """How stances are taken from a run directory and split."""

    #: Which foot's stances [IC, FO) define the sequences: "right", "left" or "both" (both feet
    #: give two stance sets, each stance a separate sample). Used when ``strides.csv`` has a
    #: ``foot`` column, or per-foot files ``strides_right.csv`` / ``strides_left.csv`` exist.
    #: For the CVAE, FusionAE and fatigue profiles; the surrogates have ``surrogate_foot``.
    #: "right" by default. "both" doubles the data; its left stances are mirrored into
    #: right-foot form (``mirror_left``), but the two feet's stances overlap in double support,
    #: so held-out stances of the stance-level splits (CVAE, FusionAE) then share frames with
    #: training stances.
    foot: str = "right"
    #: With ``foot = "both"``: express every left-foot stance as its sagittal mirror image, a
    #: right-foot stance (``*_r`` <-> ``*_l`` swapped, lateral rotations and pelvis_tz negated;
    #: biofatigue/learn/_mirror.py), so that every column means the same in every sample (the
    #: stance leg is always ``_r``). False: left stances as recorded (a column such as
    #: ``knee_angle_r_moment`` then holds the stance knee in half the samples and the swing knee
    #: in the other half).
    mirror_left: bool = True
    #: Which foot's stances the surrogates (ID, FD) train and are tested on: "right", "left",
    #: "both" or "" (the same as ``foot``). "both" by default: twice the data, the left stances
    #: mirrored (``mirror_left``); the surrogates' test subjects are held out whole, so the
    #: overlap of the two feet's stances in double support cannot reach their test metrics.
    surrogate_foot: str = "both"
    frames_per_stance: int = consts.FRAMES_PER_STANCE
    #: Fraction of subjects held out (at least one) for the surrogates' test metrics.
    test_subject_fraction: float = 0.2
    #: Fraction of each training subject's stances held out for early stopping.
    val_fraction: float = 0.15
    #: Fraction of each subject's stances (or CVAE pairs) held out for the conditional models'
    #: test metrics (CVAE, FusionAE); the labels need every subject in training.
    test_stance_fraction: float = 0.15
    #: Give the surrogates the stance duration (s) as an extra input channel: in the normalised
    #: 300-frame domain the real-time accelerations that inverse dynamics depends on are only
    #: defined once the duration is known.
    include_stance_duration: bool = True
    #: Give the surrogate ID the accelerations inverse dynamics used as input channels
    #: (``consts.ACCELERATION_COLUMNS``: the pelvis's linear ones in m/s^2, its angular ones in
    #: its own frame and the joints' in rad/s^2). With IMU IK the pelvis translations stay at
    #: rest in ik.mot and ID takes their accelerations from the sacrum accelerometer: without
    #: them the leg and trunk torques, which depend on how the pelvis accelerates, are not a
    #: function of Q. The others are functions of Q, but a network learns them poorly from 300
    #: frames (held-out R^2 on the demo: README).
    acceleration_input: bool = True
    #: Stances shorter than this many original frames are dropped (event-detection glitches).
    min_stance_frames: int = 5
    #: Remove each stance's walking direction (pelvis heading about the vertical, horizontal
    #: start position) from the pelvis coordinates and generalized forces, so that stances
    #: walked "out" and "back" along a course look alike (biofatigue/learn/_heading.py).
    canonical_heading: bool = True
    #: Surrogate ID/FD see torques per kg of body mass (N m/kg, N/kg), the usual biomechanical
    #: normalisation: subjects of different mass then share one Q <-> T relation. Needs each
    #: subject's mass in RUN_DIR/subjects.csv (written by ``biofatigue preprocess``).
    torques_per_kg: bool = True
    #: With ``torques_per_kg``: divide by the body height (m) too, N m/(kg m), the size
    #: normalisation of gait moments (Hof 1996, Gait Posture 4:222): gravity and linear
    #: acceleration moments grow with mass x segment length. Needs each subject's height in
    #: RUN_DIR/subjects.csv (``height_cm``, written by ``biofatigue preprocess``).
    torques_per_height: bool = True
    #: Surrogates: train on the first N training subjects only (sorted by id; 0 = all), the
    #: held-out test subjects unchanged. For learning curves (``benchmarks/bench_learn.py
    #: --learning-curve``): how the held-out accuracy grows with the number of subjects.
    max_train_subjects: int = 0
    #: Keep the CVAE's held-out control and fatigue stances (its test pairs) out of every
    #: model's training, the surrogates' and the FusionAE's included (with the stances of the
    #: other foot that overlap them in time), so that ``biofatigue evaluate`` synthesizes from
    #: stances no model saw (:func:`biofatigue.learn.evaluation_stances`).
    evaluation_holdout: bool = True

    def for_surrogates(self) -> DataConfig:
        """This configuration with ``foot`` set to the surrogates' foot (``surrogate_foot``)."""
        return dataclasses.replace(self, foot=self.surrogate_foot or self.foot)


@dataclass(frozen=True)
class TrainSettings:
    """Optimisation settings shared by the four models (each section may override)."""

    epochs: int = 50
    batch_size: int = 32
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    #: ReduceLROnPlateau on the validation loss.
    lr_factor: float = 0.5
    lr_patience: int = 5
    min_lr: float = 1e-6
    #: Early stopping: stop after this many epochs without a better validation loss.
    early_stopping_patience: int = 10
    grad_clip_norm: float = 1.0


@dataclass(frozen=True)
class SurrogateConfig:
    """Surrogate ID (Q -> T) or FD (T -> Q): transformer encoder + fully connected head."""

    d_model: int = 80
    n_heads: int = 10
    n_layers: int = 3
    dim_feedforward: int = 256
    fc_hidden: int = 128
    dropout: float = 0.1
    #: Frames per token: 300 frames / 10 = 30 tokens keeps attention cheap on a CPU; each token's
    #: output head emits its 10 frames, so the model is still sequence-to-sequence at 300 frames.
    patch_frames: int = 10
    train: TrainSettings = field(default_factory=lambda: TrainSettings(epochs=100))


@dataclass(frozen=True)
class CVAEConfig:
    """Conditional VAE over 300-frame torque sequences, conditioned on the subject label."""

    latent_dim: int = 16
    hidden: int = 48
    label_dim: int = 8
    kernel_size: int = 9
    #: KL weight: linear warm-up from 0 to ``beta_max`` over ``beta_warmup_epochs`` epochs.
    beta_max: float = 0.5
    beta_warmup_epochs: int = 20
    #: Number of z samples for the output-variance (posterior-collapse) diagnostic.
    n_z_samples: int = 10
    #: The label selects a fatigue profile per joint over the stance (``profile_knots`` knots,
    #: linearly interpolated), applied to the control torques; the convolutional decoder adds a
    #: correction from z. Started at the (shrunk) least-squares fit on the training pairs.
    #: False: T_f = T_nf + correction only.
    label_profile: bool = True
    #: "ratio": T_f = F_L * T_nf in N m (the paper's F^S, a ratio of torques); "offset":
    #: T_f = T_nf + D_L, a torque added per joint and stance frame (N m; a posture change such
    #: as trunk flexion adds a gravity moment whatever the torque's size). On the demo the ratio
    #: scores higher on the subjects' own pairs, the offset on true transfers between subjects
    #: (``biofatigue models transfer``) and in ``biofatigue evaluate`` against the true targets
    #: (fatigue-effect r about 0.5 instead of 0.25 with B's profile on A), so the offset is the
    #: default; "ratio" reproduces the paper's F^S. Figures in the README.
    profile_kind: str = "offset"
    profile_knots: int = 30
    train: TrainSettings = field(default_factory=lambda: TrainSettings(epochs=50))


@dataclass(frozen=True)
class FusionAEConfig:
    """Plain autoencoder over 300-frame torque sequences (latent fusion)."""

    #: 256 (64 before): with one profile the residual chain's change is FD(AE(T_f)) - FD(AE(T_nf)),
    #: and a smaller latent drops the part of T_f - T_nf outside its subspace. On the demo the
    #: held-out reconstruction R^2 is 0.962 at 64, 0.981 at 128, 0.984 at 256, and the AE's
    #: error on the synthesized change 0.41, 0.26, 0.24 deg (a fatigue change of 0.83 deg).
    latent_dim: int = 256
    hidden: int = 64
    kernel_size: int = 9
    #: A linear encoder/decoder path beside the convolutions, initialised from the principal
    #: components of the training sequences (the convolutional path starts at zero; on the demo
    #: its training barely changes the held-out R^2 of the PCA start). 20 epochs of the paper's
    #: setting are too few for the convolutions alone on small data (see README).
    linear_path: bool = True
    #: Lowest residual capacity among the training inputs: every training stance is also given
    #: with its joint torques scaled per joint by factors drawn from [capacity_floor, 1], as the
    #: chain feeds the AE the 3CC-lambda's T_f+ = RC_d T_f (FI up to 1 - capacity_floor). 1.0:
    #: real torques only (the paper's AE), which distorts what the 3CC did (on the demo, Table II
    #: residual +AE+3CC FID 5.19 vs 4.90 with 0.5 at latent 256, 5.33 vs 4.90 at 128).
    capacity_floor: float = 0.5
    train: TrainSettings = field(default_factory=lambda: TrainSettings(epochs=20))


@dataclass(frozen=True)
class LearnConfig:
    """Everything ``biofatigue train`` needs; read from ``pipelines/train.toml``."""

    seed: int = 0
    device: str = "cpu"
    #: torch CPU threads (0: torch's default). 1 is faster on a machine shared with other work.
    threads: int = 0
    data: DataConfig = field(default_factory=DataConfig)
    id: SurrogateConfig = field(default_factory=SurrogateConfig)
    fd: SurrogateConfig = field(default_factory=SurrogateConfig)
    cvae: CVAEConfig = field(default_factory=CVAEConfig)
    fusion_ae: FusionAEConfig = field(default_factory=FusionAEConfig)

    def model(self, name: str):
        """The configuration section of model ``name`` (one of :data:`MODEL_NAMES`)."""
        if name not in MODEL_NAMES:
            raise ValidationError("unknown model", expected=f"one of {MODEL_NAMES}", actual=name)
        return getattr(self, name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def from_mapping(cls: type, mapping: dict[str, Any], *, prefix: str = "",
                 path: Path | None = None, base: Any = None):
    """Build dataclass ``cls`` from a (TOML) mapping, rejecting unknown keys and wrong types.

    The project's one TOML loader (:func:`biofatigue.core.config.build_params`), with the
    training sections' range rules (:func:`validate`) applied to every section. Missing keys
    keep the value of ``base`` (or the dataclass default). Errors name the dotted key.
    """
    where = prefix.rstrip(".")

    def locate(key: str) -> tuple[Path | None, None]:
        return path, None

    def check(section: Any, at: str) -> None:
        validate(section, path=path, prefix=f"{at}." if at else "")

    return build_params(cls, mapping, where, locate, base=base if base is not None else cls(), check=check,
                        context="training configuration")


#: Stated range [low, high] of every integer setting (sizes, counts, epochs). The upper bounds
#: keep a training configuration or a checkpoint's config.json from allocating what no machine
#: has (a re-hashed config.json with d_model = 10000000 would ask for ~19 GB); they are far above
#: anything a gait model of 300-frame stances needs.
SIZE_LIMITS: dict[str, dict[str, tuple[int, int]]] = {
    "DataConfig": {"frames_per_stance": (8, 10_000), "min_stance_frames": (1, 10_000),
                   "max_train_subjects": (0, 100_000)},
    "TrainSettings": {"epochs": (1, 100_000), "batch_size": (1, 65_536),
                      "lr_patience": (0, 100_000), "early_stopping_patience": (1, 100_000)},
    "SurrogateConfig": {"d_model": (1, 1024), "n_heads": (1, 64), "n_layers": (1, 32),
                        "dim_feedforward": (1, 8192), "fc_hidden": (1, 8192),
                        "patch_frames": (1, 10_000)},
    "CVAEConfig": {"latent_dim": (1, 1024), "hidden": (1, 4096), "label_dim": (1, 1024),
                   "kernel_size": (1, 101), "beta_warmup_epochs": (0, 100_000),
                   "n_z_samples": (2, 10_000), "profile_knots": (2, 10_000)},
    "FusionAEConfig": {"latent_dim": (1, 4096), "hidden": (1, 4096), "kernel_size": (1, 101)},
    "LearnConfig": {"seed": (0, 2**32 - 1), "threads": (0, 4096)},
}


def _check_ranges(cfg: Any, bad) -> None:
    """Every integer field within :data:`SIZE_LIMITS`, every float field finite."""
    limits = SIZE_LIMITS.get(type(cfg).__name__, {})
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, bool) or dataclasses.is_dataclass(value):
            continue
        if isinstance(value, float) and not math.isfinite(value):
            bad(f.name, "a finite number", value)
        if isinstance(value, int) and f.name in limits:
            lo, hi = limits[f.name]
            if not lo <= value <= hi:
                bad(f.name, f"an integer >= {lo} and <= {hi}", value)


def validate(cfg: Any, *, path: Path | None = None, prefix: str = ""):
    """Check value ranges of one configuration section; return it unchanged.

    Every integer size is bounded (:data:`SIZE_LIMITS`) and every float must be finite, on top
    of the per-section rules below.
    """
    def bad(key: str, expected: str, actual: Any) -> None:
        raise ValidationError("invalid value in training configuration", path=path,
                              column=prefix + key, expected=expected, actual=actual)

    if isinstance(cfg, DataConfig):
        if cfg.foot not in ("right", "left", "both"):
            bad("foot", "'right', 'left' or 'both'", cfg.foot)
        if cfg.surrogate_foot not in ("", "right", "left", "both"):
            bad("surrogate_foot", "'right', 'left', 'both' or '' (= foot)", cfg.surrogate_foot)
        if cfg.frames_per_stance < 8:
            bad("frames_per_stance", ">= 8", cfg.frames_per_stance)
        for k in ("test_subject_fraction", "val_fraction", "test_stance_fraction"):
            if not 0.0 <= getattr(cfg, k) < 1.0:
                bad(k, "in [0, 1)", getattr(cfg, k))
        if cfg.max_train_subjects < 0:
            bad("max_train_subjects", ">= 0 (0 = all)", cfg.max_train_subjects)
        if cfg.min_stance_frames < 1:
            bad("min_stance_frames", ">= 1", cfg.min_stance_frames)
    elif isinstance(cfg, SurrogateConfig):
        if cfg.n_heads >= 1 and cfg.d_model % cfg.n_heads:
            bad("d_model", f"divisible by n_heads={cfg.n_heads}", cfg.d_model)
        for k in ("d_model", "n_heads", "n_layers", "dim_feedforward", "fc_hidden", "patch_frames"):
            if getattr(cfg, k) < 1:
                bad(k, ">= 1", getattr(cfg, k))
        if not 0.0 <= cfg.dropout < 1.0:
            bad("dropout", "in [0, 1)", cfg.dropout)
    elif isinstance(cfg, TrainSettings):
        for k in ("epochs", "batch_size"):
            if getattr(cfg, k) < 1:
                bad(k, ">= 1", getattr(cfg, k))
        if cfg.learning_rate <= 0:
            bad("learning_rate", "> 0", cfg.learning_rate)
        if not 0 < cfg.lr_factor < 1:
            bad("lr_factor", "in (0, 1)", cfg.lr_factor)
        for k in ("weight_decay", "min_lr", "grad_clip_norm", "lr_patience"):
            if getattr(cfg, k) < 0:
                bad(k, ">= 0" + (" (0 = no clipping)" if k == "grad_clip_norm" else ""), getattr(cfg, k))
        if cfg.early_stopping_patience < 1:
            bad("early_stopping_patience", ">= 1", cfg.early_stopping_patience)
    elif isinstance(cfg, CVAEConfig):
        if cfg.beta_max < 0:
            bad("beta_max", ">= 0", cfg.beta_max)
        if cfg.latent_dim < 1 or cfg.n_z_samples < 2:
            bad("latent_dim/n_z_samples", ">= 1 / >= 2", (cfg.latent_dim, cfg.n_z_samples))
        if cfg.profile_knots < 2:
            bad("profile_knots", ">= 2", cfg.profile_knots)
        if cfg.profile_kind not in ("ratio", "offset"):
            bad("profile_kind", "'ratio' or 'offset'", cfg.profile_kind)
        if cfg.beta_warmup_epochs < 0:
            bad("beta_warmup_epochs", ">= 0", cfg.beta_warmup_epochs)
    if isinstance(cfg, (CVAEConfig, FusionAEConfig)):
        for k in ("hidden", "latent_dim") + (("label_dim",) if isinstance(cfg, CVAEConfig) else ()):
            if getattr(cfg, k) < 1:
                bad(k, ">= 1", getattr(cfg, k))
        if cfg.kernel_size < 1 or cfg.kernel_size % 2 == 0:
            bad("kernel_size", "an odd number >= 1 (the sequence keeps its length)", cfg.kernel_size)
        if isinstance(cfg, FusionAEConfig) and not 0.0 <= cfg.capacity_floor <= 1.0:
            bad("capacity_floor", "in [0, 1] (1: real torques only)", cfg.capacity_floor)
    elif isinstance(cfg, LearnConfig):
        if cfg.device not in ("cpu", "cuda") and not cfg.device.startswith("cuda:"):
            bad("device", "'cpu' or 'cuda'", cfg.device)
        if cfg.threads < 0:
            bad("threads", ">= 0", cfg.threads)
        if cfg.seed < 0:
            bad("seed", ">= 0", cfg.seed)
        for name in ("id", "fd"):
            patch = getattr(cfg, name).patch_frames
            if cfg.data.frames_per_stance % patch:
                bad(f"{name}.patch_frames", f"a divisor of data.frames_per_stance = "
                    f"{cfg.data.frames_per_stance}", patch)
    _check_ranges(cfg, bad)  # after the rules above, whose messages are more specific
    return cfg


def load_config(path: str | Path | None = None) -> LearnConfig:
    """Read a training configuration TOML (``None``: the defaults).

    Parameters
    ----------
    path
        A TOML file; None gives the defaults.

    Returns
    -------
    LearnConfig

    Raises
    ------
    ValidationError
        A missing file, unreadable TOML, unknown keys or wrong types (the message names the dotted key).
    """
    if path is None:
        return LearnConfig()
    path = Path(path)
    raw, _ = read_toml(path, what="training configuration")
    return from_mapping(LearnConfig, raw, path=path)


def with_overrides(cfg: LearnConfig, *, epochs: int | None = None, device: str | None = None,
                   seed: int | None = None, threads: int | None = None) -> LearnConfig:
    """Apply the command-line overrides (``--epochs`` applies to every model).

    Parameters
    ----------
    cfg
        The configuration to start from (not modified).
    epochs
        Training epochs of every model; None: unchanged.
    device
        Torch device name; None: unchanged.
    seed
        Random seed; None: unchanged.
    threads
        Torch thread count; None: unchanged.

    Returns
    -------
    LearnConfig
        A new, validated configuration.

    Raises
    ------
    ValidationError
        ``epochs < 1``, or a value out of range in the resulting configuration.
    """
    for option, value, key in (("--epochs", epochs, ("TrainSettings", "epochs")),
                               ("--seed", seed, ("LearnConfig", "seed")),
                               ("--threads", threads, ("LearnConfig", "threads"))):
        lo, hi = SIZE_LIMITS[key[0]][key[1]]
        if value is not None and not lo <= value <= hi:
            raise ValidationError(f"invalid {option}", column=option,
                                  expected=f"an integer >= {lo} and <= {hi}", actual=value)
    changes: dict[str, Any] = {}
    if seed is not None:
        changes["seed"] = int(seed)
    if device is not None:
        changes["device"] = device
    if threads is not None:
        changes["threads"] = int(threads)
    if epochs is not None:
        for name in MODEL_NAMES:
            section = getattr(cfg, name)
            changes[name] = dataclasses.replace(
                section, train=dataclasses.replace(section.train, epochs=int(epochs)))
    return validate(dataclasses.replace(cfg, **changes))
