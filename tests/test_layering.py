"""The data flows one way: model → contacts/tasks → controller → torques → plant → log → viewer.

Each layer may import only the layers before it; this walks every module's imports with ast.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "wbc"

# module prefix → wbc modules it must never import
FORBIDDEN = {
    "wbc.model": [
        "wbc.contacts",
        "wbc.tasks",
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.viz",
        "wbc.plots",
        "wbc.estimation",
        "wbc.api",
    ],
    "wbc.contacts": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.viz",
        "wbc.estimation",
        "wbc.api",
    ],
    "wbc.tasks": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.viz",
        "wbc.estimation",
        "wbc.api",
    ],
    "wbc.problem": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant",
        "wbc.estimation",
        "wbc.simulation",
        "wbc.api",
        "wbc.viz",
    ],
    "wbc.rank": ["wbc.controllers", "wbc.qp", "wbc.plant", "wbc.simulation", "wbc.viz"],
    "wbc.controllers": [
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.viz",
        "wbc.force_control",
        "wbc.estimation",
        "wbc.api",
    ],
    "wbc.qp": [
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.viz",
        "wbc.force_control",
        "wbc.estimation",
        "wbc.api",
    ],
    "wbc.force_control": ["wbc.controllers", "wbc.qp", "wbc.plant", "wbc.simulation", "wbc.viz"],
    "wbc.plant": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.force_control",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.viz",
    ],
    # the schema and its loader: specs only, no robots, controllers or plants
    "wbc.config": [
        "wbc.model",
        "wbc.contacts",
        "wbc.tasks",
        "wbc.problem",
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant",
        "wbc.estimation",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.api",
        "wbc.viz",
    ],
    # the robot's contact shapes and their plane rules, shared by the plant and the estimators
    "wbc.geometry": [
        "wbc.model",
        "wbc.contacts",
        "wbc.tasks",
        "wbc.problem",
        "wbc.controllers",
        "wbc.qp",
        "wbc.force_control",
        "wbc.plant",
        "wbc.estimation",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.api",
        "wbc.viz",
    ],
    # what the controller infers about its contacts, from its own kinematics: never the plant
    "wbc.estimation": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.force_control",
        "wbc.plant",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.api",
        "wbc.viz",
    ],
    # one controller tick in one call: the controller side only
    "wbc.api": [
        "wbc.plant",
        "wbc.estimation",
        "wbc.force_control",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.config",
        "wbc.viz",
    ],
    # the builders: everything before the loop, nothing of the loop or after it
    "wbc.scenario": [
        "wbc.simulation",
        "wbc.log",
        "wbc.report",
        "wbc.plots",
        "wbc.outputs",
        "wbc.cli",
        "wbc.sweep",
        "wbc.api",
        "wbc.viz",
    ],
    # readers of logs and outputs only
    "wbc.log": ["wbc.controllers", "wbc.qp", "wbc.plant", "wbc.simulation", "wbc.scenario"],
    "wbc.report": ["wbc.controllers", "wbc.qp", "wbc.plant", "wbc.simulation", "wbc.scenario"],
    "wbc.plots": ["wbc.controllers", "wbc.qp", "wbc.plant", "wbc.simulation", "wbc.scenario"],
    # the viewer reads the environment's description (wbc.plant.surfaces), never the simulator
    "wbc.viz": [
        "wbc.controllers",
        "wbc.qp",
        "wbc.plant.simulator",
        "wbc.plant.sensors",
        "wbc.plant.actuation",
        "wbc.plant.contact_model",
        "wbc.estimation",
        "wbc.simulation",
        "wbc.scenario",
        "wbc.force_control",
    ],
}


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, node.lineno))
    return out


FILES = sorted(ROOT.rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=[_module(p) for p in FILES])
def test_imports_follow_the_data_flow(path):
    module = _module(path)
    rules = [
        bad
        for prefix, bad in FORBIDDEN.items()
        if module == prefix or module.startswith(prefix + ".")
    ]
    for imported, line in _imports(path):
        for bad in (b for r in rules for b in r):
            against = imported == bad or imported.startswith(bad + ".")
            assert not against, (
                f"{path.relative_to(ROOT.parent)}:{line}: {module} imports {imported}, "
                "against the one-way data flow"
            )


def _exists(module: str) -> bool:
    path = ROOT.parent.joinpath(*module.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def test_the_rules_name_modules_that_exist():
    """A misspelt or moved module in a rule would silently check nothing."""
    named = set(FORBIDDEN) | {m for bad in FORBIDDEN.values() for m in bad}
    missing = sorted(m for m in named if not _exists(m))
    assert not missing, f"layering rules name modules that do not exist: {missing}"


def test_only_the_backend_module_imports_proxsuite():
    for path in FILES:
        for imported, line in _imports(path):
            if imported.split(".")[0] == "proxsuite":
                assert _module(path) == "wbc.qp.backends", f"{path}:{line}"


@pytest.mark.parametrize("module", ["wbc.geometry", "wbc.estimation", "wbc.api"])
def test_the_controller_side_loads_without_the_plant(module):
    """Transitively too: importing the controller side never loads wbc.plant."""
    import subprocess
    import sys

    code = f"import sys, {module}; assert 'wbc.plant' not in sys.modules, sorted(sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True)
