"""Pipeline declarations (TOML): reading, validation against the step registry, hashing.

A pipeline file has a ``[pipeline]`` table (``name``, ``description``) and one
``[stages.<stage>]`` table per stage, in any order, each with ``uses = "<step>"`` (a name from
:data:`biofatigue.pipeline.STEPS`) and that step's parameters as keys; a nested table
(``[stages.parameters.outliers]``) sets a nested parameter group. Stages run in the fixed order
of :data:`STAGE_ORDER`; a stage may be left out, but not one a declared stage needs. An optional
``[executor]`` table says what runs the trials: ``kind = "local"`` (the default: this process
or ``--workers`` local processes) or ``kind = "dask"`` with ``scheduler = "tcp://HOST:PORT"``
(one task per trial on a ``dask.distributed`` cluster). The executor changes where a trial runs,
never what it computes: it is not part of any stage's configuration hash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from biofatigue.core.config import build_params, describe, line_locator, read_toml  # noqa: F401  (build_params: re-exported)
from biofatigue.errors import ValidationError
from biofatigue.pipeline._steps import STEPS
from biofatigue.resources import pipeline_file

#: The stage slots, in execution order.
STAGE_ORDER = ("orientations", "calibration", "ik", "events", "id", "parameters")
_RESERVED = ("uses",)
#: What can run a pipeline's trials (``[executor] kind``).
EXECUTORS = ("local", "dask")
_SCHEDULER_RE = re.compile(r"(tcp|tls|ws|wss|ucx)://[^\s/]+:\d{1,5}|inproc://\S+")


def check_scheduler_address(address: Any, where: str, path: str | None = None,
                            line: int | None = None) -> str:
    """A Dask scheduler address, as ``dask scheduler`` prints it (``tcp://HOST:PORT``; also
    ``tls://``, ``ws://``, ``wss://``, ``ucx://`` or ``inproc://``).

    Parameters
    ----------
    address
        The value to check.
    where
        The option or key it came from (``--scheduler``, ``executor.scheduler``), for messages.
    path, line
        The pipeline file and line it came from, if any.

    Returns
    -------
    str
        The address, stripped.

    Raises
    ------
    ValidationError
        Not a string of that form.
    """
    if not isinstance(address, str) or not _SCHEDULER_RE.fullmatch(address.strip()):
        raise ValidationError("not a Dask scheduler address", path=path, line=line, column=where,
                              expected="tcp://HOST:PORT (as 'dask scheduler' prints it)",
                              actual=address if isinstance(address, str) else describe(address))
    return address.strip()


@dataclass(frozen=True)
class ExecutorSpec:
    """What runs the trials: ``kind`` (one of :data:`EXECUTORS`) and, for ``dask``, the
    scheduler's address (``None``: given on the command line, ``--scheduler``)."""

    kind: str = "local"
    scheduler: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "scheduler": self.scheduler}


@dataclass(frozen=True)
class StageSpec:
    """One declared stage: its slot name, the registry step it uses, its resolved parameters."""

    name: str
    uses: str
    params: Any  # an instance of the step's parameter dataclass

    def params_dict(self) -> dict[str, Any]:
        return _plain(dataclasses.asdict(self.params))

    def config_hash(self) -> str:
        """sha256 of the stage's name, step and parameters (canonical JSON)."""
        text = json.dumps({"stage": self.name, "uses": self.uses, "params": self.params_dict()},
                          sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class PipelineSpec:
    """A validated pipeline: name, description, stages in execution order, source file."""

    name: str
    description: str
    stages: tuple[StageSpec, ...]
    path: str | None = None
    executor: ExecutorSpec = ExecutorSpec()

    def stage(self, name: str) -> StageSpec | None:
        return next((s for s in self.stages if s.name == name), None)

    def to_dict(self) -> dict[str, Any]:
        """The resolved declaration (every parameter, defaults filled in) for provenance."""
        return {"name": self.name, "description": self.description, "path": self.path,
                "stages": {s.name: {"uses": s.uses, **s.params_dict()} for s in self.stages},
                "executor": self.executor.to_dict()}


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def parse_pipeline(data: dict[str, Any], *, path: str | None = None, text: str = "") -> PipelineSpec:
    """Validate a parsed declaration against the registry; see :func:`load_pipeline`.

    Parameters
    ----------
    data
        The parsed TOML declaration (``[pipeline]``, ``[stages.<stage>]`` and optionally
        ``[executor]`` tables).
    path
        Its file, for messages and the default pipeline name.
    text
        The TOML source, to give line numbers in messages; ``""``: no line numbers.

    Returns
    -------
    PipelineSpec
        Stages in execution order.

    Raises
    ------
    ValidationError
        Unknown tables, keys, stages or steps, wrong types, a stage without ``uses``, a stage whose
        prerequisite stage is not declared, bad step parameters, or a bad ``[executor]`` (unknown
        key or kind, a scheduler address that is not one, a scheduler for ``kind = "local"``).
    """
    locate = line_locator(text, path) if text else (lambda key: (path, None))
    unknown = [k for k in data if k not in ("pipeline", "stages", "executor")]
    if unknown:
        p, line = locate(unknown[0])
        raise ValidationError(f"unknown top-level table '{unknown[0]}'", path=p, line=line,
                              column=unknown[0], expected="[pipeline], [stages.<stage>] and [executor]",
                              actual=unknown[0])
    executor = _parse_executor(data.get("executor", {}), path, locate)
    meta = data.get("pipeline", {})
    if not isinstance(meta, dict):
        raise ValidationError("[pipeline] must be a table", path=path, column="pipeline",
                              expected="a table", actual=describe(meta))
    for key, value in meta.items():
        p, line = locate(f"pipeline.{key}")
        if key not in ("name", "description"):
            raise ValidationError(f"unknown key '{key}' in [pipeline]", path=p, line=line,
                                  column=f"pipeline.{key}", expected="name, description", actual=key)
        if not isinstance(value, str):
            raise ValidationError(f"wrong type for 'pipeline.{key}'", path=p, line=line,
                                  column=f"pipeline.{key}", expected="a string", actual=describe(value))
    stages_in = data.get("stages")
    if not isinstance(stages_in, dict) or not stages_in:
        raise ValidationError("no stages declared", path=path, column="stages",
                              expected="[stages.<stage>] tables", actual="none")
    specs = {}
    for name, table in stages_in.items():
        p, line = locate(f"stages.{name}")
        if name not in STAGE_ORDER:
            raise ValidationError(f"unknown stage '{name}'", path=p, line=line, column=f"stages.{name}",
                                  expected=f"one of {list(STAGE_ORDER)}", actual=name)
        if not isinstance(table, dict):
            raise ValidationError(f"stage '{name}' must be a table", path=p, line=line,
                                  column=f"stages.{name}", expected="a table", actual=describe(table))
        uses = table.get("uses")
        choices = sorted(k for k, s in STEPS.items() if s.stage == name)
        if not isinstance(uses, str):
            pu, lu = locate(f"stages.{name}.uses")
            raise ValidationError(f"stage '{name}' needs 'uses'", path=pu, line=lu or line,
                                  column=f"stages.{name}.uses", expected=f"a string, one of {choices}",
                                  actual=describe(uses) if uses is not None else "missing")
        if uses not in STEPS or STEPS[uses].stage != name:
            pu, lu = locate(f"stages.{name}.uses")
            raise ValidationError(f"unknown step '{uses}' for stage '{name}'", path=pu, line=lu,
                                  column=f"stages.{name}.uses", expected=f"one of {choices}", actual=uses)
        params = build_params(STEPS[uses].params, {k: v for k, v in table.items() if k not in _RESERVED},
                              f"stages.{name}", locate)
        specs[name] = StageSpec(name=name, uses=uses, params=params)
    for name, spec in specs.items():
        for need in STEPS[spec.uses].needs:
            if need not in specs:
                p, line = locate(f"stages.{name}")
                raise ValidationError(f"stage '{name}' needs stage '{need}', which is not declared",
                                      path=p, line=line, column=f"stages.{name}",
                                      expected=f"[stages.{need}]", actual="absent")
    ordered = tuple(specs[n] for n in STAGE_ORDER if n in specs)
    return PipelineSpec(name=meta.get("name", Path(path).stem if path else "pipeline"),
                        description=meta.get("description", ""), stages=ordered, path=path,
                        executor=executor)


def _parse_executor(table: Any, path: str | None, locate) -> ExecutorSpec:
    """``[executor]``: every key and type checked, as the stages' tables are."""
    if not isinstance(table, dict):
        p, line = locate("executor")
        raise ValidationError("[executor] must be a table", path=p, line=line, column="executor",
                              expected="a table", actual=describe(table))
    keys = [f.name for f in dataclasses.fields(ExecutorSpec)]
    for key, value in table.items():
        p, line = locate(f"executor.{key}")
        if key not in keys:
            raise ValidationError(f"unknown key '{key}' in [executor]", path=p, line=line,
                                  column=f"executor.{key}", expected=f"one of {keys}", actual=key)
        if not isinstance(value, str):
            raise ValidationError(f"wrong type for 'executor.{key}'", path=p, line=line,
                                  column=f"executor.{key}", expected="a string", actual=describe(value))
    kind = table.get("kind", "local")
    if kind not in EXECUTORS:
        p, line = locate("executor.kind")
        raise ValidationError("unknown executor", path=p, line=line, column="executor.kind",
                              expected=" | ".join(EXECUTORS), actual=kind)
    scheduler = table.get("scheduler")
    if scheduler is not None and scheduler.strip().lower() == "none":
        scheduler = None
    if scheduler is not None:
        p, line = locate("executor.scheduler")
        if kind != "dask":
            raise ValidationError("a scheduler address is for the dask executor", path=p, line=line,
                                  column="executor.scheduler", expected='kind = "dask"',
                                  actual=f'kind = "{kind}"')
        scheduler = check_scheduler_address(scheduler, "executor.scheduler", p, line)
    return ExecutorSpec(kind=kind, scheduler=scheduler)


def load_pipeline(name_or_path: str | PathLike = "duo_gait") -> PipelineSpec:
    """Read and validate a pipeline declaration.

    Parameters
    ----------
    name_or_path
        A ``.toml`` path, or the name of an installed pipeline (``duo_gait``).

    Raises
    ------
    ValidationError
        TOML syntax errors (with line), unknown tables/stages/steps/keys, wrong types (the key,
        expected vs actual), a stage whose prerequisite stage is not declared.
    """
    path = pipeline_file(name_or_path)
    data, text = read_toml(path, what="pipeline file")
    return parse_pipeline(data, path=str(path), text=text)
