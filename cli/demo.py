"""``biofatigue demo OUT``: the main job, as declared in ``pipelines/demo.toml``.

Each step is a biofatigue command line run in this process. ``OUT/demo.json`` records the
steps finished with their command lines; a rerun skips those whose command line is unchanged
and whose outputs still exist, so an interrupted demo resumes (preprocess and train also resume
inside their own step).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import click

from biofatigue.core.config import read_toml
from biofatigue.errors import ValidationError
from biofatigue.cli.main import cli
from biofatigue.provenance import run_record, write_json_atomic

STATE_FILE = "demo.json"
PLACEHOLDERS = ("out", "workers")


def load_demo(path: Path) -> dict[str, Any]:
    """Read and check a demo declaration (``[demo]`` and ``[[steps]]`` with name/run/outputs)."""
    data, _ = read_toml(path, what="demo declaration")
    steps = data.get("steps")
    if not isinstance(steps, list) or not steps:
        raise ValidationError("no [[steps]] in the demo declaration", path=path, column="steps",
                              expected="a list of steps", actual=type(steps).__name__)
    names = set()
    for i, step in enumerate(steps):
        where = f"steps[{i}]"
        if not isinstance(step, dict) or not isinstance(step.get("name"), str):
            raise ValidationError("a step needs a name", path=path, column=where, expected="name = '...'",
                                  actual=step)
        if step["name"] in names:
            raise ValidationError("a step name is used twice", path=path, column=where, expected="unique names",
                                  actual=step["name"])
        names.add(step["name"])
        for key in ("run", "outputs"):
            v = step.get(key)
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or (key == "run" and not v):
                raise ValidationError(f"a step's {key} must be a list of strings", path=path,
                                      column=f"{where}.{key}", expected="[\"...\", ...]", actual=v)
        unknown = set(step) - {"name", "what", "run", "outputs"}
        if unknown:
            raise ValidationError("unknown key in a step", path=path, column=f"{where}.{sorted(unknown)[0]}",
                                  expected="name, what, run, outputs", actual=sorted(unknown))
    return data


def _resolve(items: list[str], values: dict[str, str], path: Path, step: str) -> list[str]:
    try:
        return [x.format(**values) for x in items]
    except (KeyError, IndexError, ValueError) as exc:
        raise ValidationError(f"unknown placeholder in step '{step}': {exc}", path=path,
                              expected=f"{{{'}, {'.join(PLACEHOLDERS)}}}", actual=str(exc)) from None


@click.command("demo")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Worker processes for preprocessing.")
@click.option("--pipeline", "pipeline", default="demo", show_default=True,
              help="The demo declaration (a name under pipelines/ or a TOML path).")
@click.option("--force", is_flag=True, help="Run every step again, even those already finished.")
@click.pass_context
def demo(ctx: click.Context, out: Path, workers: int, pipeline: str, force: bool) -> None:
    """The main job on the embedded default data: a synthetic DUO-GAIT tree -> preprocess ->
    train -> synthesized fatigued motions (transfer, fusion, progressive, intermediate) ->
    evaluation (Table I, Table II) -> gait report, into OUT/data, OUT/run, OUT/synthesized,
    OUT/evaluation and OUT/report. Resumable: a rerun skips finished steps.
    """
    from biofatigue.resources import pipeline_file  # lazy: --help imports every command module

    path = pipeline_file(pipeline)
    decl = load_demo(path)
    out.mkdir(parents=True, exist_ok=True)
    values = {"out": str(out), "workers": str(workers)}
    state_path = out / STATE_FILE
    state: dict[str, Any] = {}
    if state_path.is_file() and not force:
        try:
            state = json.loads(state_path.read_text(encoding="utf-8")).get("steps", {})
        except json.JSONDecodeError:
            state = {}
    steps = decl["steps"]
    t0 = time.perf_counter()
    for i, step in enumerate(steps, 1):
        args = _resolve(step["run"], values, path, step["name"])
        outputs = _resolve(step["outputs"], values, path, step["name"])
        done = state.get(step["name"])
        if done and done.get("run") == args and all(Path(p).exists() for p in outputs):
            click.echo(f"[{i}/{len(steps)}] {step['name']}: done before, skipped")
            continue
        click.echo(f"[{i}/{len(steps)}] {step['name']}: {step.get('what', '')}\n    biofatigue {' '.join(args)}")
        t = time.perf_counter()
        cli.main(args=list(args), prog_name="biofatigue", standalone_mode=False, obj=dict(ctx.obj or {}))
        missing = [p for p in outputs if not Path(p).exists()]
        if missing:
            raise ValidationError(f"step '{step['name']}' did not write its output", path=missing[0],
                                  expected="the outputs the declaration names", actual="absent")
        state[step["name"]] = {"run": args, "seconds": round(time.perf_counter() - t, 1)}
        write_json_atomic(state_path, {**run_record({"pipeline": str(path), "workers": workers}),
                                       "steps": state})
    click.echo(f"\ndemo finished in {time.perf_counter() - t0:.0f} s:")
    for label, sub in (("synthetic dataset and its truth", "data"), ("run (IK, events, ID, models)", "run"),
                       ("synthesized fatigued motions (.mot + model .osim, open in the OpenSim GUI)", "synthesized"),
                       ("evaluation (Table I, Table II, figures)", "evaluation"),
                       ("gait-analysis report (report.html)", "report")):
        click.echo(f"  {label}: {out / sub}")
