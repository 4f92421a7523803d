"""Issue 14.4: the resumable training state (models/.training/<name>/) is protected like the
checkpoints: a sha256 manifest and a weights_only load; a corrupt or refused state restarts that
model's training with a warning (no traceback, no silent resume)."""

from __future__ import annotations

import json
import logging
import pickle

import pytest
import torch

from biofatigue.learn import train_models
from biofatigue.provenance import sha256_file


class Interrupt(Exception):
    pass


class NotATensor:
    """Anything torch.load(weights_only=True) refuses to unpickle."""


def _interrupted(run, cfg):
    def stop_after_1(name, epoch, row):
        if epoch == 1:
            raise Interrupt

    with pytest.raises(Interrupt):
        train_models(run, cfg, "id", epoch_callback=stop_after_1)
    state = run / "models" / ".training" / "id"
    assert json.loads((state / "manifest.json").read_text())["sha256"]["state.pt"] == \
        sha256_file(state / "state.pt")
    return state


def _rehash(state):
    manifest = json.loads((state / "manifest.json").read_text())
    manifest["sha256"] = {f: sha256_file(state / f) for f in manifest["sha256"]}
    (state / "manifest.json").write_text(json.dumps(manifest))


def _flip_byte(state):
    data = bytearray((state / "state.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (state / "state.pt").write_bytes(bytes(data))


def _refused_pickle(state):
    with open(state / "state.pt", "wb") as fh:
        pickle.dump({"epoch": 2, "model": NotATensor()}, fh, protocol=2)
    _rehash(state)


def _wrong_shapes(state):
    payload = torch.load(state / "state.pt", weights_only=True)
    payload["model"] = {k: torch.zeros(3) for k in payload["model"]}
    torch.save(payload, state / "state.pt")
    _rehash(state)


@pytest.mark.parametrize("damage,why", [(_flip_byte, "sha256"), (_refused_pickle, "cannot be read"),
                                        (_wrong_shapes, "does not fit")])
def test_corrupt_state_restarts_with_a_warning(tiny_run, tiny_cfg, caplog, damage, why):
    cfg = tiny_cfg(id=2)
    state = _interrupted(tiny_run, cfg)
    damage(state)
    with caplog.at_level(logging.WARNING, logger="biofatigue"):
        out = train_models(tiny_run, cfg, "id")
    metrics = json.loads((out["id"] / "metrics.json").read_text())["training"]
    assert metrics["resumed_from_epoch"] is None and metrics["epochs_run"] == 2
    assert any(why in r.getMessage() and "restarting" in r.getMessage() for r in caplog.records)


def test_intact_state_still_resumes(tiny_run, tiny_cfg):
    cfg = tiny_cfg(id=2)
    _interrupted(tiny_run, cfg)
    out = train_models(tiny_run, cfg, "id")
    assert json.loads((out["id"] / "metrics.json").read_text())["training"]["resumed_from_epoch"] == 1
