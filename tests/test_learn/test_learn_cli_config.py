"""Training configuration TOML validation and the ``train`` / ``models info`` commands."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from biofatigue.errors import ValidationError
from biofatigue.learn import LearnConfig, load_config, with_overrides
from biofatigue.resources import pipeline_file

TINY_TOML = """
seed = 0
[id]
d_model = 20
n_layers = 1
dim_feedforward = 32
fc_hidden = 32
patch_frames = 10
[id.train]
epochs = 1
batch_size = 8
[fusion_ae]
hidden = 16
latent_dim = 8
kernel_size = 5
[fusion_ae.train]
epochs = 1
"""


def test_declared_config_is_the_built_in_default():
    cfg = load_config(pipeline_file("train"))
    assert cfg == LearnConfig()
    assert cfg.cvae.train.epochs == 50 and cfg.fusion_ae.train.epochs == 20
    assert cfg.cvae.beta_max == 0.5 and cfg.id.n_heads == 10 and cfg.id.n_layers == 3
    assert cfg.id.train.learning_rate == 1e-3 and cfg.cvae.train.batch_size == 32


@pytest.mark.parametrize("text, match", [
    ("[id]\nheads = 10\n", r"column 'id.heads'.*unknown key"),
    ("[cvae.train]\nepochs = 'fifty'\n", r"column 'cvae.train.epochs'.*expected integer, got str"),
    ("[data]\ninclude_stance_duration = 1\n", r"data.include_stance_duration.*expected boolean"),
    ("[id]\nd_model = 64\n", r"id.d_model.*divisible by n_heads=10"),
    ("[data]\nfoot = 'middle'\n", r"data.foot"),
    ("[data]\nsurrogate_foot = 'r'\n", r"data.surrogate_foot.*'right', 'left', 'both' or ''"),
    ("[id]\ndropout = 2.0\n", r"id.dropout.*in \[0, 1\)"),
    ("seed = -5\n", r"column 'seed'.*>= 0"),
    ("[fd.train]\ngrad_clip_norm = -1.0\n", r"fd.train.grad_clip_norm.*>= 0"),
    ("[data]\nmin_stance_frames = -1\n", r"data.min_stance_frames.*>= 1"),
    ("[cvae]\nkernel_size = 8\n", r"cvae.kernel_size.*odd"),
    ("[fusion_ae]\nkernel_size = 4\n", r"fusion_ae.kernel_size.*odd"),
    ("[fusion_ae]\ncapacity_floor = 1.5\n", r"fusion_ae.capacity_floor.*in \[0, 1\]"),
    ("[data]\nframes_per_stance = 305\n", r"id.patch_frames.*divisor of data.frames_per_stance = 305"),
    ("nonsense = [", r"not valid TOML"),
])
def test_bad_config_names_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValidationError, match=match) as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_overrides():
    cfg = with_overrides(LearnConfig(), epochs=3, seed=7, device="cpu")
    assert cfg.seed == 7 and {cfg.model(n).train.epochs for n in ("id", "fd", "cvae", "fusion_ae")} == {3}
    with pytest.raises(ValidationError, match="epochs"):
        with_overrides(LearnConfig(), epochs=0)
    with pytest.raises(ValidationError, match="seed"):
        with_overrides(LearnConfig(), seed=-1)


def test_cli_train_and_models_info(tiny_run, tmp_path):
    from biofatigue.cli.main import cli

    cfg_path = tmp_path / "tiny.toml"
    cfg_path.write_text(TINY_TOML)
    runner = CliRunner()
    res = runner.invoke(cli, ["-q", "train", str(tiny_run), "--models", "id,fusion_ae",
                              "--config", str(cfg_path), "--epochs", "1", "--seed", "4"])
    assert res.exit_code == 0, res.output
    assert "id:" in res.output and "R^2 mean" in res.output
    config = json.loads((tiny_run / "models" / "id" / "config.json").read_text())
    assert config["seed"] == 4 and config["training"]["epochs"] == 1
    # surrogates on both feet (left ones mirrored), the FusionAE on the right foot's stances
    metrics = json.loads((tiny_run / "models" / "id" / "metrics.json").read_text())
    assert metrics["feet"] == ["left", "right"] and metrics["mirrored_stances"] > 0
    summary = json.loads((tiny_run / "models" / "data_summary.json").read_text())
    assert summary["feet"] == ["right"] and summary["surrogate_stances"]["feet"] == ["left", "right"]
    assert summary["surrogate_stances"]["n_stances"] > summary["n_stances"]
    from biofatigue.consts import ACCELERATION_COLUMNS, DEFAULT_MOTION_COORDINATES

    assert config["shapes"]["input_columns"] == [*DEFAULT_MOTION_COORDINATES, *ACCELERATION_COLUMNS,
                                                 "stance_duration_s"]
    res = runner.invoke(cli, ["models", "info", str(tiny_run)])
    assert res.exit_code == 0, res.output
    assert "== id" in res.output and "== fusion_ae" in res.output and "weights sha256" in res.output
    assert "r2_mean" in res.output and "torch" in res.output
    res = runner.invoke(cli, ["models", "info", str(tiny_run), "--json"])
    report = json.loads(res.output)
    assert report["id"]["seed"] == 4 and "r2" in report["id"]["metrics"]
    res = runner.invoke(cli, ["train", str(tiny_run), "--models", "id,gan"])
    assert isinstance(res.exception, ValidationError) and "gan" in str(res.exception)


def test_cuda_request_without_gpu_is_a_clear_error(tiny_run):
    import torch

    from biofatigue.learn import train_models

    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(ValidationError, match="CUDA requested"):
        train_models(tiny_run, with_overrides(LearnConfig(), device="cuda"), "id")
