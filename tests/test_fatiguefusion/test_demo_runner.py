"""biofatigue demo: the declared main job runs its steps in order and resumes (tiny declaration)."""

from __future__ import annotations

import json

from biofatigue.cli.main import main
from biofatigue.resources import pipeline_file

DECL = """
[demo]
name = "tiny"

[[steps]]
name = "model"
what = "a scaled model"
run = ["model", "build", "{out}/m.osim", "--height-cm", "170", "--mass-kg", "60"]
outputs = ["{out}/m.osim"]

[[steps]]
name = "second"
run = ["model", "build", "{out}/n.osim"]
outputs = ["{out}/n.osim"]
"""


def test_demo_runs_declared_steps_and_resumes(tmp_path, capsys):
    decl = tmp_path / "tiny.toml"
    decl.write_text(DECL, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["demo", str(out), "--pipeline", str(decl)]) == 0
    assert (out / "m.osim").is_file() and (out / "n.osim").is_file()
    state = json.loads((out / "demo.json").read_text())
    assert list(state["steps"]) == ["model", "second"]
    capsys.readouterr()
    # a rerun skips finished steps; a missing output makes its step run again
    (out / "n.osim").unlink()
    assert main(["demo", str(out), "--pipeline", str(decl)]) == 0
    printed = capsys.readouterr().out
    assert "model: done before, skipped" in printed and "second: done before" not in printed
    assert (out / "n.osim").is_file()


def test_bad_declaration_is_a_clear_error(tmp_path, capsys):
    decl = tmp_path / "bad.toml"
    decl.write_text('[[steps]]\nname = "x"\nrun = "not a list"\noutputs = []\n', encoding="utf-8")
    assert main(["demo", str(tmp_path / "o"), "--pipeline", str(decl)]) == 2
    assert "run must be a list" in capsys.readouterr().err


def test_the_shipped_demo_declares_the_main_job():
    from biofatigue.cli.demo import load_demo

    steps = [s["name"] for s in load_demo(pipeline_file("demo"))["steps"]]
    assert steps[:3] == ["dataset", "preprocess", "train"]
    assert {"evaluate", "report"} <= set(steps) and sum(s.startswith("synthesize") for s in steps) >= 4
