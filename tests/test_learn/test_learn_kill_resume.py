"""Issue 14: kill-and-resume of ``biofatigue train`` as a test. A training process killed with
SIGKILL after some epochs leaves a verified state (sha256 manifest); the next run resumes from it
(the configuration key ignores the epoch count, so the second run may stop sooner)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TOML = """threads = 1
[id]
d_model = 20
n_heads = 10
n_layers = 1
dim_feedforward = 32
fc_hidden = 32
[id.train]
batch_size = 8
early_stopping_patience = 100000
"""


def _train(run: Path, config: Path, epochs: int) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("biofatigue")
    cmd = ([str(exe)] if exe.exists() else [sys.executable, "-m", "biofatigue.cli.main"])
    return subprocess.Popen([*cmd, "train", str(run), "--models", "id", "--config", str(config),
                             "--epochs", str(epochs)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL")
def test_killed_training_resumes_from_its_last_verified_epoch(tiny_run, tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(TOML)
    state = tiny_run / "models" / ".training" / "id"
    proc = _train(tiny_run, config, 100_000)
    try:
        deadline = time.monotonic() + 120
        while not (state / "manifest.json").is_file():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no training state written"
            time.sleep(0.05)
        time.sleep(0.3)  # a few more epochs, and perhaps a kill in the middle of a save
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert not (tiny_run / "models" / "id").exists()
    verified = (state / "manifest.json").is_file()
    saved = json.loads((state / "state.json").read_text())["epoch"] if verified else None

    done = _train(tiny_run, config, (saved or 0) + 2)
    out, err = done.communicate(timeout=300)
    assert done.returncode == 0, err
    assert "Traceback" not in err
    training = json.loads((tiny_run / "models" / "id" / "metrics.json").read_text())["training"]
    if verified:  # killed between saves: resumed where the last complete save left it
        assert training["resumed_from_epoch"] == saved and training["epochs_run"] == saved + 2
    else:  # killed inside a save: the unverified state was discarded, with a warning
        assert training["resumed_from_epoch"] is None and "restarting" in err
    assert not state.exists()
