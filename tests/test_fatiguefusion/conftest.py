"""A tiny generated tree and a run trained on it, once per test session (fusion_rundir.py)."""

from __future__ import annotations

import pytest

from fusion_rundir import TINY, run_dir_from_truth, tiny_train_config


@pytest.fixture(scope="session")
def fusion_data(tmp_path_factory):
    from biofatigue.generator import generate_dataset

    root = tmp_path_factory.mktemp("fusion") / "data"
    generate_dataset(root, TINY, workers=2)
    return root


@pytest.fixture(scope="session")
def fusion_run(fusion_data, tmp_path_factory):
    """A run directory with trained id, fd, cvae and fusion_ae (read-only for the tests)."""
    from biofatigue.learn import train_models

    run = run_dir_from_truth(fusion_data, tmp_path_factory.mktemp("fusion_run") / "run")
    train_models(run, tiny_train_config())
    return run
