"""Issue 14.5: every architecture size in train.toml and in a checkpoint's config.json is bounded
to a stated range, so a (re-hashed) config cannot make biofatigue allocate gigabytes."""

from __future__ import annotations

import json

import pytest

from biofatigue.errors import ValidationError
from biofatigue.learn import load_config, load_model, train_models
from biofatigue.learn._config import SIZE_LIMITS
from biofatigue.provenance import sha256_file


@pytest.mark.parametrize("section,key,value", [
    ("id", "d_model", 10_000_000), ("fd", "n_layers", 1000), ("id", "dim_feedforward", 10**9),
    ("cvae", "hidden", 10**7), ("cvae", "n_z_samples", 10**8), ("fusion_ae", "latent_dim", 10**7),
    ("data", "frames_per_stance", 10**7), ("id.train", "batch_size", 10**9),
    ("cvae.train", "epochs", 10**9), ("id.train", "learning_rate", "nan"),
])
def test_train_toml_sizes_are_bounded(tmp_path, section, key, value):
    (tmp_path / "train.toml").write_text(f"[{section}]\n{key} = {value}\n")  # TOML spells nan as nan
    with pytest.raises(ValidationError, match=key) as info:
        load_config(tmp_path / "train.toml")
    assert "train.toml" in str(info.value)


def test_every_int_size_has_a_stated_range():
    import dataclasses

    from biofatigue.learn import LearnConfig

    def walk(obj):
        yield obj
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                yield from walk(v)

    for section in walk(LearnConfig()):
        ints = {f.name for f in dataclasses.fields(section)
                if type(getattr(section, f.name)) is int}
        assert ints <= set(SIZE_LIMITS[type(section).__name__]), type(section).__name__


def test_rehashed_checkpoint_with_a_huge_size_is_refused(tiny_run, tiny_cfg):
    folder = train_models(tiny_run, tiny_cfg(id=1), "id")["id"]
    for where, key, value in (("architecture", "d_model", 10_000_000), ("shapes", "n_in", 10**8)):
        cfg = json.loads((folder / "config.json").read_text())
        old = cfg[where][key]
        cfg[where][key] = value
        (folder / "config.json").write_text(json.dumps(cfg))
        manifest = json.loads((folder / "manifest.json").read_text())
        manifest["sha256"]["config.json"] = sha256_file(folder / "config.json")
        (folder / "manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(ValidationError, match=key) as info:
            load_model(folder)
        assert "config.json" in str(info.value)
        cfg[where][key] = old
        (folder / "config.json").write_text(json.dumps(cfg))
        manifest["sha256"]["config.json"] = sha256_file(folder / "config.json")
        (folder / "manifest.json").write_text(json.dumps(manifest))
