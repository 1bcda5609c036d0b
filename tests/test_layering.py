"""The layers import one way: simulator/ nothing of controllers/, scoring/ (but its CLI) nothing of leaderboard/."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_no_module_of_simulator_imports_controllers():
    modules = sorted((ROOT / "simulator").rglob("*.py"))
    assert len(modules) >= 10
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported_modules(p) if m.split(".")[0] == "controllers")
                 for p in modules}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_no_module_of_scoring_but_the_cli_names_leaderboard():
    modules = sorted((ROOT / "scoring").rglob("*.py"))
    named = [str(p.relative_to(ROOT)) for p in modules if "leaderboard" in p.read_text()]
    assert named == ["scoring/run.py"]
    assert any(m.startswith("leaderboard") for m in imported_modules(ROOT / "scoring" / "run.py"))


def test_the_old_import_paths_still_work():
    from controllers.base import BatchController, has_batch
    from simulator.common import HarnessError, write_atomic
    from simulator.controller import BatchController as Moved
    from simulator.errors import HarnessError as Old
    from simulator.trajectory import write_atomic as old_write

    assert BatchController is Moved and callable(has_batch)
    assert Old is HarnessError and old_write is write_atomic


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
    """The leaderboard reuses a stored result while its inputs (leaderboard.build.COMMON + the registry's
    input_files) are unchanged, so every module of the project that building and stepping a registered controller
    imports must be among them (a child process per controller: its imports, not this session's)."""
    import json
    import subprocess
    import sys

    from controllers.registry import CONTROLLERS, input_files
    from leaderboard.build import COMMON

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
