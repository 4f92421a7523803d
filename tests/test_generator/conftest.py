"""One tiny synthetic tree per test session (2 subjects, ~0.2 min per condition)."""

from __future__ import annotations

import pytest

from biofatigue.generator import CourseConfig, SynthConfig, generate_dataset

TINY = SynthConfig(
    subjects=("sub_01", "sub_02"),
    minutes_per_condition=0.15,
    visits=("st",),
    seed=7,
    course=CourseConfig(static_s=4.0, gap_s=1.0, straight_length_m=(4.0, 6.0), sit_to_stand_s=1.5,
                        sit_to_stand_cycle_s=1.5),
)


@pytest.fixture(scope="session")
def tiny_config() -> SynthConfig:
    return TINY


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory, tiny_config):
    """Root of the tiny generated tree (read-only for the tests)."""
    root = tmp_path_factory.mktemp("synth") / "duo_gait"
    generate_dataset(root, tiny_config, workers=2)
    return root
