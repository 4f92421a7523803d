"""The package's layering, read from its imports (AST, nothing is imported).

biofatigue is a house of layers (``biofatigue/README.md``): the foundation (errors, constants,
provenance), the core primitives (``biofatigue.core``: rotations, filters, IMU stillness and
integration, the stride table, the trial-folder layout; file formats in ``biofatigue.io``), the
OpenSim model, the stages, the compositions (pipeline, learning, synthesis, evaluation, report)
and the CLI. This test fails on

- an import cycle between modules (imports inside functions count: a cycle a lazy import hides
  is still a cycle);
- an import of another package's private module (``biofatigue.X._y`` from outside ``biofatigue.X``;
  the package's ``__init__`` is its interface);
- an import against the layer order (a module may import its own layer and those below);
- a function-local import of anything but a heavy optional dependency (OpenSim, torch,
  matplotlib, or a biofatigue module that loads one when imported); any other needs the marker
  ``# lazy: <reason>`` on its line (the CLI's commands import the library in their functions:
  ``biofatigue --help`` imports every command module, and stays as fast as click itself).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"biofatigue": ROOT / "biofatigue", "biofatigue.cli": ROOT / "cli"}

#: layer of every top-level unit of ``biofatigue`` (a package or a module); imports point down or sideways
LAYERS: dict[str, int] = {
    # 0 foundation: no biofatigue imports beyond each other
    "biofatigue": 0, "errors": 0, "consts": 0, "provenance": 0, "progress": 0, "resources": 0,
    "_opensim": 0, "_threads": 0,
    # 1 core primitives and file formats
    "core": 1, "io": 1,
    # 2 the OpenSim model and the recordings' readers
    "model": 2, "datasets": 2,
    # 3 the stages
    "calibration": 3, "ik": 3, "events": 3, "dynamics": 3, "parameters": 3, "tempo": 3, "intensity": 3,
    # 4 compositions of stages: the declared pipeline, the generator of synthetic data, learning
    "pipeline": 4, "generator": 4, "learn": 4,
    # 5 synthesis (FatigueFusion) on the learned stages
    "fatiguefusion": 5,
    # 6 what reads every result: evaluation and the report
    "evaluation": 6, "report": 6,
    # 7 the command line
    "cli": 7,
}

#: third-party packages heavy enough (import time, memory) to import only where used
HEAVY = {"opensim", "torch", "matplotlib", "dask", "distributed"}  # heavy or optional (the cluster extra)
LAZY_MARK = re.compile(r"#\s*lazy:\s*\S")


def _module_name(package: str, base: Path, path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(base).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    if is_package:
        parts = parts[:-1]
    return ".".join([package, *parts]), is_package


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for package, base in SOURCES.items():
        for path in sorted(base.rglob("*.py")):
            name, is_package = _module_name(package, base, path)
            out[name] = (path, is_package)
    return out


MODULES = _modules()


class Import:
    """One imported module (resolved to the deepest module of the package that it names)."""

    def __init__(self, source: str, target: str, line: int, local: bool, text: str):
        self.source, self.target, self.line, self.local, self.text = source, target, line, local, text

    def __repr__(self) -> str:
        return f"{self.source}:{self.line} -> {self.target}"


def _resolve(target: str) -> str:
    """``target`` cut back to a module of the package (an attribute import names its module)."""
    while target not in MODULES and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


def _imports() -> list[Import]:
    found = []
    for name, (path, is_package) in MODULES.items():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        tree = ast.parse(text, filename=str(path))
        local = set()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                local.update(id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom)))
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in MODULES else module
                           for a in node.names]
            for t in targets:
                if t.split(".")[0] == "biofatigue":
                    t = _resolve(t)
                found.append(Import(name, t, node.lineno, id(node) in local, lines[node.lineno - 1]))
    return found


IMPORTS = _imports()
INTERNAL = [i for i in IMPORTS if i.target.split(".")[0] == "biofatigue"]


def _unit(module: str) -> str:
    """The top-level unit of ``biofatigue`` a module belongs to (``biofatigue`` for the root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "biofatigue"


def _package_of(module: str) -> str:
    path, is_package = MODULES[module]
    return module if is_package else module.rsplit(".", 1)[0]


def _with_packages(module: str) -> set[str]:
    """``module`` and the packages above it: importing it runs their ``__init__`` first."""
    parts = module.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts) + 1)} & set(MODULES)


def _heavy_modules() -> set[str]:
    """biofatigue modules whose import (module level, transitively) loads a heavy dependency."""
    top = defaultdict(set)
    heavy = set()
    for i in IMPORTS:
        if i.local:
            continue
        if i.target.split(".")[0] in HEAVY:
            heavy.add(i.source)
        elif i.target in MODULES:
            top[i.source] |= _with_packages(i.target)
    changed = True
    while changed:
        changed = False
        for m, targets in top.items():
            if m not in heavy and targets & heavy:
                heavy.add(m)
                changed = True
    return {m for m in MODULES if _with_packages(m) & heavy}


def _cycles() -> list[list[str]]:
    graph = defaultdict(set)
    for i in INTERNAL:
        if i.target in MODULES and i.target != i.source:
            graph[i.source].add(i.target)
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    return out


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in MODULES}
    assert sorted(units - set(LAYERS)) == [], "add the new package to LAYERS (and to biofatigue/README.md)"


def test_no_import_cycles():
    assert _cycles() == []


def test_no_private_module_of_another_package():
    bad = []
    for i in INTERNAL:
        parts = i.target.split(".")
        private = [k for k, p in enumerate(parts) if p.startswith("_") and not p.startswith("__")]
        if not private or i.target == "biofatigue":
            continue
        owner = ".".join(parts[:private[0]])  # the package whose private module this is
        if owner == "biofatigue":
            continue  # top-level private modules (_opensim, _threads) are the foundation's
        if not (i.source == owner or i.source.startswith(owner + ".")):
            bad.append(repr(i))
    assert bad == []


def test_imports_follow_the_layer_order():
    bad = []
    for i in INTERNAL:
        src, dst = _unit(i.source), _unit(i.target)
        if LAYERS.get(dst, 99) > LAYERS.get(src, -1):
            bad.append(f"{i!r} (layer {LAYERS.get(src)} imports layer {LAYERS.get(dst)})")
    assert bad == []


def test_function_local_imports_only_for_heavy_dependencies():
    heavy = _heavy_modules()
    bad = []
    for i in IMPORTS:
        if not i.local or LAZY_MARK.search(i.text):
            continue
        if i.target.split(".")[0] in HEAVY or i.target in heavy:
            continue
        bad.append(f"{i!r}   {i.text.strip()}")
    assert bad == []


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _unit(m) == "core"))
def test_core_imports_only_the_foundation(module):
    """The core is what everything stands on: numpy/scipy/pandas, the foundation and the file formats."""
    for i in INTERNAL:
        if i.source == module:
            assert LAYERS[_unit(i.target)] <= 1, repr(i)


# ------------------------------------------------------------------------ the stage protocol
#: former names of ``run``; a stage defines none of them (``biofatigue.core.stage``)
FORMER_ACTION_NAMES = {"calibrate", "detect", "compute", "calculate", "estimate"}
#: what a stage works on: arguments of ``run``, never of the constructor
DATA_PARAMETERS = {"model", "motion", "orientations", "data", "recording", "table", "strides"}


def _classes() -> dict[str, tuple[list[str], dict[str, ast.FunctionDef], str]]:
    """Every module-level class of the package: its base names, methods and module."""
    out = {}
    for name, (path, _) in MODULES.items():
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ClassDef):
                bases = [b.id if isinstance(b, ast.Name) else b.attr if isinstance(b, ast.Attribute) else ""
                         for b in node.bases]
                methods = {n.name: n for n in node.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
                out[node.name] = (bases, methods, name)
    return out


CLASSES = _classes()


def _is_stage(name: str, seen: frozenset = frozenset()) -> bool:
    if name == "Stage":
        return True
    if name not in CLASSES or name in seen:
        return False
    return any(_is_stage(b, seen | {name}) for b in CLASSES[name][0])


STAGES = sorted(n for n in CLASSES if n != "Stage" and _is_stage(n))


def test_the_stages_are_found():
    assert {"ImuCalibration", "InverseKinematics", "ImuEventDetector", "InverseDynamics",
            "GaitParameters"} <= set(STAGES)


@pytest.mark.parametrize("stage", STAGES)
def test_a_stage_has_one_action_method_run(stage):
    bases, methods, module = CLASSES[stage]
    former = sorted(FORMER_ACTION_NAMES & set(methods))
    assert former == [], f"{module}.{stage} defines {former}: the action method is run"
    if not stage.startswith("Base") and "__init__" in methods:
        assert "run" in methods or any("run" in CLASSES.get(b, ([], {}, ""))[1] for b in bases), stage


@pytest.mark.parametrize("stage", STAGES)
def test_a_stage_constructor_takes_no_data(stage):
    _, methods, module = CLASSES[stage]
    init = methods.get("__init__")
    if init is None:
        return
    params = {a.arg for a in [*init.args.posonlyargs, *init.args.args, *init.args.kwonlyargs]}
    assert sorted(params & DATA_PARAMETERS) == [], (
        f"{module}.{stage}.__init__ takes data: pass it to run(...) instead")


def test_one_toml_reader():
    """TOML is read in biofatigue.core.config only (read_toml; build_params for the dataclasses)."""
    readers = sorted({i.source for i in IMPORTS if i.target.split(".")[0] == "tomllib"})
    assert readers == ["biofatigue.core.config"]
