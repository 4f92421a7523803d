"""Shared fixtures. Tests write only under ``tmp_path``; reference data is read-only and optional."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REFERENCE_DIR = Path(
    os.environ.get("BIOFATIGUE_REFERENCE_DIR", Path(__file__).resolve().parents[1] / ".." / "shared" / "reference")
).resolve()


REAL_DIR = Path(
    os.environ.get("BIOFATIGUE_REAL_DIR", Path(__file__).resolve().parents[1] / ".." / "shared" / "real")
).resolve()


@pytest.fixture(scope="session")
def tripod_dir() -> Path:
    """``../shared/real/tripod`` (real Physilog treadmill walking with OptoGait and Zebris
    references, or $BIOFATIGUE_REAL_DIR/tripod); the test is skipped when absent."""
    d = REAL_DIR / "tripod"
    if not (d / "SyncInfo.csv").is_file():
        pytest.skip(f"real TRIPOD recordings not found at {d} (set BIOFATIGUE_REAL_DIR)")
    return d


@pytest.fixture(scope="session")
def opensense_dir() -> Path:
    """``../shared/real/opensense`` (the OpenSense tutorial's real Xsens walking and model);
    the test is skipped when absent."""
    d = REAL_DIR / "opensense"
    if not (d / "Rajagopal2015_opensense.osim").is_file():
        pytest.skip(f"real OpenSense data not found at {d} (set BIOFATIGUE_REAL_DIR)")
    return d


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """``../shared/reference`` (or $BIOFATIGUE_REFERENCE_DIR); the test is skipped when absent."""
    if not (REFERENCE_DIR / "Rajagopal2016.osim").is_file():
        pytest.skip(f"reference data not found at {REFERENCE_DIR} (set BIOFATIGUE_REFERENCE_DIR)")
    return REFERENCE_DIR


@pytest.fixture(scope="session")
def reference_model_path(reference_dir: Path) -> Path:
    """The Rajagopal 2016 model as distributed with OpenSim (read-only)."""
    return reference_dir / "Rajagopal2016.osim"


@pytest.fixture(scope="session")
def reference_gait_path(reference_dir: Path) -> Path:
    """One real gait cycle of marker-based IK (gait2354 names, 60 Hz, degrees)."""
    return reference_dir / "gait2354_subject01_walk1_ik.mot"


@pytest.fixture(autouse=True)
def _no_opensim_log_in_cwd(tmp_path, monkeypatch):
    """Run every test from its tmp_path so nothing can land in the source tree."""
    monkeypatch.chdir(tmp_path)
    yield
    assert not (tmp_path / "opensim.log").exists(), "opensim.log written to the working directory"


# -- a tiny generated tree and a run trained on it, once per session (fusion_rundir.py) -------

@pytest.fixture(scope="session")
def fusion_data(tmp_path_factory):
    from biofatigue.generator import generate_dataset
    from fusion_rundir import TINY

    root = tmp_path_factory.mktemp("fusion") / "data"
    generate_dataset(root, TINY, workers=2)
    return root


@pytest.fixture(scope="session")
def fusion_run(fusion_data, tmp_path_factory):
    """A run directory with trained id, fd, cvae and fusion_ae (read-only for the tests)."""
    from biofatigue.learn import train_models
    from fusion_rundir import run_dir_from_truth, tiny_train_config

    run = run_dir_from_truth(fusion_data, tmp_path_factory.mktemp("fusion_run") / "run")
    train_models(run, tiny_train_config())
    return run
