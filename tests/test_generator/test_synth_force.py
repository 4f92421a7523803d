"""Issue 14.9: ``dataset synth --force`` removes only the files the generator wrote (its list in
truth/generated_files.json; for an older tree without the list, the generator's own names), and
--help says exactly that."""

from __future__ import annotations

import json

from click.testing import CliRunner

from biofatigue.generator._generate import GENERATED_FILES, _check_output_folder, generated_files


def _tree(root, listed: bool):
    files = ["raw/subject_info.csv", "raw/OG_st_raw/sub_01/SA.csv",
             "interim/OG_st_control/sub_01/SA.csv", "truth/config.json", "truth/sub_01/model.osim"]
    for rel in files:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("generated\n")
    (root / "truth" / "config.json").write_text(json.dumps({"seed": 1}))
    if listed:
        (root / GENERATED_FILES).write_text(json.dumps({"files": files + [GENERATED_FILES]}))
    mine = ["raw/OG_st_raw/sub_01/my_notes.txt", "raw/my_table.xlsx", "interim/OG_st_control/README"]
    if listed:  # with a list, even a file named like a sensor file is the user's when not listed
        mine.append("raw/OG_st_raw/sub_01/LL.csv")
    for rel in mine:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("the user's\n")
    return files, mine


def test_force_removes_only_listed_files(tmp_path):
    files, mine = _tree(tmp_path, listed=True)
    assert set(generated_files(tmp_path)) == set(files) | {GENERATED_FILES}
    _check_output_folder(tmp_path, {"seed": 2}, overwrite=True)
    assert not any((tmp_path / f).exists() for f in files)
    assert all((tmp_path / f).read_text() == "the user's\n" for f in mine)
    assert not (tmp_path / "truth" / "sub_01").exists()  # emptied folders go


def test_force_on_a_tree_without_the_list_removes_generator_names_only(tmp_path):
    files, mine = _tree(tmp_path, listed=False)
    _check_output_folder(tmp_path, {"seed": 2}, overwrite=True)
    assert not any((tmp_path / f).exists() for f in files)
    assert all((tmp_path / f).read_text() == "the user's\n" for f in mine)


def test_help_says_what_force_removes():
    from biofatigue.cli.main import cli

    res = CliRunner().invoke(cli, ["dataset", "synth", "--help"], terminal_width=200)
    text = " ".join(res.output.split())
    assert res.exit_code == 0
    assert "truth/generated_files.json" in text and "Every other file is kept" in text
