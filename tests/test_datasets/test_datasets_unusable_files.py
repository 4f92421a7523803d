"""Issue 14.6 and part of 14.7: a 0-byte sensor file other than the sacrum leaves a partial trial
(like a missing one), a 0-byte raw recording does not block a valid cut file, and --source raw on
a raw export without quaternions says so."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from biofatigue.datasets import sensor_orientations, write_physilog
from biofatigue.errors import ValidationError
from datasets_helpers import known_signal, make_tree


@pytest.fixture
def tree(tmp_path):
    make_tree(tmp_path, subjects=("sub_01",), visits=("st",), sensors=("SA", "ST", "RF"),
              cuts={"control": (256, 384)})
    return tmp_path


def test_zero_byte_raw_file_does_not_block_a_valid_cut_file(tree):
    (tree / "raw" / "OG_st_raw" / "sub_01" / "SA.csv").write_bytes(b"")
    folder = tree / "interim" / "OG_st_control" / "sub_01"
    result = sensor_orientations(folder, ["SA", "ST"], source="auto")
    assert result.provenance["SA"]["source"] == "ahrs"
    assert "SA.csv" in result.provenance["SA"]["raw_recording_unusable"]
    assert result.provenance["ST"]["source"] == "raw"
    with pytest.raises(ValidationError, match="SA.csv"):  # --source raw still needs it
        sensor_orientations(folder, ["SA", "ST"], source="raw")


def test_zero_byte_sensor_file_counts_as_missing_not_as_a_lost_trial(tree):
    from biofatigue.pipeline._steps import _absent, _present_sensors
    from biofatigue.pipeline._trials import discover_trials

    (tree / "interim" / "OG_st_control" / "sub_01" / "ST.csv").write_bytes(b"")
    (trial,) = discover_trials(tree)
    assert trial.sensors == ("SA", "RF")
    ctx = SimpleNamespace(trial=trial)
    assert _absent(ctx, "ST").startswith("unreadable (") and "ST.csv" in _absent(ctx, "ST")
    assert _absent(ctx, "LL") == "missing"
    params = SimpleNamespace(sensors=("SA", "ST", "RF"))
    assert _present_sensors(ctx, params) == ["SA", "RF"]  # partial trial, as for a missing file


def test_zero_byte_sacrum_is_named_as_unreadable(tree):
    from biofatigue.pipeline._steps import _present_sensors
    from biofatigue.pipeline._trials import discover_trials

    (tree / "interim" / "OG_st_control" / "sub_01" / "SA.csv").write_bytes(b"")
    (trial,) = discover_trials(tree)
    with pytest.raises(ValidationError, match=r"SA\.csv unreadable"):
        _present_sensors(SimpleNamespace(trial=trial), SimpleNamespace(sensors=("SA", "ST", "RF")))


def test_source_raw_on_a_raw_export_without_quaternions(tmp_path):
    sig = known_signal(3.0)
    write_physilog(tmp_path / "SA.csv", sig.time_s, sig.gyr_rad_s, sig.acc_m_s2, None)
    with pytest.raises(ValidationError) as info:
        sensor_orientations(tmp_path, ["SA"], source="raw")
    assert "interim file only" not in str(info.value)
    assert "no quaternion columns" in str(info.value) and "SA.csv" in str(info.value)


def test_sensors_of_different_lengths_name_the_short_one(tmp_path):
    long, short = known_signal(12.0, seed=1), known_signal(4.0, seed=2)
    write_physilog(tmp_path / "SA.csv", long.time_s, long.gyr_rad_s, long.acc_m_s2, long.quaternions)
    write_physilog(tmp_path / "ST.csv", short.time_s, short.gyr_rad_s, short.acc_m_s2, short.quaternions)
    for order in (["SA", "ST"], ["ST", "SA"]):
        with pytest.raises(ValidationError) as info:
            sensor_orientations(tmp_path, order, source="auto")
        assert info.value.path.endswith("ST.csv"), str(info.value)
        assert "ST.csv is shorter than SA.csv" in str(info.value)
