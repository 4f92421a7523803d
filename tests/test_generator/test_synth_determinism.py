"""Same seed -> byte-identical trees; another seed -> other data; configuration is validated."""

from __future__ import annotations

import hashlib

import pytest
from click.testing import CliRunner

from biofatigue.errors import ValidationError
from biofatigue.generator import CourseConfig, SynthConfig, generate_dataset, preset_config

MICRO = SynthConfig(subjects=("sub_05",), minutes_per_condition=0.05, visits=("st",), seed=3,
                    course=CourseConfig(static_s=3.0, gap_s=0.5, straight_length_m=(4.0, 5.0),
                                        sit_to_stand_s=1.5, sit_to_stand_cycle_s=1.5),
                    truth_torques=False)


def _digest(root):
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def micro_trees(tmp_path_factory):
    base = tmp_path_factory.mktemp("micro")
    a = generate_dataset(base / "a", MICRO, workers=1)
    b = generate_dataset(base / "b", MICRO, workers=1)
    c = generate_dataset(base / "c", MICRO.replace(seed=4), workers=1)
    return a, b, c


def test_same_seed_identical_bytes(micro_trees):
    a, b, _ = micro_trees
    da, db = _digest(a), _digest(b)
    assert len(da) > 20
    assert da == db


def test_different_seed_different_data(micro_trees):
    a, _, c = micro_trees
    da, dc = _digest(a), _digest(c)
    assert da.keys() == dc.keys()
    for rel in ("raw/OG_st_raw/sub_05/SA.csv", "interim/OG_st_fatigue/sub_05/LF.csv",
                "truth/sub_05/fatigue_profile.json", "truth/sub_05/st_fatigue_coordinates.mot",
                "raw/subject_info.csv"):
        assert da[rel] != dc[rel], rel


def test_config_validation():
    with pytest.raises(ValidationError, match="walking time"):
        SynthConfig(minutes_per_condition=0.0)
    with pytest.raises(ValidationError, match="visits"):
        SynthConfig(visits=("xx",))
    with pytest.raises(ValidationError, match="static"):
        SynthConfig(course=CourseConfig(static_s=1.0))
    with pytest.raises(ValidationError, match="duplicate"):
        SynthConfig(subjects=("sub_01", "sub_01"))
    with pytest.raises(ValidationError, match="preset"):
        preset_config("nope")
    demo = preset_config("demo", minutes_per_condition=0.3, seed=None)
    assert demo.minutes_per_condition == 0.3 and len(demo.subjects) == 8 and demo.visits == ("st",)
    assert SynthConfig.from_dict(demo.to_dict()) == demo


def test_cli_rejects_bad_options(tmp_path):
    from biofatigue.cli.main import cli

    res = CliRunner().invoke(cli, ["dataset", "synth", str(tmp_path / "x"), "--visits", "st,zz"])
    assert res.exit_code != 0 and "st,zz" in res.output
    res = CliRunner().invoke(cli, ["dataset", "synth", "--help"])
    assert res.exit_code == 0 and "--preset" in res.output and "--minutes" in res.output
    assert not (tmp_path / "x").exists()


def test_output_folder_of_another_tree_is_refused_or_replaced(micro_trees, tmp_path):
    """Generating into a folder that holds another configuration's tree would leave its extra
    subjects beside the new ones: refused, or replaced with overwrite; the same configuration
    regenerates the same bytes; a folder with other things in it is never touched."""
    import shutil

    from biofatigue.errors import ValidationError

    a, _, c = micro_trees
    target = tmp_path / "t"
    shutil.copytree(c, target)  # seed 4
    with pytest.raises(ValidationError, match="another configuration"):
        generate_dataset(target, MICRO, workers=1)
    (target / "interim" / "stale_marker").write_text("x")  # the user's file: kept (issue 14.9)
    (target / "raw" / "OG_st_raw" / "notes.txt").write_text("mine")
    generate_dataset(target, MICRO, workers=1, overwrite=True)
    assert (target / "interim" / "stale_marker").read_text() == "x"
    assert (target / "raw" / "OG_st_raw" / "notes.txt").read_text() == "mine"
    (target / "interim" / "stale_marker").unlink()
    (target / "raw" / "OG_st_raw" / "notes.txt").unlink()
    assert _digest(target) == _digest(a)
    generate_dataset(target, MICRO, workers=1)  # same configuration: fine, same bytes
    assert _digest(target) == _digest(a)

    # an interrupted run (the configuration is written first) is redone by the same command
    for sub in (target / "truth").iterdir():
        if sub.name != "config.json":
            shutil.rmtree(sub) if sub.is_dir() else sub.unlink()
    shutil.rmtree(target / "interim")
    generate_dataset(target, MICRO, workers=1)
    assert _digest(target) == _digest(a)

    other = tmp_path / "notes"
    other.mkdir()
    (other / "mine.txt").write_text("keep")
    for overwrite in (False, True):
        with pytest.raises(ValidationError, match="holds no synthetic tree"):
            generate_dataset(other, MICRO, workers=1, overwrite=overwrite)
    assert (other / "mine.txt").read_text() == "keep"
