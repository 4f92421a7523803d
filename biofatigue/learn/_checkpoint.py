"""Model folders: ``RUN_DIR/models/<name>/`` with weights, config, normalization, metrics.

Files: ``weights.pt`` (state_dict only), ``config.json`` (architecture + training settings +
seed), ``normalization.json``, ``metrics.json``, ``versions.json`` and ``manifest.json`` (sha256
of every other file). A folder is written complete beside the old one and swapped in, so a
reader never sees a half-written model. Loading checks the hashes, then the configuration against
this code, then the weights against the configuration.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from biofatigue.errors import ValidationError
from biofatigue.learn._config import (
    CHECKPOINT_FORMAT,
    CVAEConfig,
    FusionAEConfig,
    SurrogateConfig,
    TrainSettings,
    from_mapping,
)
from biofatigue.learn._data import read_json
from biofatigue.provenance import give_default_mode, package_versions, sha256_file, write_json_atomic

FILES = ("weights.pt", "config.json", "normalization.json", "metrics.json", "versions.json")
#: model name -> (kind, architecture dataclass)
KINDS: dict[str, tuple[str, type]] = {
    "id": ("surrogate", SurrogateConfig),
    "fd": ("surrogate", SurrogateConfig),
    "cvae": ("cvae", CVAEConfig),
    "fusion_ae": ("fusion_ae", FusionAEConfig),
}
#: Keys of config.json["shapes"] per kind (sizes fixed by the data, not by the TOML).
SHAPE_KEYS = {
    "surrogate": ("n_in", "n_out", "n_frames", "input_columns", "output_columns"),
    "cvae": ("n_channels", "n_frames", "n_labels", "columns", "subjects"),
    "fusion_ae": ("n_channels", "n_frames", "columns"),
}


def architecture_dict(cfg: Any) -> dict[str, Any]:
    """The architecture part of a model section (its fields without ``train``)."""
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k != "train"}


def save_model(folder: str | Path, name: str, state_dict: dict, *, section: Any,
               shapes: dict[str, Any], normalization: dict[str, Any], metrics: dict[str, Any],
               seed: int, data: dict[str, Any], extra: dict[str, Any] | None = None) -> Path:
    """Write a complete model folder and swap it in place of ``folder``.

    Parameters
    ----------
    folder
        The model folder; an existing one is replaced.
    name
        Model name (a key of ``KINDS``).
    state_dict
        Network weights (tensors; saved on the CPU as ``weights.pt``).
    section
        The model's configuration section (architecture and ``train`` settings).
    shapes
        Tensor shapes, saved in ``config.json``.
    normalization
        JSON-ready normalization, saved as ``normalization.json``.
    metrics
        JSON-ready metrics, saved as ``metrics.json``.
    seed
        Training seed, saved in ``config.json``.
    data
        Data settings, saved in ``config.json``.
    extra
        Further top-level ``config.json`` entries.

    Returns
    -------
    Path
        ``folder``.
    """
    import torch

    folder = Path(folder)
    kind = KINDS[name][0]
    config = {
        "format": CHECKPOINT_FORMAT, "name": name, "kind": kind,
        "architecture": architecture_dict(section), "shapes": shapes,
        "training": dataclasses.asdict(section.train), "data": data, "seed": seed,
        **(extra or {}),
    }
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.new."))
    try:
        cpu_state = {k: v.detach().cpu() for k, v in state_dict.items()}
        torch.save(cpu_state, tmp / "weights.pt")
        give_default_mode(tmp)
        write_json_atomic(tmp / "config.json", config)
        write_json_atomic(tmp / "normalization.json", normalization)
        write_json_atomic(tmp / "metrics.json", metrics)
        write_json_atomic(tmp / "versions.json", package_versions())
        write_json_atomic(tmp / "manifest.json", {
            "format": CHECKPOINT_FORMAT,
            "sha256": {f: sha256_file(tmp / f) for f in FILES},
        })
        old = None
        if folder.exists():
            old = folder.parent / f".{folder.name}.old.{os.getpid()}"
            os.replace(folder, old)
        os.replace(tmp, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def verify_folder(folder: str | Path) -> dict[str, Any]:
    """Check every file of a model folder against ``manifest.json``; return its config.

    Parameters
    ----------
    folder
        A model folder.

    Returns
    -------
    dict
        The parsed ``config.json``.

    Raises
    ------
    ValidationError
        A missing or unreadable JSON file, a manifest that does not list exactly the model files, a
        missing file, or a file whose sha256 differs from the manifest's.
    """
    folder = Path(folder)
    manifest = read_json(folder / "manifest.json")
    hashes = manifest.get("sha256") if isinstance(manifest, dict) else None
    if not isinstance(hashes, dict) or set(hashes) != set(FILES):
        raise ValidationError("manifest does not list the model files", path=folder / "manifest.json",
                              expected=sorted(FILES), actual=sorted(hashes or {}))
    for fname in FILES:
        path = folder / fname
        if not path.is_file():
            raise ValidationError("model file missing", path=path)
        actual = sha256_file(path)
        if actual != hashes[fname]:
            raise ValidationError("file does not match the sha256 in manifest.json (modified or "
                                  "corrupt checkpoint)", path=path, expected=hashes[fname], actual=actual)
    return read_json(folder / "config.json")


#: Stated range of the data sizes saved in config.json["shapes"] (the architecture's sizes are
#: bounded by :data:`biofatigue.learn._config.SIZE_LIMITS`); list entries (column names,
#: subjects) at most the upper bound in number.
SHAPE_LIMITS: dict[str, tuple[int, int]] = {
    "n_in": (1, 4096), "n_out": (1, 4096), "n_channels": (1, 4096), "n_frames": (8, 10_000),
    "n_labels": (1, 100_000), "input_columns": (0, 4096), "output_columns": (0, 4096),
    "columns": (0, 4096), "subjects": (0, 100_000),
}

#: Architecture keys added after checkpoints were first written, with the value that gives the
#: behaviour of the checkpoints saved without them (so those still load).
ADDED_ARCHITECTURE_KEYS: dict[str, dict[str, Any]] = {"cvae": {"profile_kind": "ratio"},
                                                     "fusion_ae": {"capacity_floor": 1.0}}


def architecture_of(config: dict[str, Any]) -> Any:
    """A checkpoint config's ``architecture``, with the keys added since older checkpoints were
    written filled in as those checkpoints behave (:data:`ADDED_ARCHITECTURE_KEYS`)."""
    arch = config.get("architecture")
    return {**ADDED_ARCHITECTURE_KEYS.get(config.get("name"), {}), **arch} if isinstance(arch, dict) else arch


def check_config(config: dict[str, Any], path: Path, name: str | None = None) -> tuple[str, Any, TrainSettings]:
    """Validate a checkpoint's config.json against this code; return (name, section, train)."""
    def fail(msg: str, column: str, expected: Any, actual: Any) -> None:
        raise ValidationError(f"checkpoint configuration does not match this version of "
                              f"biofatigue: {msg}", path=path, column=column,
                              expected=expected, actual=actual)

    if config.get("format") != CHECKPOINT_FORMAT:
        fail("format", "format", CHECKPOINT_FORMAT, config.get("format"))
    cname = config.get("name")
    if cname not in KINDS or (name is not None and cname != name):
        fail("model name", "name", name or sorted(KINDS), cname)
    kind, cls = KINDS[cname]
    if config.get("kind") != kind:
        fail("kind", "kind", kind, config.get("kind"))
    arch = architecture_of(config)
    expected_keys = {f.name for f in dataclasses.fields(cls)} - {"train"}
    if not isinstance(arch, dict) or set(arch) != expected_keys:
        got = set(arch or {})
        fail("architecture keys", "architecture",
             f"{sorted(expected_keys)}", f"unknown {sorted(got - expected_keys)}, missing "
             f"{sorted(expected_keys - got)}")
    shapes = config.get("shapes")
    if not isinstance(shapes, dict) or set(shapes) != set(SHAPE_KEYS[kind]):
        fail("shape keys", "shapes", sorted(SHAPE_KEYS[kind]), sorted(shapes or {}))
    for key, value in shapes.items():
        lo, hi = SHAPE_LIMITS.get(key, (0, 100_000))
        if isinstance(value, list):
            if len(value) > hi:
                fail("shape out of range", f"shapes.{key}", f"at most {hi} entries", len(value))
        elif isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            fail("shape out of range", f"shapes.{key}", f"an integer in [{lo}, {hi}]", value)

    try:
        section = from_mapping(cls, {**arch, "train": config.get("training", {})},
                               prefix="architecture.", path=path)
    except ValidationError as exc:
        fail(exc.reason, exc.column or "architecture", exc.expected, exc.actual)
    return cname, section, section.train


def load_state_dict(folder: Path, net, device: str = "cpu") -> None:
    """Load ``weights.pt`` (weights_only) into ``net``; shape/key mismatches are a ValidationError."""
    import torch

    path = folder / "weights.pt"
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several types for unreadable files
        raise ValidationError(f"cannot read weights ({type(exc).__name__}: {exc})", path=path) from None
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise ValidationError("weights do not match the architecture in config.json: "
                              + " ".join(first[:3])[:400], path=path) from None
