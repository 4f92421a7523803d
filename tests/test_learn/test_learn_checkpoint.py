"""Model folders: round trip, sha256 manifest, config mismatch, resumption, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from biofatigue.errors import ValidationError
from biofatigue.learn import load_model, load_run, train_models
from biofatigue.provenance import sha256_file

FILES = {"weights.pt", "config.json", "normalization.json", "metrics.json", "versions.json",
         "manifest.json"}


def _rewrite_config(folder, change):
    cfg = json.loads((folder / "config.json").read_text())
    change(cfg)
    (folder / "config.json").write_text(json.dumps(cfg))
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["sha256"]["config.json"] = sha256_file(folder / "config.json")
    (folder / "manifest.json").write_text(json.dumps(manifest))


def test_round_trip_hash_and_config_mismatch(tiny_run, tiny_cfg):
    out = train_models(tiny_run, tiny_cfg(id=1, fusion_ae=1), "id,fusion_ae")
    folder = out["id"]
    assert {p.name for p in folder.iterdir()} == FILES
    import os

    mask = os.umask(0)
    os.umask(mask)
    assert os.stat(folder).st_mode & 0o777 == 0o777 & ~mask  # not tempfile's 0700
    assert not (tiny_run / "models" / ".training" / "id").exists()  # state removed when done
    state = torch.load(folder / "weights.pt", weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    config = json.loads((folder / "config.json").read_text())
    assert config["architecture"]["d_model"] == 20 and config["architecture"]["n_heads"] == 10
    assert config["training"]["learning_rate"] == 1e-3 and config["seed"] == 0
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["sha256"]["weights.pt"] == sha256_file(folder / "weights.pt")

    model = load_model(folder)
    st = load_run(tiny_run)
    durations, mass = st.index["stance_duration_s"].to_numpy()[:3], st.index["mass_kg"].to_numpy()[:3]
    height = st.index["height_m"].to_numpy()[:3]
    assert model.torques_per_kg and model.torques_per_height
    assert model.input_columns == list(st.q_columns) + list(st.a_columns)
    x = st.features(model.input_columns)[:3]
    y1 = model.predict(x, durations, body_mass_kg=mass, body_height_m=height)
    y2 = load_model(folder).predict(x, durations, body_mass_kg=mass, body_height_m=height)
    assert y1.shape == (3, 300, st.t.shape[2]) and np.array_equal(y1, y2)
    # trained per kg: output in N m scales with the mass given
    np.testing.assert_allclose(model.predict(x, durations, body_mass_kg=2 * mass, body_height_m=height), 2 * y1,
                               rtol=1e-5, atol=1e-4)
    # ... and with the height given (torques per kg and m)
    np.testing.assert_allclose(model.predict(x, durations, body_mass_kg=mass, body_height_m=2 * height), 2 * y1,
                               rtol=1e-5, atol=1e-4)
    with pytest.raises(ValidationError, match="stance durations"):
        model.predict(x, body_mass_kg=mass, body_height_m=height)
    with pytest.raises(ValidationError, match="body mass"):
        model.predict(x, durations)
    with pytest.raises(ValidationError, match="body height"):
        model.predict(x, durations, body_mass_kg=mass)
    with pytest.raises(ValidationError, match="body height must be positive"):
        model.predict(x, durations, body_mass_kg=mass, body_height_m=-1.0)
    with pytest.raises(ValidationError, match="wrong shape"):  # Q alone, without the accelerations
        model.predict(st.q[:3], durations, body_mass_kg=mass, body_height_m=height)

    # corrupted weights: hash mismatch names the file
    data = bytearray((folder / "weights.pt").read_bytes())
    data[-10] ^= 0xFF
    (folder / "weights.pt").write_bytes(bytes(data))
    with pytest.raises(ValidationError, match=r"weights.pt.*sha256"):
        load_model(folder)

    ae = out["fusion_ae"]
    _rewrite_config(ae, lambda c: c["architecture"].update(dropout_rate=0.3))  # unknown key
    with pytest.raises(ValidationError, match="does not match this version.*dropout_rate"):
        load_model(ae)
    _rewrite_config(ae, lambda c: c["architecture"].pop("dropout_rate"))
    load_model(ae)  # consistent again
    _rewrite_config(ae, lambda c: c["architecture"].update(latent_dim=9))  # disagrees with weights
    with pytest.raises(ValidationError, match="weights do not match the architecture"):
        load_model(ae)
    _rewrite_config(ae, lambda c: c["architecture"].update(latent_dim="9"))  # wrong type
    with pytest.raises(ValidationError, match="latent_dim"):
        load_model(ae)


def test_cvae_checkpoint_from_before_profile_kind_still_loads(tiny_run, tiny_cfg):
    """A CVAE saved before ``profile_kind`` existed was a ratio-profile CVAE: it loads as one."""
    import dataclasses

    import numpy as np

    from biofatigue.learn import load_run

    cfg = tiny_cfg(cvae=1)
    ratio = dataclasses.replace(cfg, cvae=dataclasses.replace(cfg.cvae, profile_kind="ratio"))
    folder = train_models(tiny_run, ratio, "cvae")["cvae"]
    st = load_run(tiny_run)
    before = load_model(folder).generate(st.t[:2], 0, mean=True)
    _rewrite_config(folder, lambda c: c["architecture"].pop("profile_kind"))
    old = load_model(folder)
    assert old.net.profile_kind == "ratio"
    np.testing.assert_array_equal(old.generate(st.t[:2], 0, mean=True), before)


def test_fusion_ae_checkpoint_from_before_capacity_floor_still_loads(tiny_run, tiny_cfg):
    """A FusionAE saved before ``capacity_floor`` existed was trained on real torques only: it
    loads (it was refused as a config mismatch) as one with capacity_floor 1.0."""
    folder = train_models(tiny_run, tiny_cfg(fusion_ae=1), "fusion_ae")["fusion_ae"]
    st = load_run(tiny_run)
    before = load_model(folder).reconstruct(st.t[:2])
    _rewrite_config(folder, lambda c: c["architecture"].pop("capacity_floor"))
    from biofatigue.learn._checkpoint import check_config

    _, section, _ = check_config(json.loads((folder / "config.json").read_text()), folder / "config.json")
    assert section.capacity_floor == 1.0
    assert load_model(folder).architecture["capacity_floor"] == 1.0  # what the chain reads
    np.testing.assert_array_equal(load_model(folder).reconstruct(st.t[:2]), before)  # the same weights
    _rewrite_config(folder, lambda c: c["architecture"].update(capacity_floor=0.5))
    _, section, _ = check_config(json.loads((folder / "config.json").read_text()), folder / "config.json")
    assert section.capacity_floor == 0.5  # a saved value is read, not the old default


def _weights(folder):
    return torch.load(folder / "weights.pt", weights_only=True)


def test_resume_after_interruption_equals_uninterrupted(tiny_run, tiny_cfg, run_factory, tmp_path):
    cfg = tiny_cfg(id=3, cvae=3)
    full = train_models(tiny_run, cfg, "id,cvae")
    other = run_factory(tmp_path / "run2")

    class Interrupt(Exception):
        pass

    def stop_after_2(name, epoch, row):
        if epoch == 2:
            raise Interrupt

    for name in ("id", "cvae"):
        with pytest.raises(Interrupt):
            train_models(other, cfg, name, epoch_callback=stop_after_2)
        state = json.loads((other / "models" / ".training" / name / "state.json").read_text())
        assert state["epoch"] == 2
        assert not (other / "models" / name).exists()
    resumed = train_models(other, cfg, "id,cvae")
    for name in ("id", "cvae"):
        metrics = json.loads((resumed[name] / "metrics.json").read_text())
        assert metrics["training"]["resumed_from_epoch"] == 2 and metrics["training"]["epochs_run"] == 3
        a, b = _weights(full[name]), _weights(resumed[name])
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


def test_same_seed_same_weights_other_seed_differs(run_factory, tmp_path, tiny_cfg):
    import dataclasses

    cfg = tiny_cfg(fd=1)  # one epoch = 3 optimiser steps with dropout: enough to diverge by seed
    runs = [run_factory(tmp_path / f"r{i}") for i in range(3)]
    w = [_weights(train_models(r, c, "fd")["fd"]) for r, c in
         zip(runs, (cfg, cfg, dataclasses.replace(cfg, seed=1)))]
    assert all(torch.equal(w[0][k], w[1][k]) for k in w[0])
    assert not all(torch.equal(w[0][k], w[2][k]) for k in w[0])
    # and the same files, byte for byte
    files = [(r / "models" / "fd" / "weights.pt").read_bytes() for r in runs[:2]]
    assert files[0] == files[1]
