"""Trained models as loaded from ``RUN_DIR/models/<name>/``: inference in physical units.

Arrays are ``(n_stances, frames, channels)`` in the units of the run directory (Q in degrees and
m, T in N m / N), on the 300-frame Fatigue Tempo grid; normalisation is applied inside.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any
import dataclasses

import numpy as np
import pandas as pd

from biofatigue.errors import ValidationError
from biofatigue.learn._checkpoint import architecture_of, check_config, load_state_dict, verify_folder
from biofatigue.learn._config import DataConfig
from biofatigue.learn._data import DURATION_COLUMN, Normalizer, read_json


def build_net(name: str, section: Any, shapes: dict[str, Any]):
    """The untrained network for a model section and data shapes."""
    from biofatigue.learn import _nets

    if name in ("id", "fd"):
        return _nets.SurrogateTransformer(shapes["n_in"], shapes["n_out"], shapes["n_frames"], section)
    if name == "cvae":
        return _nets.CVAE(shapes["n_channels"], shapes["n_frames"], shapes["n_labels"], section)
    return _nets.FusionAE(shapes["n_channels"], shapes["n_frames"], section)


def _tensor(x: np.ndarray, device: str):
    import torch

    return torch.as_tensor(np.ascontiguousarray(x, dtype=np.float32), device=device)


def _check_shape(x: np.ndarray, frames: int, channels: int, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[1:] != (frames, channels):
        raise ValidationError(f"{what} has the wrong shape", expected=f"(n, {frames}, {channels})",
                              actual=x.shape)
    return x


@dataclass
class TrainedModel:
    """A loaded model: network (eval mode), its config, normalisation and metrics."""

    name: str
    folder: Path
    net: Any
    config: dict[str, Any]
    normalization: dict[str, Normalizer]
    metrics: dict[str, Any]
    device: str = "cpu"

    @property
    def shapes(self) -> dict[str, Any]:
        return self.config["shapes"]

    @property
    def architecture(self) -> dict[str, Any]:
        """``config.json``'s architecture, keys added since older checkpoints filled in as those
        behave (a FusionAE saved before ``capacity_floor`` has 1.0)."""
        return architecture_of(self.config)

    @property
    def data_config(self) -> DataConfig:
        """The data settings the model was trained with (``config.json``'s ``data``; keys this
        code does not know are left out, missing ones take today's defaults)."""
        fields = {f.name for f in dataclasses.fields(DataConfig)}
        return dataclasses.replace(DataConfig(), **{k: v for k, v in self.config.get("data", {}).items()
                                                    if k in fields})


class SurrogateModel(TrainedModel):
    """Surrogate ID (Q -> T) or FD (T -> Q) on Tempo-normalised stances."""

    @property
    def input_columns(self) -> list[str]:
        return [c for c in self.shapes["input_columns"] if c != DURATION_COLUMN]

    @property
    def output_columns(self) -> list[str]:
        return list(self.shapes["output_columns"])

    @property
    def torques_per_kg(self) -> bool:
        """True when the model was trained on torques per kg of body mass."""
        return bool(self.config.get("data", {}).get("torques_per_kg", False))

    @property
    def torques_per_height(self) -> bool:
        """True when the model was trained on torques per kg and per m of body height."""
        data = self.config.get("data", {})
        return bool(data.get("torques_per_kg", False) and data.get("torques_per_height", False))

    @staticmethod
    def _positive(values, n: int, column: str, noun: str, unit: str) -> np.ndarray:
        if values is None:
            raise ValidationError(f"this model works on torques per {'kg' if noun == 'mass' else 'kg and m'}: "
                                  f"give the body {noun}", column=column,
                                  expected=f"{noun} ({unit}) per stance", actual=None)
        v = np.asarray(values, np.float64).reshape(-1)
        if v.size not in (1, n):
            raise ValidationError(f"one body {noun} per stance, or one for all", column=column,
                                  expected=f"1 or {n} values", actual=v.size)
        v = np.broadcast_to(v, (n,))
        if not np.all(np.isfinite(v) & (v > 0)):
            raise ValidationError(f"body {noun} must be positive", column=column, expected=f"> 0 {unit}",
                                  actual=v.tolist())
        return v

    def predict(self, x: np.ndarray, stance_duration_s: np.ndarray | float | None = None,
                batch_size: int = 256, *, body_mass_kg: np.ndarray | float | None = None,
                body_height_m: np.ndarray | float | None = None) -> np.ndarray:
        """Map (n, frames, inputs) to (n, frames, outputs), columns as :attr:`input_columns`.

        Torques are in N m (N) on both sides of the call. ``stance_duration_s`` (s, one per
        stance) is required when the model was trained with the stance-duration channel;
        ``body_mass_kg`` (one per stance, or one for all) when it was trained on torques per kg
        (:attr:`torques_per_kg`), and ``body_height_m`` too when per kg and m
        (:attr:`torques_per_height`). A surrogate ID trained with ``acceleration_input``
        takes Q followed by the generalized accelerations (``consts.ACCELERATION_COLUMNS``); for a stance set,
        ``stances.features(model.input_columns)`` assembles the input.
        """
        import torch

        uses_duration = DURATION_COLUMN in self.shapes["input_columns"]
        x = _check_shape(x, self.shapes["n_frames"], len(self.input_columns), "input")
        mass = None  # what torques are divided by: mass (kg), or mass x height (kg m)
        if self.torques_per_kg:
            mass = self._positive(body_mass_kg, x.shape[0], "body_mass_kg", "mass", "kg")
            if self.torques_per_height:
                mass = mass * self._positive(body_height_m, x.shape[0], "body_height_m", "height", "m")
            mass = mass[:, None, None]
            if self.name == "fd":
                x = (x / mass).astype(np.float32)
        if uses_duration:
            if stance_duration_s is None:
                raise ValidationError("this model needs the stance durations", column=DURATION_COLUMN,
                                      expected="one duration (s) per stance", actual=None)
            d = np.broadcast_to(np.asarray(stance_duration_s, np.float32).reshape(-1), (x.shape[0],))
            x = np.concatenate([x, np.broadcast_to(d[:, None, None], (*x.shape[:2], 1))], axis=2)
        # normalisation in float32 torch on the device (numpy would promote to float64 and
        # cost as much as the network itself at this size)
        nin, nout = self.normalization["inputs"], self.normalization["outputs"]
        in_mean, in_std = _tensor(nin.mean, self.device), _tensor(nin.std, self.device)
        out_mean, out_std = _tensor(nout.mean, self.device), _tensor(nout.std, self.device)
        out = []
        with torch.inference_mode():
            for s in range(0, len(x), batch_size):
                xb = (_tensor(x[s:s + batch_size], self.device) - in_mean) / in_std
                out.append((self.net(xb) * out_std + out_mean).cpu().numpy())
        y = np.concatenate(out)
        return y * mass if (mass is not None and self.name == "id") else y


class CVAEModel(TrainedModel):
    """CVAE decoder-only inference: T_nf of subject A + label of subject B -> T_f^B."""

    @property
    def subjects(self) -> list[str]:
        return list(self.shapes["subjects"])

    def label(self, subject: str | int) -> int:
        if isinstance(subject, (int, np.integer)):
            if not 0 <= subject < len(self.subjects):
                raise ValidationError("subject label out of range", expected=f"0..{len(self.subjects) - 1}",
                                      actual=subject)
            return int(subject)
        if subject not in self.subjects:
            raise ValidationError("subject not among the CVAE's training labels", column="subject",
                                  expected=self.subjects, actual=subject)
        return self.subjects.index(subject)

    def fatigue_profile(self, subject: str | int) -> Any:
        """The decoder's fatigue profile of ``subject``, one row per Tempo frame
        (``stance_percent`` 0-100), one column per torque column.

        ``profile_kind = "ratio"``: the ratio of fatigued to non-fatigued torque; ``"offset"``:
        the torque added, in N m (N). Only for CVAEs trained with ``label_profile`` (the
        default); the convolutional correction from z comes on top of it.
        """
        import torch

        if not getattr(self.net, "label_profile", False):
            raise ValidationError("this CVAE was trained without a label fatigue profile",
                                  path=self.folder, column="label_profile", expected=True, actual=False)
        with torch.no_grad():
            lab = torch.tensor([self.label(subject)], device=self.device)
            values = self.net.fatigue_profile(lab)[0].cpu().numpy()
        if self.net.profile_kind == "offset":  # normalised units -> N m
            values = values * self.normalization["torques"].std
        n = values.shape[0]
        index = pd.Index(np.linspace(0.0, 100.0, n), name="stance_percent")
        return pd.DataFrame(values, index=index, columns=list(self.shapes["columns"]))

    def generate(self, t_nf: np.ndarray, subject: str | int, *, mean: bool = False,
                 seed: int | None = 0, z: np.ndarray | None = None, correction: bool = True) -> np.ndarray:
        """Fatigued torques (n, frames, J) with subject ``subject``'s fatigue features.

        ``mean=True`` decodes z = 0 (the prior mean); otherwise z ~ N(0, I) from ``seed``.
        ``correction=False``: the label's fatigue profile applied to ``t_nf`` alone, without the
        decoder's correction from (T_nf, z, label), which is learned on the label's own
        subject's stances only (z then plays no part).
        """
        import torch

        t = _check_shape(t_nf, self.shapes["n_frames"], self.shapes["n_channels"], "T_nf")
        norm = self.normalization["torques"]
        x = _tensor(norm.transform(t), self.device)
        lab = torch.full((x.shape[0],), self.label(subject), dtype=torch.long, device=self.device)
        gen = torch.Generator().manual_seed(int(seed)) if seed is not None else None
        zt = None if z is None else _tensor(np.asarray(z).reshape(x.shape[0], -1), self.device)
        with torch.inference_mode():
            out = self.net.generate(x, lab, z=zt, generator=gen, mean=mean, correction=correction)
        return norm.inverse(out.cpu().numpy())


def _check_weights(weights, n: int) -> np.ndarray:
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != n:
        raise ValidationError("one fusion weight per input sequence", column="weights",
                              expected=n, actual=w.shape[0])
    if not np.isfinite(w).all() or (w < 0).any():
        raise ValidationError("fusion weights must be finite and >= 0", column="weights",
                              expected=">= 0", actual=w.tolist())
    if abs(w.sum() - 1.0) > 1e-6:
        raise ValidationError("fusion weights must sum to 1", column="weights",
                              expected=1.0, actual=float(w.sum()))
    return w


class FusionAEModel(TrainedModel):
    """FusionAE: encode, decode, and fusion in latent space."""

    def _norm(self) -> Normalizer:
        return self.normalization["torques"]

    def encode(self, x: np.ndarray) -> np.ndarray:
        """(n, frames, J) torques -> (n, latent) codes."""
        import torch

        x = _check_shape(x, self.shapes["n_frames"], self.shapes["n_channels"], "torques")
        with torch.inference_mode():
            return self.net.encode(_tensor(self._norm().transform(x), self.device)).cpu().numpy()

    def decode(self, z: np.ndarray) -> np.ndarray:
        """(n, latent) codes -> (n, frames, J) torques."""
        import torch

        with torch.inference_mode():
            out = self.net.decode(_tensor(np.atleast_2d(z), self.device)).cpu().numpy()
        return self._norm().inverse(out)

    def reconstruct(self, x: np.ndarray) -> np.ndarray:
        return self.decode(self.encode(x))

    def fuse(self, sequences: list[np.ndarray], weights) -> np.ndarray:
        """Static fusion: decode(sum_n W_n encode(x_n)), sum W_n = 1, W_n >= 0, N >= 2.

        Each ``sequences[n]`` is (frames, J) or (n_stances, frames, J) (all the same shape).
        """
        if len(sequences) < 2:
            raise ValidationError("fusion needs at least two sequences", expected=">= 2",
                                  actual=len(sequences))
        w = _check_weights(weights, len(sequences))
        arrays = [np.asarray(s, np.float32) for s in sequences]
        if any(a.shape != arrays[0].shape for a in arrays):
            raise ValidationError("fused sequences differ in shape", expected=arrays[0].shape,
                                  actual=[a.shape for a in arrays])
        z = sum(wn * self.encode(a) for wn, a in zip(w, arrays))
        out = self.decode(z)
        return out[0] if arrays[0].ndim == 2 else out

    def fuse_dynamic(self, sequences: list[np.ndarray], schedule) -> np.ndarray:
        """Dynamic fusion: stance s uses weights ``schedule[s]`` (rows sum to 1).

        ``sequences[n]`` is (n_stances, frames, J); ``schedule`` is (n_stances, N).
        """
        arrays = [np.asarray(s, np.float32) for s in sequences]
        sched = np.asarray(schedule, np.float64)
        if sched.ndim != 2 or sched.shape != (arrays[0].shape[0], len(arrays)):
            raise ValidationError("weight schedule has the wrong shape", column="schedule",
                                  expected=(arrays[0].shape[0], len(arrays)), actual=sched.shape)
        for row in sched:
            _check_weights(row, len(arrays))
        codes = np.stack([self.encode(a) for a in arrays], axis=1)  # (S, N, Z)
        return self.decode(np.einsum("sn,snz->sz", sched, codes))


def linear_schedule(n_stances: int, n_inputs: int = 2) -> np.ndarray:
    """Weights going linearly from input 0 to input N-1 over the stances (progressive fatigue).

    With N > 2 the weight passes through each input in turn (piecewise linear).

    Parameters
    ----------
    n_stances
        Number of stances (rows), >= 1.
    n_inputs
        Number of inputs N (columns), >= 2.

    Returns
    -------
    ndarray
        (n_stances, n_inputs) weights; each row sums to 1.

    Raises
    ------
    ValidationError
        ``n_stances < 1`` or ``n_inputs < 2``.
    """
    if n_stances < 1 or n_inputs < 2:
        raise ValidationError("linear schedule needs >= 1 stance and >= 2 inputs",
                              expected="n_stances >= 1, n_inputs >= 2", actual=(n_stances, n_inputs))
    pos = np.linspace(0.0, n_inputs - 1.0, n_stances) if n_stances > 1 else np.zeros(1)
    sched = np.zeros((n_stances, n_inputs))
    lo = np.minimum(np.floor(pos).astype(int), n_inputs - 2)
    frac = pos - lo
    sched[np.arange(n_stances), lo] = 1.0 - frac
    sched[np.arange(n_stances), lo + 1] += frac
    return sched


_CLASSES = {"id": SurrogateModel, "fd": SurrogateModel, "cvae": CVAEModel, "fusion_ae": FusionAEModel}


def load_model(folder: str | Path, name: str | None = None, device: str = "cpu") -> TrainedModel:
    """Load ``RUN_DIR/models/<name>/`` (checks hashes, config and weights).

    Parameters
    ----------
    folder
        A model folder (``RUN_DIR/models/<name>/``).
    name
        The model name ``config.json`` must give; None: any.
    device
        Torch device for the network.

    Returns
    -------
    TrainedModel
        The model class of its kind, its network in evaluation mode on ``device``.

    Raises
    ------
    ValidationError
        The folder does not exist; a file does not match ``manifest.json``; ``config.json`` does not
        match this code (format, architecture keys or values); the weights do not match the architecture.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValidationError("model folder not found", path=folder)
    config = verify_folder(folder)
    cname, section, _ = check_config(config, folder / "config.json", name)
    net = build_net(cname, section, config["shapes"])
    load_state_dict(folder, net, device)
    net.to(device).eval()
    raw_norm = read_json(folder / "normalization.json")
    norms = {k: Normalizer.from_dict(v, folder / "normalization.json") for k, v in raw_norm.items()}
    return _CLASSES[cname](cname, folder, net, config, norms, read_json(folder / "metrics.json"), device)
