"""The FatigueFusion chain: a non-fatigued motion and control variables -> a fatigued motion.

Steps (each a method of :class:`FatigueFusion`, replaceable by a subclass)::

    stances of both feet -> Fatigue Tempo encode (300 frames, heading-canonical, left mirrored)
      -> surrogate ID                          T_nf
      -> CVAE decoder (z, T_nf, label B_n)     T_f^n         one per spatial profile
      -> 3CC-lambda (floor u = 1 - FI)         T_f+^n
      -> FusionAE: decode(sum_n W_n encode)    T'            static or progressive weights
      -> surrogate FD                          Q'_f
      -> whole motion (blend of the stances of both feet, every frame of the source)
      -> Fatigue Tempo decode to the chosen tempo profile
      -> post-processing (Savitzky-Golay, model ranges, root alignment, foot skate)

A CVAE with an additive ("offset") fatigue profile learned it in N m on its label's own stances;
applied to another subject it is scaled to the source's size in the surrogates' own torque
units (N m/kg, or N m/(kg m) with ``torques_per_height``, :class:`biofatigue.learn.DataConfig`):
times the source's mass (x height) over the label's (:meth:`FatigueFusion.profile_scale`).

``mode`` decides what FD's output changes: ``"residual"`` (default) adds
``FD(T') - FD(T'_nf)`` to the source, where ``T'_nf`` is the source's own torques through the
same FusionAE, so that the surrogates' own errors (FD's 2-6 deg) cancel and an unchanged
torque gives an unchanged motion; ``"paper"`` takes FD's output as the motion, as the paper's
chain does (the reproduction). Both are measured side by side in ``biofatigue evaluate``.

``kinematic_weight`` w > 0 mixes the chain's stance change with the profiles' measured kinematic
fatigue change (their mean fatigued minus mean non-fatigued stance in the run):
``(1 - w) change + w kinematic``. The two estimate the same fatigue effect with errors that are
only partly alike, so their mean can beat both (the ``hybrid`` rows of ``biofatigue evaluate``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from biofatigue.core.layout import STRIDES_FILE, foot_strides_file
from biofatigue import consts, tempo
from biofatigue.errors import ValidationError
from biofatigue.fatiguefusion import _assemble as asm
from biofatigue.fatiguefusion._source import FEET, Q_COLUMNS, SourceMotion, root_at_rest
from biofatigue.provenance import sha256_file, write_output_record
from biofatigue.io import write_table
from biofatigue.model import write_model
from biofatigue.learn import (
    load_model,
    load_run,
    stances_in_model_form,
    StanceSet,
    mirror,
    pelvis_angles,
    pelvis_rotation_matrix,
    rotation_about_vertical,
    subject_sizes,
)
from biofatigue.intensity import IntensityConfig, OdeConfig, simulate_many
from biofatigue.tempo import TempoProfile, foot_rows

log = logging.getLogger(__name__)

T_COLUMNS: tuple[str, ...] = tuple(consts.DEFAULT_TORQUE_COLUMNS)
MODEL_NAMES: tuple[str, ...] = ("id", "fd", "cvae", "fusion_ae")
MODES: tuple[str, ...] = ("residual", "paper")
#: Profile label of the source's own non-fatigued state (``--profile source=0.5,sub_05=0.5``).
SOURCE_LABEL = "source"
#: Torque columns written to the synthesized torques file: the joints (the pelvis residuals
#: live in the stances' heading-canonical frame and are left out).
JOINT_TORQUE_COLUMNS: tuple[str, ...] = tuple(c for c in T_COLUMNS if not c.startswith("pelvis_"))


def _in_unit_interval(value: Any) -> bool:
    """A number (not a bool) in [0, 1]; NaN is not."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and 0.0 <= float(value) <= 1.0


@dataclass(frozen=True)
class SynthesisConfig:
    """Control variables C = {L, W, K, u} and the chain's settings (defaults in one place).

    Attributes
    ----------
    profiles
        Spatial fatigue profiles L with their fusion weights W: ``((label, weight), ...)``,
        weights >= 0 summing to 1.
    progressive
        Weights move from the source's own non-fatigued state (start) to ``profiles`` (end).
    schedule
        A CSV of weights over time instead (``time_s``, ``source`` and one column per profile
        label; rows sum to 1), read by :func:`read_schedule`.
    tempo
        Temporal profile K: ``"profile"`` (the profile with the largest weight), ``"source"``
        (keep the source's timing), a subject label, or a stride-table CSV path.
    intensity
        Fatigue intensity FI in [0, 1]: capacity floor u = 1 - FI (3CC-lambda).
    use_fusion_ae, use_intensity, use_tempo
        Module switches (Table II's ablations).
    cvae_correction
        The CVAE decoder's correction from (T_nf, z, L) on top of the label's fatigue profile
        (the paper's decoder). False: the label's profile applied to the source's torques alone
        (``--no-cvae-correction``; the correction is learned on the label's own subject's
        stances only; z then plays no part). Both measured in ``biofatigue evaluate``.
    mode
        ``"residual"`` or ``"paper"`` (module doc).
    kinematic_weight
        Share of the synthesized change taken from the profiles' own measured kinematic fatigue
        change (their mean fatigued minus mean non-fatigued stance in the run, mixed with the
        fusion weights; :meth:`FatigueFusion.kinematic_profile`); the chain's change has the
        rest. 0: the chain alone (the paper's); 1: a per-phase kinematic offset transfer.
    z
        ``"sample"`` (z ~ N(0, I) from ``seed``) or ``"mean"`` (z = 0).
    seed
        Seed of the CVAE's z.
    taper_frac, fade_s
        Stance blending window and the fade of the change before the first / after the last stance.
    savgol_window_s, savgol_polyorder
        Savitzky-Golay smoothing of the synthesized change.
    foot_skate_fix
        Shift the root so that feet in contact do not slide.
    skate_threshold_m_s
        Planted-foot speed above which a contact frame counts as sliding.
    roll_frac
        Share of each stance at heel strike and at push-off where the foot rolls over: its
        contact weight ramps there, and foot skate is measured on the rest.
    intensity_rate_hz
        Rate at which the 3CC-lambda is integrated (its time constants are minutes).
    """

    profiles: tuple[tuple[str, float], ...] = ()
    progressive: bool = False
    schedule: str | None = None
    tempo: str = "profile"
    intensity: float = 0.2
    use_fusion_ae: bool = True
    use_intensity: bool = True
    use_tempo: bool = True
    cvae_correction: bool = True
    mode: str = "residual"
    kinematic_weight: float = 0.0
    z: str = "sample"
    seed: int = 0
    taper_frac: float = 0.1
    fade_s: float = 0.5
    savgol_window_s: float = 0.2
    savgol_polyorder: int = 3
    foot_skate_fix: bool = True
    skate_threshold_m_s: float = 0.03
    roll_frac: float = 0.15
    intensity_rate_hz: float = 16.0

    def __post_init__(self) -> None:
        if not self.profiles:
            raise ValidationError("at least one spatial fatigue profile is needed", column="--profile",
                                  expected="LABEL or LABEL=W,LABEL=W", actual="none")
        w = np.array([float(x) for _, x in self.profiles])
        if not np.isfinite(w).all() or (w < 0).any() or abs(w.sum() - 1.0) > 1e-6:
            raise ValidationError("fusion weights must be >= 0 and sum to 1", column="--profile",
                                  expected="sum 1", actual=f"{[float(x) for x in w]} (sum {w.sum():.6g})")
        labels = [p for p, _ in self.profiles]
        if len(set(labels)) != len(labels):
            raise ValidationError("a profile is named twice", column="--profile", expected="distinct labels",
                                  actual=labels)
        if not _in_unit_interval(self.intensity):
            raise ValidationError("fatigue intensity must lie in [0, 1]", column="--intensity",
                                  expected="0 <= FI <= 1 (0.2 = capacity floor 0.8)", actual=self.intensity)
        if not _in_unit_interval(self.kinematic_weight):
            raise ValidationError("kinematic weight must lie in [0, 1]", column="--kinematic-weight",
                                  expected="0 (the chain alone) .. 1 (the profiles' kinematic change alone)",
                                  actual=self.kinematic_weight)
        if self.mode not in MODES:
            raise ValidationError("unknown synthesis mode", column="--mode", expected=list(MODES), actual=self.mode)
        if self.z not in ("sample", "mean"):
            raise ValidationError("unknown latent choice", column="--z", expected=["sample", "mean"], actual=self.z)
        for name, lo, hi in (("taper_frac", 0.0, 0.5), ("fade_s", 0.0, 10.0), ("savgol_window_s", 0.0, 2.0),
                             ("skate_threshold_m_s", 0.0, 10.0), ("roll_frac", 0.0, 0.5), ("intensity_rate_hz", 1.0, 1000.0)):
            v = getattr(self, name)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise ValidationError(f"{name} out of range", column=name, expected=f"{lo:g}..{hi:g}", actual=v)
        if self.savgol_polyorder not in (2, 3, 4, 5):
            raise ValidationError("Savitzky-Golay polyorder", column="savgol_polyorder", expected="2..5",
                                  actual=self.savgol_polyorder)

    @property
    def labels(self) -> list[str]:
        return [p for p, _ in self.profiles]

    @property
    def weights(self) -> np.ndarray:
        return np.array([float(w) for _, w in self.profiles])

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["profiles"] = {p: float(w) for p, w in self.profiles}
        return d


def parse_profiles(text: str) -> tuple[tuple[str, float], ...]:
    """``sub_05`` or ``sub_05=0.6,sub_07=0.4`` -> ((label, weight), ...)."""
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise ValidationError("empty --profile", column="--profile", expected="LABEL or LABEL=W,...", actual=text)
    if len(items) == 1 and "=" not in items[0]:
        return ((items[0], 1.0),)
    out = []
    for item in items:
        label, sep, w = item.partition("=")
        if not sep:
            raise ValidationError("with several profiles every one needs a weight", column="--profile",
                                  expected="LABEL=W,LABEL=W", actual=text)
        try:
            weight = float(w)
        except ValueError:
            raise ValidationError("fusion weight is not a number", column="--profile", expected="LABEL=0.6",
                                  actual=item) from None
        out.append((label.strip(), weight))
    return tuple(out)


def read_schedule(path: str | Path, labels: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """A weight schedule CSV: ``time_s``, ``source`` and one column per profile label.

    Returns ``(time_s (K,), weights (K, 1 + len(labels)))``, rows summing to 1.
    """
    path = Path(path)
    try:
        table = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValidationError(f"cannot read the weight schedule: {exc}", path=path) from None
    cols = ["time_s", "source", *labels]
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise ValidationError("weight schedule lacks a column", path=path, column=missing[0],
                              expected=cols, actual=list(table.columns))
    values = table[cols].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise ValidationError("non-numeric weight", path=path, line=r + 2, expected="numbers", actual=table.iloc[r].tolist())
    t, w = values[:, 0], values[:, 1:]
    if len(t) < 1 or np.any(np.diff(t) <= 0):
        raise ValidationError("schedule times must increase", path=path, column="time_s",
                              expected="increasing", actual=t[:5].tolist())
    rows = np.flatnonzero((w < 0).any(axis=1) | (np.abs(w.sum(axis=1) - 1) > 1e-6))
    if rows.size:
        r = int(rows[0])
        raise ValidationError("schedule weights must be >= 0 and sum to 1", path=path, line=r + 2,
                              expected="sum 1", actual=float(w[r].sum()))
    return t, w


@dataclass
class StanceBatch:
    """The source's valid stances of both feet in the models' form (right-foot, canonical).

    Attributes
    ----------
    q, a
        (N, G, C) encoded coordinates and accelerations.
    foot, spans, heading_rad, duration_s
        Per stance: ``right``/``left`` (left ones mirrored), [IC, FO) frames, heading removed, s.
    """

    q: np.ndarray
    a: np.ndarray
    foot: list[str]
    spans: list[tuple[int, int]]
    heading_rad: np.ndarray
    duration_s: np.ndarray

    @property
    def mirrored(self) -> np.ndarray:
        return np.array([f == "left" for f in self.foot])

    def mid_time_fraction(self) -> np.ndarray:
        """Stance middles as a fraction of the walking span (first IC .. last FO)."""
        starts = np.array([a for a, _ in self.spans], float)
        stops = np.array([b for _, b in self.spans], float)
        lo, hi = starts.min(), stops.max()
        return np.clip(((starts + stops) / 2 - lo) / max(hi - lo, 1.0), 0.0, 1.0)


@dataclass
class SynthesisResult:
    """A synthesized motion and what the chain produced on the way.

    Attributes
    ----------
    motion
        The whole motion: every column of the source, index time (s), angles in degrees.
    torques
        Synthesized joint torques T' on the source's timing blended like the motion (N m).
    stance_q, stance_t
        Per stance (N, G, C): the synthesized coordinates in the stances' canonical right-foot
        form (the source's plus the change), and T'.
    batch
        The source stances the chain ran on.
    strides
        Per foot: [IC, FO) frames of every stride on the output's frames (tempo applied).
    record
        What was done, measured and assumed (written beside the output).
    """

    motion: pd.DataFrame
    torques: pd.DataFrame
    stance_q: np.ndarray
    stance_t: np.ndarray
    batch: StanceBatch
    strides: dict[str, list[tuple[int, int]]]
    record: dict[str, Any] = field(default_factory=dict)


def mix_kinematic(change: np.ndarray, kinematic: np.ndarray | None, weight: float) -> np.ndarray:
    """The chain's stance change with a share of the profiles' measured kinematic change.

    Parameters
    ----------
    change
        (N, G, C) the chain's change of each stance.
    kinematic
        (G, C) or (N, G, C) :meth:`FatigueFusion.kinematic_change`; may be None at weight 0.
    weight
        ``SynthesisConfig.kinematic_weight`` in [0, 1].

    Returns
    -------
    ndarray
        ``(1 - weight) change + weight kinematic`` (``change`` itself at weight 0).
    """
    if weight == 0.0:
        return change
    if kinematic is None:  # a caller's bug, not the user's input (the config validates the weight)
        raise ValueError("a kinematic weight > 0 needs the profiles' kinematic change")
    return (1.0 - weight) * change + weight * kinematic


def _manifest_sha(folder: Path) -> str:
    return sha256_file(folder / "manifest.json")


class FatigueFusion:
    """The trained FatigueFusion models of a run directory and the chain that uses them.

    Parameters
    ----------
    run_dir
        A run directory with ``models/{id,fd,cvae,fusion_ae}`` (``biofatigue train``).
    device
        Torch device.
    """

    def __init__(self, run_dir: str | Path, device: str = "cpu") -> None:
        self.run_dir = Path(run_dir)
        folder = self.run_dir / "models"
        missing = [n for n in MODEL_NAMES if not (folder / n).is_dir()]
        if missing:
            raise ValidationError("the run has no trained model", path=folder / missing[0],
                                  expected="models id, fd, cvae, fusion_ae (biofatigue train RUN_DIR)",
                                  actual=f"missing: {missing}")
        self.models = {n: load_model(folder / n, n, device) for n in MODEL_NAMES}
        self.models_sha256 = {n: _manifest_sha(folder / n) for n in MODEL_NAMES}
        self.frames_per_stance = int(self.models["cvae"].shapes["n_frames"])
        #: the surrogates' data settings (stance grid, heading canonicalisation) as trained
        self.data_config = self.models["id"].data_config
        for n in ("id", "fd", "fusion_ae"):
            if int(self.models[n].shapes["n_frames"]) != self.frames_per_stance:
                raise ValidationError("the models disagree on the stance grid", path=folder / n,
                                      expected=self.frames_per_stance, actual=self.models[n].shapes["n_frames"])
        #: (mass kg, height m) of the profile labels (``RUN_DIR/subjects.csv``)
        self.label_sizes = subject_sizes(self.run_dir)
        self._kinematic: dict[tuple[str, str], tuple[np.ndarray, dict[str, Any]]] = {}
        if list(self.models["cvae"].shapes["columns"]) != list(T_COLUMNS):
            raise ValidationError("the CVAE's torque columns are not the project's", path=folder / "cvae",
                                  expected=list(T_COLUMNS), actual=self.models["cvae"].shapes["columns"])

    @property
    def ae_capacity_floor(self) -> float:
        """Lowest residual capacity among the FusionAE's training inputs (``FusionAEConfig``;
        1.0 for a FusionAE trained on real torques only, as before the setting existed)."""
        return float(self.models["fusion_ae"].architecture["capacity_floor"])

    def beyond_ae_training(self, cfg: SynthesisConfig) -> str | None:
        """A note when the 3CC-lambda's capacity floor (1 - FI) lies below the torques the
        FusionAE was trained on; None when it does not or either module is off."""
        floor = self.ae_capacity_floor
        if not (cfg.use_intensity and cfg.use_fusion_ae) or 1.0 - float(cfg.intensity) >= floor - 1e-9:
            return None
        return (f"fatigue intensity {cfg.intensity:g} (capacity floor {1.0 - cfg.intensity:g}) is beyond the "
                f"torques the FusionAE was trained on (capacity factors down to {floor:g}, "
                f"FI up to {1.0 - floor:g}): train it with a lower fusion_ae.capacity_floor for this intensity")

    @property
    def subjects(self) -> list[str]:
        """Labels of the spatial fatigue profiles (the CVAE's subjects)."""
        return self.models["cvae"].subjects

    def check_labels(self, labels) -> None:
        for label in labels:
            if label not in self.subjects and label != SOURCE_LABEL:
                raise ValidationError("unknown fatigue profile", column="--profile",
                                      expected=f"one of {self.subjects}", actual=label)

    # -- steps -----------------------------------------------------------------------------
    def encode(self, src: SourceMotion) -> StanceBatch:
        """Fatigue Tempo encode of every valid stance of both feet, in the models' form: as the
        training assembled them (the surrogates' data settings; left stances mirrored into the
        right-foot form the CVAE was trained on)."""
        qs, acs, feet, spans, heads = [], [], [], [], []
        for foot in FEET:
            stances = src.stances(foot)
            if not stances:
                continue
            q, _, a, h = stances_in_model_form(src.q(), None, src.accelerations, stances, self.data_config,
                                               mirrored=foot == "left")
            qs.append(q)
            acs.append(a)
            feet += [foot] * len(stances)
            spans += stances
            heads.append(np.deg2rad(np.nan_to_num(h, nan=0.0)))
        if not qs:
            raise ValidationError("no stance detected in the motion", path=src.path, column="strides",
                                  expected="at least one valid [IC, FO) stance", actual=0)
        rate = src.sampling_rate_hz
        dur = np.array([(b - a) / rate for a, b in spans])
        return StanceBatch(np.concatenate(qs), np.concatenate(acs), feet, spans, np.concatenate(heads), dur)

    def _size(self, src: SourceMotion) -> dict[str, float]:
        return {"body_mass_kg": src.mass_kg, "body_height_m": src.height_m}

    def inverse_dynamics(self, batch: StanceBatch, src: SourceMotion) -> np.ndarray:
        """Surrogate ID: (N, G, 15) T_nf."""
        sid = self.models["id"]
        idx = pd.DataFrame({"stance_duration_s": batch.duration_s})
        st = StanceSet(batch.q, np.zeros(batch.q.shape[:2] + (len(T_COLUMNS),), np.float32), idx, a=batch.a)
        x = st.features(sid.input_columns)
        return sid.predict(x, batch.duration_s, **self._size(src)).astype(np.float64)

    def profile_scale(self, label: str, src: SourceMotion) -> float:
        """Factor on the CVAE's fatigue change (T_f - T_nf) of ``label`` applied to ``src``.

        An additive profile is a torque in N m learned on the label's own stances; the
        surrogates relate torques and motion per kg (and m) of the body, so the change is
        carried over in those units: the source's mass (x height) over the label's. 1 for a
        ratio profile (already relative to the source's own torques), for surrogates trained
        in N m, and for the label's own walk.
        """
        cvae, data = self.models["cvae"], self.data_config
        if cvae.net.profile_kind != "offset" or not data.torques_per_kg:
            return 1.0
        if label not in self.label_sizes:
            raise ValidationError("the run's subject table lacks the profile's subject", path=self.run_dir / "subjects.csv",
                                  column="subject", expected=label, actual=sorted(self.label_sizes))
        mass_b, height_b = self.label_sizes[label]
        size_b, size_a = mass_b, float(src.mass_kg)
        if data.torques_per_height:
            size_b, size_a = size_b * height_b, size_a * float(src.height_m)
        if not (np.isfinite(size_b) and size_b > 0):
            raise ValidationError("the profile subject's body size is unknown", path=self.run_dir / "subjects.csv",
                                  column=label, expected="mass_kg (and height_cm) > 0", actual=(mass_b, height_b))
        if not (np.isfinite(size_a) and size_a > 0):
            raise ValidationError("the source's body size is unknown", path=src.path, column="--mass-kg/--height-cm",
                                  expected="> 0", actual=(src.mass_kg, src.height_m))
        return size_a / size_b

    def fatigue_features(self, t_nf: np.ndarray, cfg: SynthesisConfig, src: SourceMotion) -> list[np.ndarray]:
        """CVAE decoder: one T_f^n per spatial profile, its change scaled to the source's size
        (:meth:`profile_scale`)."""
        cvae = self.models["cvae"]
        out = []
        for n, label in enumerate(cfg.labels):
            if label == SOURCE_LABEL:  # the source's own non-fatigued state (intermediate fatigue)
                out.append(np.array(t_nf, dtype=np.float64))
                continue
            t_f = cvae.generate(t_nf, label, mean=cfg.z == "mean", seed=cfg.seed + n,
                                correction=cfg.cvae_correction).astype(np.float64)
            scale = self.profile_scale(label, src)
            if scale != 1.0:
                t_f = t_nf + (t_f - t_nf) * scale
            out.append(t_f)
        return out

    def intensity(self, t_f: list[np.ndarray], batch: StanceBatch, src: SourceMotion,
                  cfg: SynthesisConfig, t_nf: np.ndarray | None = None) -> tuple[list[np.ndarray], dict[str, Any]]:
        """3CC-lambda over the motion's time: RC_d(t) per joint applied to every T_f^n.

        The target load is the fusion-weighted mix of the profiles' fatigued torques decoded
        at the CVAE's mean (z = 0, from ``t_nf``), so the capacity curve, a control variable of
        its own, does not change with the z draw (``t_f`` itself when ``t_nf`` is None).
        """
        loads = t_f if t_nf is None else self.fatigue_features(t_nf, dataclasses.replace(cfg, z="mean"), src)
        mix = sum(w * t for w, t in zip(cfg.weights, loads))
        (rc_s, info), = self.capacity_curves([mix], batch, src, float(cfg.intensity), cfg)
        return [t * rc_s for t in t_f], info

    def capacity_curves(self, loads: list[np.ndarray], batch: StanceBatch, src: SourceMotion, level: float,
                        cfg: SynthesisConfig) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """RC_d of the 3CC-lambda for each (N, G, 15) stance torque set, on the stances' grid.

        Each set is blended into the motion's real time (left stances un-mirrored), the 3CC is
        integrated over the walk (all sets as one vectorised system), and RC_d is brought back
        onto every stance's grid (mirrored with the stance). Returns ``(rc (N, G, 15), info)`` per set.
        """
        n_total = len(src.motion)
        # fatigue time constants are minutes: the 3CC is integrated (fixed-step RK4, checked
        # against LSODA) on the torques sampled at ~intensity_rate_hz (every k-th frame), and
        # RC_d interpolated back onto every frame
        k = max(1, int(round(src.sampling_rate_hz / cfg.intensity_rate_hz)))
        rows = np.unique(np.append(np.arange(0, n_total, k), n_total - 1))
        tables = []
        for load in loads:
            real = [asm.at_stance_frames(t, b - a)
                    for t, (a, b) in zip(_unmirrored(load, batch.mirrored, T_COLUMNS), batch.spans)]
            values, _ = asm.blend(n_total, batch.spans, real, cfg.taper_frac)
            values = asm.fill_gaps(values, src.sampling_rate_hz, fade_s=None)
            tables.append(pd.DataFrame(values[rows], index=src.motion.index[rows], columns=list(T_COLUMNS)))
        results = simulate_many(tables, level,
                                config=IntensityConfig(mass_kg=float(src.mass_kg), ode=OdeConfig(method="rk4")))
        t_all, t_rows = src.time_s, src.time_s[rows]
        out = []
        for res in results:
            rc = np.ones((n_total, len(T_COLUMNS)))
            rc[:, [T_COLUMNS.index(c) for c in res.rc_d.columns]] = asm.interp_columns(
                t_all, t_rows, res.rc_d.to_numpy(np.float64))
            per_stance = np.stack([asm.to_stance_grid(rc[a:b], self.frames_per_stance) for a, b in batch.spans])
            m = batch.mirrored
            if m.any():
                per_stance[m] = np.abs(mirror(per_stance[m], T_COLUMNS))
            info = {"fi": float(level), "floor_u": 1.0 - float(level),
                    "rc_d_min": {c: float(res.rc_d[c].min()) for c in res.rc_d.columns},
                    "target_load_clipped_share": res.clipped_fraction, "integrated_every_frames": k}
            out.append((per_stance, info))
        return out

    def profile_visit(self, label: str) -> str:
        """The visit whose walks stand for ``label``'s fatigue: the first of
        :data:`biofatigue.consts.VISITS` (single task before dual task) in which the run holds both
        its fatigued and its non-fatigued walk.

        Raises
        ------
        ValidationError
            No visit of the label has both walks in the run.
        """
        sub = self.run_dir / label
        for visit in consts.VISITS:
            if (sub / f"{visit}_fatigue").is_dir() and (sub / f"{visit}_control").is_dir():
                return visit
        present = sorted(p.name for p in sub.iterdir() if p.is_dir()) if sub.is_dir() else []
        raise ValidationError("the profile subject lacks a fatigued and a non-fatigued walk of one visit in the run",
                              path=sub, column="--kinematic-weight",
                              expected=" or ".join(f"{v}_fatigue and {v}_control" for v in consts.VISITS),
                              actual=present or "no trial folders")

    def kinematic_labels(self, cfg: SynthesisConfig) -> list[str]:
        """The profile labels whose kinematic change the synthesis takes (weight > 0, or any
        label of a weight schedule; not the source's own state)."""
        return [lab for lab, w in cfg.profiles if lab != SOURCE_LABEL and (w > 0 or cfg.schedule is not None)]

    def kinematic_profile(self, label: str, visit: str | None = None,
                          stances: StanceSet | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The label's measured fatigue change of the motion.

        Its mean fatigued minus its mean non-fatigued stance of one visit, in the models' form
        (the CVAE's stances of the run: right-foot form, heading-canonical). Without the
        heading canonicalisation the pelvis rotation is left out (0): its mean over stances
        walked in opposite directions says nothing about fatigue.

        Parameters
        ----------
        label
            A subject of the run.
        visit
            The visit of both walks; None: :meth:`profile_visit`.
        stances
            The run's stances loaded already with the CVAE's data settings (``load_run``);
            None: the label's walks are read (once per label and visit, then kept).

        Returns
        -------
        change : ndarray
            (G, C) in degrees (and m), C = ``Q_COLUMNS``.
        info : dict
            Visit, foot and the number of stances of each walk.

        Raises
        ------
        ValidationError
            The label lacks a fatigued or a non-fatigued stance of the visit.
        """
        visit = self.profile_visit(label) if visit is None else visit
        key = (label, visit)
        if stances is None and key in self._kinematic:
            return self._kinematic[key]
        data = self.models["cvae"].data_config
        given = stances is not None
        if stances is None:
            stances = load_run(self.run_dir, data, accelerations=False, torques=False, subjects=[label])
        idx = stances.index
        in_visit = (idx["visit"].to_numpy() == visit) & (idx["subject"].to_numpy() == label)
        fat = in_visit & (idx["condition"].to_numpy() == "fatigue")
        ctl = in_visit & (idx["condition"].to_numpy() == "control")
        if not fat.any() or not ctl.any():
            raise ValidationError("the profile subject lacks a fatigued or a non-fatigued walk in the run",
                                  path=self.run_dir / label, column="--kinematic-weight",
                                  expected=f"{visit}_fatigue and {visit}_control stances ({data.foot} foot)",
                                  actual=f"{int(fat.sum())} fatigued, {int(ctl.sum())} non-fatigued")
        change = stances.q[fat].astype(np.float64).mean(axis=0) - stances.q[ctl].astype(np.float64).mean(axis=0)
        info = {"visit": visit, "foot": data.foot, "stances_fatigue": int(fat.sum()),
                "stances_control": int(ctl.sum())}
        if not data.canonical_heading:
            change[:, Q_COLUMNS.index("pelvis_rotation")] = 0.0
            info["pelvis_rotation"] = "left out: the stances keep their walking direction (canonical_heading off)"
        if not given:
            self._kinematic[key] = (change, info)
        return change, info

    def kinematic_change(self, cfg: SynthesisConfig, weights: np.ndarray) -> np.ndarray:
        """The profiles' kinematic fatigue changes mixed with the fusion weights.

        Parameters
        ----------
        cfg
            The control variables (the labels; :meth:`kinematic_labels` are read, the others,
            the source's own state included, add none).
        weights
            :meth:`stance_weights`: (N,) static, or (S, 1 + N) per stance with the source's
            own state first.

        Returns
        -------
        ndarray
            (G, C) for static weights, (S, G, C) per stance.
        """
        g = self.frames_per_stance
        used = self.kinematic_labels(cfg)
        kin = np.stack([self.kinematic_profile(lab)[0] if lab in used else np.zeros((g, len(Q_COLUMNS)))
                        for lab in cfg.labels])
        w = np.asarray(weights, np.float64)
        if w.ndim == 1:
            return np.einsum("n,ngc->gc", w, kin)
        return np.einsum("sn,ngc->sgc", w[:, 1:], kin)

    def fuse(self, inputs: list[np.ndarray], weights: np.ndarray, use_ae: bool) -> np.ndarray:
        """FusionAE: decode(sum_n W_n encode(x_n)); ``weights`` (N,) static or (S, N) per stance.
        Without the AE: the weighted mean of the torques."""
        ae = self.models["fusion_ae"]
        w = np.asarray(weights, np.float64)
        if not use_ae:
            if w.ndim == 1:
                return sum(wn * x for wn, x in zip(w, inputs))
            return np.einsum("sn,nsfj->sfj", w, np.stack(inputs))
        if len(inputs) == 1:
            return ae.reconstruct(inputs[0]).astype(np.float64)
        if w.ndim == 1:
            return ae.fuse(inputs, w).astype(np.float64)
        return ae.fuse_dynamic(inputs, w).astype(np.float64)

    def forward_dynamics(self, t: np.ndarray, duration_s: np.ndarray, src: SourceMotion) -> np.ndarray:
        """Surrogate FD: (N, G, 18) Q' of (N, G, 15) torques; ``duration_s`` (N,): the stances'
        durations under the target tempo."""
        fd = self.models["fd"]
        cols = fd.input_columns
        x = t[:, :, [T_COLUMNS.index(c) for c in cols]]
        q = fd.predict(x, duration_s, **self._size(src)).astype(np.float64)
        return q[:, :, [list(fd.output_columns).index(c) for c in Q_COLUMNS]]

    def stance_weights(self, batch: StanceBatch, src: SourceMotion, cfg: SynthesisConfig) -> np.ndarray:
        """(N,) static fusion weights, or (S, 1 + N) with the source's own state first."""
        if cfg.schedule is not None:
            t_sched, w_sched = read_schedule(cfg.schedule, cfg.labels)
            mids = src.time_s[[int((a + b) // 2) for a, b in batch.spans]]
            w = np.column_stack([np.interp(mids, t_sched, w_sched[:, j]) for j in range(w_sched.shape[1])])
            return w / w.sum(axis=1, keepdims=True)
        if cfg.progressive:
            p = batch.mid_time_fraction()
            return np.column_stack([1.0 - p, p[:, None] * cfg.weights[None, :]])
        return cfg.weights

    def stance_chain(self, batch: StanceBatch, src: SourceMotion, cfg: SynthesisConfig, *,
                     tempo_ratio: float = 1.0, t_nf: np.ndarray | None = None) -> dict[str, Any]:
        """The learned chain on the stances: T_nf, T_f^n, T_f+^n, T', Q' (and FD(T'_nf)).

        ``tempo_ratio``: the target tempo's stance durations over the source's (FD takes the
        stance duration); ``t_nf``: the surrogate ID's output when already computed.
        """
        t_nf = self.inverse_dynamics(batch, src) if t_nf is None else t_nf
        t_f = self.fatigue_features(t_nf, cfg, src)
        info: dict[str, Any] = {}
        t_fp = t_f
        if cfg.use_intensity:
            # with z = 0 the profiles' T_f^n are the mean decode the target load is made of: the
            # CVAE is not run twice on the same input
            t_fp, info = self.intensity(t_f, batch, src, cfg, None if cfg.z == "mean" else t_nf)
        w = self.stance_weights(batch, src, cfg)
        inputs = ([t_nf] + t_fp) if np.ndim(w) == 2 else t_fp
        t_fused = self.fuse(inputs, w, cfg.use_fusion_ae)
        q_f = self.forward_dynamics(t_fused, batch.duration_s * tempo_ratio, src)
        out = {"t_nf": t_nf, "t_f": t_f, "t_f_plus": t_fp, "t": t_fused, "q_f": q_f, "weights": w,
               "intensity": info, "tempo_ratio": float(tempo_ratio)}
        if cfg.mode == "residual":
            t_own = self.fuse([t_nf], np.ones(1), cfg.use_fusion_ae)
            out["q_nf_hat"] = self.forward_dynamics(t_own, batch.duration_s, src)
        if cfg.kinematic_weight > 0:
            out["q_kin"] = self.kinematic_change(cfg, w)
        return out

    def stance_change(self, batch: StanceBatch, chain: dict[str, Any], cfg: SynthesisConfig) -> np.ndarray:
        """(N, G, 18) change of each stance in the source's own frame (un-mirrored, heading
        restored); the pelvis translations are left to the post-processing (0 here)."""
        ref = chain["q_nf_hat"] if cfg.mode == "residual" else batch.q
        q0 = batch.q
        q1 = q0 + mix_kinematic(chain["q_f"] - ref, chain.get("q_kin"), float(cfg.kinematic_weight))
        q0, q1 = _unmirrored(q0, batch.mirrored), _unmirrored(q1, batch.mirrored)
        rot = [Q_COLUMNS.index(c) for c in consts.PELVIS_ROTATIONS]
        tr = [Q_COLUMNS.index(c) for c in consts.PELVIS_TRANSLATIONS]
        d = q1 - q0
        turn = rotation_about_vertical(batch.heading_rad)
        a0 = _stance_pelvis_angles(turn, np.deg2rad(q0[..., rot]))
        a1 = _stance_pelvis_angles(turn, np.deg2rad(q1[..., rot]))
        d[..., rot] = (np.rad2deg(a1 - a0) + 180.0) % 360.0 - 180.0
        d[..., tr] = 0.0
        return d

    def stance_output(self, batch: StanceBatch, delta: np.ndarray) -> np.ndarray:
        """(N, G, 18) the synthesized stances in their canonical right-foot form."""
        q0 = _unmirrored(batch.q, batch.mirrored)
        # the change was made in the source frame: bring it back into the stance's form
        q_abs = _with_heading_removed(q0, -batch.heading_rad)
        q_new = _with_heading_removed(q_abs + delta, batch.heading_rad)
        return _unmirrored(q_new, batch.mirrored)

    def tempo_map(self, src: SourceMotion, cfg: SynthesisConfig, reference_foot: str):
        """Target durations for the motion's reference-foot stances (None: keep the source's)."""
        choice = cfg.tempo if cfg.use_tempo else "source"
        if choice == "profile":
            choice = cfg.labels[int(np.argmax(cfg.weights))]
        if choice == "source":
            return None, "source"
        path = Path(choice)
        if path.suffix.lower() == ".csv":
            if not path.is_file():
                raise ValidationError("tempo stride table not found", path=path, column="--tempo",
                                      expected="source, profile, a subject label or a stride-table CSV")
            table = pd.read_csv(path)
            if "foot" in table.columns:
                table = foot_rows(table, reference_foot, path)
            return TempoProfile.from_strides(table, sampling_rate_hz=src.sampling_rate_hz, source=str(path)), str(path)
        trial = self._fatigue_trial(choice)
        table = trial / foot_strides_file(reference_foot)
        if not table.is_file():
            full = pd.read_csv(trial / STRIDES_FILE)
            strides = foot_rows(full, reference_foot, trial / STRIDES_FILE) if "foot" in full.columns else full
        else:
            strides = pd.read_csv(table)
        return (TempoProfile.from_strides(strides, sampling_rate_hz=src.sampling_rate_hz, source=str(trial)),
                f"{choice} (fatigued walk {trial.name}, {reference_foot} foot)")

    def _fatigue_trial(self, label: str) -> Path:
        """The label's fatigued walk in the run: of the first visit of consts.VISITS that has one."""
        sub = self.run_dir / label
        trials = [sub / f"{v}_fatigue" for v in consts.VISITS if (sub / f"{v}_fatigue").is_dir()]
        if not trials:
            raise ValidationError("no fatigued walk of this subject in the run", path=sub, column="--tempo",
                                  expected=f"source, profile, a subject of the run ({', '.join(self.subjects)}) "
                                           "or a stride-table CSV", actual=label)
        return trials[0]

    # -- the whole motion ----------------------------------------------------------------
    def synthesize(self, src: SourceMotion, cfg: SynthesisConfig, model: Any) -> SynthesisResult:
        """Run the chain on a source motion (see the module doc).

        Parameters
        ----------
        src
            The non-fatigued motion (:func:`biofatigue.fatiguefusion.load_source`).
        cfg
            Control variables and settings.
        model
            The subject's ``opensim.Model`` (ranges, forward kinematics of the feet).

        Returns
        -------
        SynthesisResult
        """
        self.check_labels(cfg.labels)
        t_read = time.perf_counter()
        if cfg.kinematic_weight > 0:  # the profiles' walks read once per label, timed apart like the models' loading
            for lab in self.kinematic_labels(cfg):
                self.kinematic_profile(lab)
        t0 = time.perf_counter()
        t_read = t0 - t_read
        beyond = self.beyond_ae_training(cfg)
        if beyond:
            log.warning("%s", beyond)
        batch = self.encode(src)
        valid = {f: src.stances(f) for f in FEET}
        ref_foot = "right" if valid["right"] else "left"
        profile, tempo_used = self.tempo_map(src, cfg, ref_foot)
        ratio = 1.0
        if profile is not None:
            own = [b - a for a, b in valid[ref_foot]]
            ratio = float(np.median(profile.stance_frames)) / float(np.median(own))
        chain = self.stance_chain(batch, src, cfg, tempo_ratio=ratio)
        delta = self.stance_change(batch, chain, cfg)
        # a coordinate the model locks and the source holds still stays the source's (the official
        # OpenSense model locks the subtalar and lumbar joints, and its IK keeps them); one the
        # source moves despite the lock (an IK that freed it) is synthesized like the others
        model_locked = asm.locked_coordinates(model, Q_COLUMNS)
        locked = [c for c in model_locked if np.ptp(src.motion[c].to_numpy(np.float64)) == 0.0]
        if locked:
            delta[..., [Q_COLUMNS.index(c) for c in locked]] = 0.0
        t_chain = time.perf_counter() - t0
        n_total, rate = len(src.motion), src.sampling_rate_hz
        real = [asm.at_stance_frames(d, b - a) for d, (a, b) in zip(delta, batch.spans)]
        blended, weight = asm.blend(n_total, batch.spans, real, cfg.taper_frac)
        change = asm.fill_gaps(blended, rate, fade_s=cfg.fade_s)
        change = asm.savgol(change, rate, cfg.savgol_window_s, cfg.savgol_polyorder) if cfg.savgol_window_s > 0 else change
        motion = src.motion.copy()
        motion.loc[:, list(Q_COLUMNS)] = src.q() + change
        # the torques T' on the motion's frames, in the source's frame (left stances un-mirrored)

        t_real = [asm.at_stance_frames(t, b - a)
                  for t, (a, b) in zip(_unmirrored(chain["t"], batch.mirrored, T_COLUMNS), batch.spans)]
        tq, _ = asm.blend(n_total, batch.spans, t_real, cfg.taper_frac)
        torques = pd.DataFrame(asm.fill_gaps(tq, rate, fade_s=None), index=src.motion.index,
                               columns=list(T_COLUMNS)).loc[:, list(JOINT_TORQUE_COLUMNS)]

        # tempo: re-time the motion on the reference foot's stances
        strides = {f: src.stances(f, valid_only=False) for f in FEET}
        reference = src.motion  # what the largest steps are compared with: the source at the output's tempo
        if profile is not None:
            motion, torques, strides, reference = _retime(motion, torques, src, valid[ref_foot], profile, strides)
        # the model's ranges, widened to what the source itself reaches (a walk leaves the
        # translations' nominal range; a user's coordinate past its range stays theirs)
        ranges = {c: (min(lo, float(src.motion[c].min())), max(hi, float(src.motion[c].max())))
                  for c, (lo, hi) in asm.coordinate_ranges_deg(model, motion.columns).items()}
        clamped = asm.clamp_to_ranges(motion, ranges)
        post = self.post_process(motion, src, model, strides, cfg)
        stance_q = self.stance_output(batch, delta)
        rot_cols = [c for c in Q_COLUMNS if c not in consts.PELVIS_TRANSLATIONS]
        src_step = asm.largest_step(reference, rot_cols)
        out_step = asm.largest_step(motion, rot_cols)
        ratios = {c: out_step[c] / src_step[c] for c in rot_cols if src_step[c] > 1e-6}
        worst = max(ratios, key=ratios.get) if ratios else None
        carried = [c for c in src.motion.columns if c not in Q_COLUMNS]
        record = {
            "source": str(src.path), "source_label": src.label, "frames_source": n_total,
            "frames_output": len(motion), "sampling_rate_hz": rate,
            "body_mass_kg": src.mass_kg, "body_height_m": src.height_m,
            "control_variables": cfg.to_dict(), "tempo_used": tempo_used, "tempo_stance_ratio": ratio,
            "profile_scale": {lab: self.profile_scale(lab, src) for lab in cfg.labels if lab != SOURCE_LABEL},
            "profile_scale_note": "the CVAE's fatigue change of each profile times the source's body size over the "
                                  "profile subject's, in the surrogates' torque units (1: unscaled)",
            "models_sha256": self.models_sha256, "run_dir": str(self.run_dir),
            "stances_used": {f: int(sum(1 for x in batch.foot if x == f)) for f in FEET},
            "left_stances": "mirrored into right-foot form for the models, mirrored back",
            "coordinates_synthesized": [c for c in Q_COLUMNS[:-3] if c not in locked],
            "model_locked_kept": locked,
            "model_locked_moving_in_source": [c for c in model_locked if c not in locked],
            "model_locked_note": "coordinates the model locks and the source holds still keep the source's values "
                                 "(unlock them in the model to let the synthesis change them); locked ones the "
                                 "source moves are synthesized (the GUI plays them only where the model frees them)",
            "root": post.pop("root_note"),
            "coordinates_carried_over": carried,
            "carried_over_note": "coordinates the models do not cover are the source's, frame for frame"
                                 + (" (re-timed with the motion)" if profile is not None else ""),
            "frames_without_stance": int(np.sum(weight == 0)),
            "clamped_to_model_range": clamped,
            "largest_step_ratio": {"max": ratios[worst] if worst else None, "coordinate": worst,
                                   "goal": "<= 1.5 (largest frame-to-frame change vs the source's, "
                                           "re-timed like the output where the tempo changed)"},
            **post,
            "intensity": chain["intensity"],
            "kinematic_profiles": ({lab: self.kinematic_profile(lab)[1] for lab in self.kinematic_labels(cfg)}
                                   if cfg.kinematic_weight > 0 else {}),
            "kinematic_weight_note": "share of the synthesized change that is the profiles' measured mean fatigued "
                                     "minus non-fatigued stance (kinematic_profiles: what it was taken from); the "
                                     "chain's change has the rest",
            "notes": list(src.notes) + ([beyond] if beyond else []),
            "timing_s": {"chain": t_chain, "total": time.perf_counter() - t0,
                         **({"kinematic_profiles_read": t_read} if cfg.kinematic_weight > 0 else {})},
        }
        return SynthesisResult(motion, torques, stance_q, chain["t"], batch, strides, record)

    def post_process(self, motion: pd.DataFrame, src: SourceMotion, model: Any,
                     strides: dict[str, list[tuple[int, int]]], cfg: SynthesisConfig) -> dict[str, Any]:
        """Foot skate measured and fixed by a horizontal root shift, aligned to the source's
        root path (in place on ``motion``); returns what was measured."""
        rate = src.sampling_rate_hz
        n = len(motion)
        contact = {f: asm.contact_weight(n, strides[f], cfg.roll_frac) for f in FEET}
        vel = asm.planted_velocity(asm.foot_points(model, motion), rate)
        before = asm.skate(vel, contact, cfg.skate_threshold_m_s)
        out: dict[str, Any] = {"foot_skate_before_fix": before.to_dict()}
        tx, tz = "pelvis_tx", "pelvis_tz"
        at_rest = root_at_rest(src.motion)
        if cfg.foot_skate_fix:
            # the root starts where the source's does and moves so that the feet in contact stay
            # put; where the synthesized steps are shorter or longer, the path is too
            v_c = asm.skate_correction(vel, contact)
            shift = np.cumsum(v_c, axis=0) / rate
            shift -= shift[0]
            motion[tx] = motion[tx].to_numpy() + shift[:, 0]
            motion[tz] = motion[tz].to_numpy() + shift[:, 1]
            after = asm.skate(vel, contact, cfg.skate_threshold_m_s, shift_velocity=v_c)
            out["foot_skate_after_fix"] = after.to_dict()
            out["root_shift_max_m"] = float(np.abs(shift).max())
            out["root_shift_end_m"] = float(np.linalg.norm(shift[-1]))
            note = ("the source's root does not travel (IMU IK, a treadmill): the horizontal path is reconstructed from the planted "
                    "feet, from the source's position" if at_rest else
                    "the source's root path, shifted horizontally so that feet in contact do not slide (same "
                    "start and heading; root_shift_max_m says how far it departs)")
        else:
            note = "the source's root path (no foot-skate fix)"
        out["root_note"] = note
        return out


# -- all stances at once ----------------------------------------------------------------------
# Mirroring and the heading turns done for every stance in one array operation: biofatigue.learn's
# rotation_about_vertical, pelvis_rotation_matrix and pelvis_angles on the (N, G, ...) stack (each
# stance's angles unwrapped on their own), and canonical_heading's arithmetic, so that the values
# are those of the per-stance calls (tests/test_fatiguefusion compares them).

def _unmirrored(x: np.ndarray, mirrored: np.ndarray, columns=Q_COLUMNS) -> np.ndarray:
    """(N, G, C) stances with the mirrored ones mirrored back (a copy, float64)."""
    out = np.array(x, dtype=np.float64)
    if mirrored.any():
        out[mirrored] = mirror(out[mirrored], columns)
    return out


def _stance_pelvis_angles(turn: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """(N, G, 3) pelvis angles of ``turn[n] @ pelvis_rotation_matrix(angles_rad[n])`` for every
    stance n (``turn`` (N, 3, 3), ``angles_rad`` (N, G, 3) tilt, list, rotation in radians),
    each stance unwrapped on its own."""
    return pelvis_angles(turn[:, None] @ pelvis_rotation_matrix(angles_rad))


def _with_heading_removed(q: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
    """(N, G, 18) the coordinates :func:`biofatigue.learn.canonical_heading` gives for each stance
    ``q[n]`` with the heading ``heading_rad[n]`` removed."""
    rot = [Q_COLUMNS.index(c) for c in consts.PELVIS_ROTATIONS]
    tr = [Q_COLUMNS.index(c) for c in consts.PELVIS_TRANSLATIONS]
    turn = rotation_about_vertical(-np.asarray(heading_rad, np.float64))
    new_angles = _stance_pelvis_angles(turn, np.deg2rad(q[..., rot]))
    p = q[..., tr]
    new_p = (p - p[:, :1]) @ np.swapaxes(turn, 1, 2)
    new_p[..., 1] = p[..., 1]  # height stays absolute
    out = np.array(q, dtype=np.float64)
    out[..., rot] = np.rad2deg(new_angles)
    out[..., tr] = new_p
    return out


def _retime(motion: pd.DataFrame, torques: pd.DataFrame, src: SourceMotion, stances: list[tuple[int, int]],
            profile, strides: dict[str, list[tuple[int, int]]]):
    """Fatigue Tempo decode of the whole motion onto ``profile``'s stance and swing durations
    (``stances``: the reference foot's valid stances).

    Swings stay the profile's only where the source's gap is an ordinary swing (<= 2x its median
    swing); a longer gap (a turn, a pause) keeps its own length scaled by the stride-time ratio.
    """
    frame_col = "__frame__"
    data = pd.concat([motion, torques.add_prefix("__t__"), src.motion.add_prefix("__src__")], axis=1)
    data[frame_col] = np.arange(len(motion), dtype=np.float64)
    enc, tmap = tempo.encode(data, stances, method="cubic")
    target = profile.tempo_map(tmap)
    gaps = np.array(tmap.swing_frames, float)
    med_gap = float(np.median(gaps)) if gaps.size else 0.0
    src_stride = float(np.median(np.array(tmap.stance_frames) + np.append(gaps, np.median(gaps) if gaps.size else 0)))
    tgt_sw = np.array(profile.swing_frames or target.swing_frames, float)
    tgt_stride = float(np.median(profile.stance_frames) + (np.median(tgt_sw) if tgt_sw.size else 0))
    swings = list(target.swing_frames)
    for i, g in enumerate(gaps):
        if g > 2 * med_gap:
            swings[i] = int(round(g * tgt_stride / max(src_stride, 1.0)))
    target = tempo.TempoMap(target.stance_frames, (tmap.gap_frames[0], *swings, tmap.gap_frames[-1]),
                            tmap.frames_per_stance, tmap.frames_per_swing, tmap.sampling_rate_hz,
                            tmap.time_start_s)
    out = tempo.decode(enc, target)
    orig_pos = out[frame_col].to_numpy()
    n_new = len(out)
    rate = src.sampling_rate_hz
    index = pd.Index(src.time_s[0] + np.arange(n_new) / rate, name="time")

    def new_frames(pairs):
        frames = np.clip(np.searchsorted(orig_pos, np.asarray(pairs, float).reshape(-1, 2) - 1e-9), 0, n_new)
        return [(int(a), int(b)) for a, b in frames]

    new_strides = {f: new_frames(strides[f]) for f in strides}
    m = out[list(motion.columns)]
    m.index = index
    t = out[[f"__t__{c}" for c in torques.columns]]
    t.columns = list(torques.columns)
    t.index = index
    ref = out[[f"__src__{c}" for c in src.motion.columns]]
    ref.columns = list(src.motion.columns)
    ref.index = index
    return m, t, new_strides, ref


def write_outputs(result: SynthesisResult, out: Path, src: SourceMotion, model: Any,
                  model_given: Path | None) -> dict[str, Path]:
    """Write the motion (``.mot``, the source's units), the torques (``.sto``), the model beside it
    (unless one was given) and the run record; all atomically."""
    out = Path(out)
    motion = result.motion.copy()
    in_degrees = src.file_in_degrees
    if not in_degrees:  # the source's unit
        rot = [c for c in motion.columns if c not in consts.NOT_CONVERTED_TO_DEGREES]
        motion[rot] = np.deg2rad(motion[rot].to_numpy())
    motion = motion.round(8) + 0.0
    header = (f"biofatigue synthesize: fatigued motion from {src.label} "
              f"(profiles {', '.join(f'{p} {w:g}' for p, w in result.record['control_variables']['profiles'].items())})")
    paths = {"motion": write_table(out, motion, in_degrees=in_degrees,
                                   metadata={"DataRate": f"{src.sampling_rate_hz:g}"}, header=header)}
    torque_path = out.with_name(out.stem + "_torques.sto")
    paths["torques"] = write_table(torque_path, result.torques.round(6) + 0.0, in_degrees=False,
                                   header="biofatigue synthesize: synthesized joint torques T' (N m), stances blended")
    if model_given is None:
        paths["model"] = write_model(model, out.with_name(out.stem + "_model.osim"))
    record = dict(result.record)
    record["outputs"] = {k: str(v) for k, v in paths.items()}
    record["model"] = str(model_given) if model_given is not None else str(paths["model"])
    paths["record"] = write_output_record(out, "synthesize", record, seed=result.record["control_variables"]["seed"])
    return paths


def outputs_of(out: Path, model_given: Path | None) -> list[Path]:
    """The files :func:`write_outputs` writes for ``out`` (for checks before any work)."""
    out = Path(out)
    files = [out, out.with_name(out.stem + "_torques.sto"), out.with_name(out.name + ".run.json")]
    if model_given is None:
        files.append(out.with_name(out.stem + "_model.osim"))
    return files
