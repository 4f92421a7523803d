"""Dataset index of a DUO-GAIT tree and the subject information file."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from biofatigue.datasets import (INDEX_COLUMNS, dataset_root_of_segment, index_dataset, raw_folder,
                                 read_subject_info, segment_folder, summarize_index)
from biofatigue.errors import ValidationError

from datasets_helpers import FS, SUBJECT_INFO_HEADER, make_tree


def test_index_lists_every_file_with_counts_and_durations(tmp_path):
    make_tree(tmp_path, raw_s=12.0)
    (tmp_path / "raw" / "OG_st_raw" / "sub_01" / "notes.csv").write_text("x\n")  # outside the layout
    (tmp_path / "interim" / "OG_st_control" / "sub_01" / "XX.csv").write_text("x\n")  # unknown sensor code
    idx = index_dataset(tmp_path)
    assert list(idx.columns) == list(INDEX_COLUMNS)
    # 2 subjects x 2 visits x 3 sensors x (raw + control + fatigue)
    assert len(idx) == 2 * 2 * 3 * 3
    assert set(idx["condition"]) == {"raw", "control", "fatigue"}
    assert len(idx.attrs["skipped"]) == 2
    raw = idx[idx.condition == "raw"]
    assert (raw.n_samples == int(12 * FS)).all() and (raw.kind == "raw").all()
    np.testing.assert_allclose(raw.duration_s, 12.0, atol=1e-4)
    ctrl = idx[idx.condition == "control"]
    assert (ctrl.n_samples == 640).all() and (ctrl.kind == "interim").all()
    np.testing.assert_allclose(ctrl.duration_s, 640 / FS, atol=1e-4)
    np.testing.assert_allclose(ctrl.t_start_s, 257 / FS, atol=1e-5)  # raw row 256 is at 257/128 s
    assert (idx.problem == "").all()
    assert list(idx[(idx.subject == "sub_01") & (idx.visit == "dt") & (idx.condition == "raw")].sensor) == ["ST", "SA", "RF"]
    summary = summarize_index(idx)
    assert len(summary) == 2 * 2 * 3 and (summary.n_sensors == 3).all()


def test_index_reports_unreadable_file_and_strict_raises(tmp_path):
    make_tree(tmp_path, subjects=("sub_03",), visits=("st",), sensors=("SA",))
    bad = tmp_path / "interim" / "OG_st_fatigue" / "sub_03" / "SA.csv"
    bad.write_text("garbage,header\n1,2\n")
    idx = index_dataset(tmp_path)
    row = idx[idx.path == str(bad)].iloc[0]
    assert "not a Physilog export nor an interim file" in row.problem
    with pytest.raises(ValidationError):
        index_dataset(tmp_path, strict=True)
    with pytest.raises(ValidationError):
        index_dataset(tmp_path / "raw" / "OG_st_raw")  # not a root


def test_subject_info_typed(tmp_path):
    make_tree(tmp_path, subjects=("sub_01", "sub_02", "sub_05"), visits=("st",), sensors=("SA",), raw_s=12.0)
    info = read_subject_info(tmp_path / "raw" / "subject_info.csv")
    assert list(info["sub"]) == ["sub_01", "sub_02", "sub_05"]
    assert info["height(cm)"].dtype == np.float64 and info.loc["sub_02", "height(cm)"] == 171.5
    assert info["sex"].dtype == pd.StringDtype() and info["dual_task_visit"].dtype == pd.StringDtype()
    assert info.loc["sub_05", "dt_borg_scale"] == 18.0 and info["st_time_to_fatigue(min)"].dtype == np.float64


def test_subject_info_errors_name_columns_and_cells(tmp_path):
    path = tmp_path / "subject_info.csv"
    path.write_text("sub,sex,age,height(cm),weight(kg)\nsub_01,m,30,180,80\n")
    with pytest.raises(ValidationError) as exc:
        read_subject_info(path)
    assert "leg_length(cm)" in str(exc.value) and "dual_task_visit" in str(exc.value) and exc.value.line == 1
    row = "sub_01,m,30,180,80,95,1," + ",".join(["1"] * 14)
    path.write_text(SUBJECT_INFO_HEADER + "\n" + row + "\n" + row.replace("sub_01,m,30,180", "sub_02,f,31,1.7m") + "\n")
    with pytest.raises(ValidationError) as exc:
        read_subject_info(path)
    assert exc.value.line == 3 and exc.value.column == "height(cm)" and "1.7m" in str(exc.value)
    path.write_text(SUBJECT_INFO_HEADER + "\n" + row + "\n" + row + "\n")
    with pytest.raises(ValidationError, match="twice"):
        read_subject_info(path)
    # physiology optional on request; empty cells are NaN
    path.write_text("sub,sex,age,height(cm),weight(kg),leg_length(cm),dual_task_visit\nsub_01,m,,180,80,95,2\n")
    info = read_subject_info(path, require_physiology=False)
    assert np.isnan(info.loc["sub_01", "age"])


def test_layout_helpers_name_the_folders_the_index_reads(tmp_path):
    """raw_folder / segment_folder build the paths of the tree the index reads back (the
    generator writes with them, the pipeline finds a visit's raw recording and its first
    segment with them)."""
    make_tree(tmp_path, raw_s=12.0)
    idx = index_dataset(tmp_path)
    for _, row in idx.iterrows():
        folder = (raw_folder(tmp_path, row["visit"], row["subject"]) if row["kind"] == "raw"
                  else segment_folder(tmp_path, row["visit"], row["condition"], row["subject"]))
        assert str(folder / f"{row['sensor']}.csv") == row["path"]
    seg = segment_folder(tmp_path, "st", "fatigue", "sub_01")
    assert seg == tmp_path / "interim" / "OG_st_fatigue" / "sub_01" and seg.is_dir()
    assert dataset_root_of_segment(seg) == tmp_path
    assert raw_folder(tmp_path, "dt", "sub_02") == tmp_path / "raw" / "OG_dt_raw" / "sub_02"
