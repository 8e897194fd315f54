"""The tree keeps its shape: layers import only downwards, no import cycle, and
the resolved spaces stay what they were."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from sweeper.cli import main
from sweeper.space import available_spaces

ROOT = Path(__file__).resolve().parent.parent
PLANS = Path(__file__).parent / "plans"

# Each package of the sweeper and what it may import (besides itself, agents and
# sweeper.settings, the environment's numbers, which import none of the sweeper):
# the input at the bottom, the results folder above it, running and reading
# side by side above that (neither needs the other), the Python API on them,
# the command line on top.
BELOW_API = {"sweeper.space", "sweeper.results", "sweeper.run", "sweeper.reports"}
BENEATH_ALL = ("agents", "sweeper", "sweeper.settings")
MAY_IMPORT = {
    "sweeper.settings": set(),
    "sweeper.space": set(),
    "sweeper.results": {"sweeper.space"},
    "sweeper.run": {"sweeper.space", "sweeper.results"},
    "sweeper.reports": {"sweeper.space", "sweeper.results"},
    "sweeper.api": BELOW_API,
    "sweeper.cli": {*BELOW_API, "sweeper.api"},
}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every module of this project that ``path`` imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{alias.name}" for alias in node.names]
            found |= {node.module, *names}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
    return {name for name in found if name in MODULES}


SOURCES = sorted([*ROOT.glob("sweeper/**/*.py"), *ROOT.glob("agents/**/*.py")])
MODULES = {module_name(p) for p in SOURCES}
GRAPH = {module_name(p): imports_of(p) for p in SOURCES}


def package_of(module: str) -> str:
    if module.startswith("agents"):
        return "agents"
    return ".".join(module.split(".")[:2])


def test_the_graph_sees_the_tree():
    assert len(GRAPH) > 40 and "sweeper.run.driver" in GRAPH["sweeper.api"]


def test_agents_never_import_the_sweeper():
    offending = {m: sorted(i for i in deps if i.startswith("sweeper")) for m, deps in GRAPH.items()
                 if m.startswith("agents")}  # fmt: skip
    assert {m: deps for m, deps in offending.items() if deps} == {}


def test_each_layer_imports_only_the_layers_below_it():
    wrong = []
    for module, deps in GRAPH.items():
        layer = package_of(module)
        if layer not in MAY_IMPORT:
            continue
        for dep in deps:
            target = package_of(dep)
            if target not in (*BENEATH_ALL, layer) and target not in MAY_IMPORT[layer]:
                wrong.append(f"{module} imports {dep}")
    assert wrong == []


def test_the_command_line_runs_sweeps_through_the_api():
    """docs/ARCHITECTURE.md: `run`, `create`, `report` and the rest go through
    ``sweeper.api``; the command line calls ``sweeper/run/`` itself only for what
    the API has no use for, a worker process (`sweeper worker`) and one trial
    without a study (`sweeper train`)."""
    run = {dep for dep in GRAPH["sweeper.cli"] if package_of(dep) == "sweeper.run"}
    assert run == {"sweeper.run.worker", "sweeper.run.trial"}
    assert "sweeper.api" in GRAPH["sweeper.cli"]


def test_no_import_cycle():
    state: dict[str, str] = {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for dep in sorted(GRAPH.get(module, ())):
            if dep == module or dep not in GRAPH:
                continue
            if state.get(dep) == "open":
                raise AssertionError(" -> ".join([*path, module, dep]))
            if dep not in state:
                visit(dep, [*path, module])
        state[module] = "done"

    for module in GRAPH:
        if module not in state:
            visit(module, [])


def test_no_script_folder_hides_a_standard_module():
    """A script runs with its own folder first on sys.path, so a bench/statistics.py
    made every bench script's ``import statistics`` load it instead of Python's."""
    import sys

    for folder in ("bench", "tests"):
        shadowing = sorted(p.stem for p in (ROOT / folder).glob("*.py")
                           if p.stem in sys.stdlib_module_names)  # fmt: skip
        assert not shadowing, f"{folder}/ hides standard modules: {shadowing}"


def test_every_shipped_space_has_its_recorded_plan():
    assert {p.stem for p in PLANS.glob("*.txt")} == {
        p.stem for p in (ROOT / "search_spaces").glob("*.yaml")
    }
    assert set(available_spaces()) >= {p.stem for p in PLANS.glob("*.txt")}


@pytest.mark.parametrize("plan", sorted(PLANS.glob("*.txt")), ids=lambda p: p.stem)
def test_plan_prints_what_it_printed_before_the_schema_layer(plan, capsys):
    """``tests/plans`` was written by ``sweeper plan`` before spaces were validated
    by pydantic models; a sweep records this resolved space, so a change to it
    would make every existing sweep refuse to resume."""
    assert main(["plan", plan.stem]) == 0
    assert capsys.readouterr().out == plan.read_text()
