"""The layers import one way, and no module imports itself back through others.

Every import edge of every product module (``import``/``from`` at module level or inside functions, type-checking
ones included, relative ones resolved, and ``importlib.import_module`` / ``__import__`` / ``importlib.resources.
files`` / a fork server's preload list with literal module names) goes from a layer to the same or a lower one of
the declared order below, and the graph of all those edges has no circle, within a layer or across layers
(docs/architecture.md describes the layers and the module map).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("simulator", "controllers", "scoring", "leaderboard")

#: the declared order, lowest first; a module's layer is that of the longest prefix naming it (itself or a package
#: it is in)
LAYERS: dict[str, int] = {
    "simulator": 1,  # plant, integrators, disturbances, simulation, stages; the controller protocol
    "controllers": 2,  # what runs at deployment (and the registry that builds it by name)
    "scoring": 3,  # performance, robustness, the stages' scores, the evaluation API and its execution
    "controllers.mcpilco.learning": 4,  # training and selection of controllers, above scoring:
    "controllers.mcpilco.train": 4,  # MC-PILCO's training command (python -m controllers.mcpilco.train)
    "controllers.ilqr.validate_mpc": 4,  # the iLQR MPC's selection of its options on validation runs
    "leaderboard": 5,  # tables, charts, the static site
    "scoring.run": 5,  # the scoring CLI
}
LAYER_NAMES = {1: "simulator", 2: "controllers", 3: "scoring", 4: "learning", 5: "leaderboard and CLIs"}


#: calls whose literal string arguments name modules they import
IMPORTING_CALLS = ("import_module", "__import__", "files", "set_forkserver_preload")


def product_modules(root: Path = ROOT, packages: Iterable[str] = PACKAGES) -> dict[str, Path]:
    """{dotted module name: file} of every Python file of the product packages (package ``__init__`` files as
    the package's name)."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if "__pycache__" in parts:
                continue
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _literal_names(node: ast.Call) -> list[str]:
    names = []
    for arg in node.args[:1]:
        if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
            names.append(arg.value)
        elif isinstance(arg, (ast.List, ast.Tuple)):
            names += [e.value for e in arg.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    return names


def imported_names(module: str, path: Path) -> list[tuple[str, int]]:
    """(dotted name, line) of everything ``module`` (the file ``path``) imports, anywhere in it."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            out += [(f"{base}.{a.name}", node.lineno) for a in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if name in IMPORTING_CALLS:
                out += [(n, node.lineno) for n in _literal_names(node)]
    return out


def import_edges(modules: dict[str, Path], root: Path = ROOT) -> dict[tuple[str, str], list[str]]:
    """{(importer, imported): ["file:line", ...]} between product modules. A name resolves to the longest product
    module it starts with (``from a.b import c``: ``a.b.c`` if that is a module, else ``a.b``)."""
    edges: dict[tuple[str, str], list[str]] = {}
    for module, path in modules.items():
        for name, line in imported_names(module, path):
            parts = name.split(".")
            target = next((".".join(parts[:k]) for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in modules),
                          None)
            if target is not None and target != module:
                edges.setdefault((module, target), []).append(f"{path.relative_to(root)}:{line}")
    return edges


def layer(module: str) -> int:
    prefixes = [p for p in LAYERS if module == p or module.startswith(p + ".")]
    assert prefixes, f"{module} is in no declared layer"
    return LAYERS[max(prefixes, key=len)]


def circles(edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    graph: dict[str, list[str]] = {}
    for a, b in edges:
        graph.setdefault(a, []).append(b)
        graph.setdefault(b, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


MODULES = product_modules()
EDGES = import_edges(MODULES)


def test_the_graph_is_the_whole_product():
    assert len(MODULES) >= 80 and len(EDGES) >= 350
    assert {"simulator.stage", "controllers.registry", "scoring.runner", "leaderboard.build"} <= set(MODULES)
    assert all(layer(m) for m in MODULES)


def test_every_import_edge_runs_down_the_declared_layers():
    upward = sorted(f"{a} ({LAYER_NAMES[layer(a)]}) imports {b} ({LAYER_NAMES[layer(b)]}) at {', '.join(where)}"
                    for (a, b), where in EDGES.items() if layer(b) > layer(a))
    assert upward == []


def test_there_is_no_import_circle():
    found = circles(EDGES)
    assert found == [], "\n".join(" <-> ".join(c) for c in found)


def test_the_checker_sees_every_kind_of_import(tmp_path):
    """The checker itself, on a made-up tree: a function-level import, a relative one, import_module and
    resources.files with literal names each give their edge, and a circle through them is found."""
    (tmp_path / "simulator").mkdir()
    (tmp_path / "simulator" / "__init__.py").write_text("")
    (tmp_path / "simulator" / "a.py").write_text("def f():\n    from scoring.b import g\n")
    (tmp_path / "simulator" / "c.py").write_text("from . import a\nimport importlib\nimportlib.import_module('scoring.b')\n")
    (tmp_path / "scoring").mkdir()
    (tmp_path / "scoring" / "__init__.py").write_text("")
    (tmp_path / "scoring" / "b.py").write_text("from importlib import resources\nresources.files('simulator.c')\n")
    edges = import_edges(product_modules(tmp_path, ("simulator", "scoring")), tmp_path)
    assert set(edges) == {("simulator.a", "scoring.b"), ("simulator.c", "simulator.a"), ("simulator.c", "scoring.b"),
                          ("scoring.b", "simulator.c")}
    assert edges[("simulator.a", "scoring.b")] == ["simulator/a.py:2"]
    assert circles(edges) == [["scoring.b", "simulator.a", "simulator.c"]]  # c -> a -> b -> c
    assert [(a, b) for a, b in edges if layer(b) > layer(a)] == [("simulator.a", "scoring.b"),
                                                                  ("simulator.c", "scoring.b")]


def test_the_v3_reset_wrapper_asks_the_protocol_not_the_controller_classes():
    assert [b for (a, b) in EDGES if a == "scoring.v3_resets" and b.startswith("controllers")] == []


def test_the_registry_builds_deployment_code_only():
    """The registry imports its controllers by a name held in CONTROLLERS: each must be in the controllers layer."""
    from controllers.registry import CONTROLLERS

    assert {name: module for name, (module, _) in CONTROLLERS.items() if layer(module) != 2} == {}


@pytest.mark.parametrize(("old", "name", "new"), [
    ("simulator.common", "HarnessError", "simulator.errors"),
    ("simulator.common", "write_atomic", "simulator.common"),
    ("simulator.trajectory", "write_atomic", "simulator.common"),
    ("controllers.base", "BatchController", "simulator.controller"),
    ("controllers.base", "pause_kind", "simulator.controller"),
    ("simulator.controller", "NotAController", "simulator.errors"),
    ("controllers.registry", "ControllerSpecError", "simulator.errors"),
    ("controllers.lqr", "LQRConfigError", "simulator.errors"),
    ("controllers.riccati", "TrajectoryUnavailableError", "simulator.errors"),
    ("scoring.performance", "ScoringError", "simulator.errors"),
    ("scoring.runner", "rows_to_csv", "scoring.chunks"),
    ("scoring.runner", "run_fingerprint", "scoring.checkpoints"),
    ("scoring.runner", "build_jobs", "scoring.jobs"),
    ("scoring.runner", "WorkerPool", "scoring.pool"),
    ("scoring.api", "parse_seeds", "scoring.seeds"),
    ("scoring.api", "open_out", "scoring.outputs"),
])
def test_the_old_import_paths_still_work(old, name, new):
    import importlib

    assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new), name)


def test_every_exception_is_a_harness_error_of_one_module():
    import inspect

    from simulator import errors

    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass)
               if issubclass(c, BaseException) and not issubclass(c, Warning)]  # ControllerFaultWarning: a warning
    assert len(classes) >= 10 and all(issubclass(c, errors.HarnessError) for c in classes)
    defined = {f"{m}.{node.name}" for m, path in MODULES.items()
               for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
               if isinstance(node, ast.ClassDef) and any(getattr(b, "id", "").endswith(("Error", "Exception"))
                                                         for b in node.bases)}
    assert defined == {f"simulator.errors.{c.__name__}" for c in classes}


def test_leaderboard_takes_controller_inputs_from_the_registry():
    from controllers.registry import CONTROLLERS, INPUTS, input_files

    assert set(INPUTS) == set(CONTROLLERS)
    for name in CONTROLLERS:
        for rel in input_files(name):
            assert (ROOT / rel).exists(), rel
    assert "DEPENDS" not in (ROOT / "leaderboard" / "build.py").read_text()


def test_list_prints_every_registered_controller_and_help_names_the_choices():
    from controllers.registry import CONTROLLERS
    from tests.cli import cli

    listed = cli("--list")
    assert listed.returncode == 0
    for name, (_, description) in CONTROLLERS.items():
        assert any(line.startswith(name) and description in line for line in listed.stdout.splitlines()), name
    helped = cli("--help")
    assert helped.returncode == 0
    text = " ".join(helped.stdout.split())
    assert "--robot ROBOT one of: pendubot, acrobot" in text
    assert "--stage STAGE one of: v2, v3, hw, or a stage .yml file" in text


def test_every_project_module_a_controller_runs_on_is_a_fingerprinted_input():
    """The leaderboard reuses a stored result while its inputs (leaderboard.store.COMMON + the registry's
    input_files) are unchanged, so every module of the project that building and stepping a registered controller
    imports must be among them (a child process per controller: its imports, not this session's)."""
    import json
    import subprocess
    import sys

    from controllers.registry import CONTROLLERS, input_files
    from leaderboard.store import COMMON

    code = """
import json, sys
import numpy as np
before = set(sys.modules)
from controllers.registry import make_controller
from simulator.simulate import simulate_batch, SimConfig
from simulator.stage import load_stage
import dataclasses
stage = load_stage("v2")
params = stage.robot_parameters("acrobot")
ctrl = make_controller(sys.argv[1], "acrobot", params=params)
from simulator.disturbances import Disturbances
simulate_batch(ctrl, [params], [Disturbances()], [None], config=dataclasses.replace(SimConfig.from_stage(stage), t_final=0.1))
print(json.dumps(sorted(getattr(m, "__file__", None) or "" for k, m in sys.modules.items() if k not in before)))
"""
    gaps = {}
    for name in CONTROLLERS:
        if name == "ilqr_mpc":  # numba's JIT compile of the MPC takes minutes on a cold cache; its inputs: controllers/ilqr
            continue
        out = subprocess.run([sys.executable, "-c", code, name], cwd=ROOT, capture_output=True, text=True, timeout=300,
                             check=False)
        assert out.returncode == 0, out.stderr[-2000:]
        files = [Path(f).resolve() for f in json.loads(out.stdout.strip().splitlines()[-1]) if f]
        ours = [f.relative_to(ROOT).as_posix() for f in files if f.is_relative_to(ROOT) and ".venv" not in f.parts]
        covered = COMMON + input_files(name)
        missing = [f for f in ours if f.startswith(("controllers/", "simulator/", "scoring/"))
                   and not f.endswith("__init__.py") and not f.startswith("simulator/_aot/")  # built from the sources
                   and not any(f == c or f.startswith(c.rstrip("/") + "/") for c in covered)]
        if missing:
            gaps[name] = missing
    assert not gaps
