"""Pinned results: what the project publishes (leaderboard/results, the README tables built from them, the sha256
tables of the MC-PILCO policies) is recomputed here, so a change that moves a published number fails a test."""

from __future__ import annotations

import csv
import hashlib
import json
import re
from pathlib import Path

import pytest

from controllers.registry import make_controller
from scoring.performance import PERFORMANCE_KEYS, score_trajectory
from scoring.runner import Benchmark
from simulator.stage import load_stage

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "leaderboard" / "results"
STAGE = load_stage("v2")
COMMITTED = sorted(p.parent for p in RESULTS.glob("*/*/scores.json"))
#: relative tolerance of the nominal criteria. The iLQR MPC's numba kernels are compiled for the host CPU, and
#: their last bits differ between CPUs (the committed results come from an AMD EPYC; on an Intel Xeon its states
#: differ by 4e-13 (pendubot) / 5e-12 (acrobot) from the first steps on, and the torque smoothness by 6.5e-12
#: relative); every other controller reproduces its committed numbers bit for bit.
RTOL = {"ilqr_mpc": 1e-10}
#: one fast controller per robot whose whole robustness result is recomputed
ROBUSTNESS_PINNED = [("pendubot", "tvlqr"), ("acrobot", "tvlqr")]


def close(got: float, ref: float, rtol: float) -> bool:
    return got == ref or abs(got - ref) <= rtol * abs(ref)


def test_every_robot_and_registered_controller_has_a_committed_result():
    names = {(p.parent.name, p.name) for p in COMMITTED}
    assert {(r, n) for r in ("pendubot", "acrobot") for n in ("lqr", "tvlqr", "ilqr_riccati", "ilqr_mpc")} <= names


@pytest.mark.parametrize("folder", COMMITTED, ids=[f"{p.parent.name}-{p.name}" for p in COMMITTED])
def test_nominal_performance_of_committed_result(folder):
    robot, name = folder.parent.name, folder.name
    committed = json.loads((folder / "scores.json").read_text())
    assert committed["seed"] == 0 and committed["stage"] == "v2"
    if "set" in committed:
        pytest.fail("a committed leaderboard result must use the controller's defaults")
    params = STAGE.robot_parameters(robot)
    with Benchmark(name, robot, params, STAGE, 0, 1, progress_bar=False) as bench:
        bench.controller = make_controller(name, robot, params=params)
        nominal, failure = bench.nominal()
    assert failure is None
    perf = score_trajectory(nominal.trajectory(0), params, stage="v2")
    rtol = RTOL.get(name, 1e-12)
    for key in PERFORMANCE_KEYS:
        assert close(perf[key], committed["performance"][key], rtol), (key, perf[key], committed["performance"][key])


@pytest.mark.parametrize(("robot", "name"), ROBUSTNESS_PINNED)
def test_full_robustness_result_of_committed_result(robot, name, tmp_path):
    folder = RESULTS / robot / name
    committed = json.loads((folder / "scores.json").read_text())
    params = STAGE.robot_parameters(robot)
    with Benchmark(name, robot, params, STAGE, 0, 1, progress_bar=False) as bench:
        rows = bench.robustness(tmp_path / "checkpoint")
    from scoring.robustness import sub_scores

    scores = sub_scores(rows, STAGE)
    for key, value in committed["robustness"].items():
        assert close(scores[key], value, 1e-12), (key, scores[key], value)
    with open(folder / "robustness_runs.csv") as fh:
        stored = list(csv.DictReader(fh))
    assert len(stored) == len(rows) == 722
    assert [r["success"] for r in stored] == [str(r["success"]) for r in rows]
    assert [r["seed"] for r in stored] == [r["seed"] for r in rows]


#: the published sha256 tables of the MC-PILCO policies (trained_policies/README.md until the history moved to the
#: notebook, its tables unchanged) and where those files are now: the report policies ship as mcpilco_report's, the
#: robust variant's are records of the rounds
TABLES = ROOT / "docs" / "notebook" / "mcpilco" / "2026-12-22-trained-policies.md"
RECORDS = ROOT / "docs" / "notebook" / "mcpilco" / "records"
VARIANT_FILES = {"report": lambda robot: ROOT / "trained_policies" / robot / "mcpilco_report" / "policy.npz",
                 "robust": lambda robot: RECORDS / robot / "robust" / "policy.npz"}


def test_trained_policies_readme_sha256_table_matches_the_files():
    """Each row of the published tables (one per variant, under its '### ... variant' heading) names the start of
    the sha256 of that robot's policy.npz of that variant."""
    text = TABLES.read_text()
    checked = set()
    for variant in ("report", "robust"):
        section = re.search(rf"^### {variant.capitalize()} variant.*?(?=^##)", text, flags=re.MULTILINE | re.DOTALL)
        assert section is not None, variant
        rows = re.findall(r"^\| (pendubot|acrobot) \| ([0-9a-f]{8,})…? \|", section.group(0), flags=re.MULTILINE)
        assert {robot for robot, _ in rows} == {"pendubot", "acrobot"}, (variant, rows)
        for robot, prefix in rows:
            digest = hashlib.sha256(VARIANT_FILES[variant](robot).read_bytes()).hexdigest()
            assert digest.startswith(prefix), (variant, robot, prefix, digest)
            checked.add((variant, robot))
    assert len(checked) == 4


def test_deployed_mcpilco_files_match_the_readme_table():
    """The policy and recovery-policy files that the registered `mcpilco` deploys are the ones (by sha256) listed in
    the published table of the deployed files (section "Balance head", since the fifth round), i.e. the files the
    validation grids chose (the table names them where they were then, now the records of their runs); a file
    replaced under the same name fails here."""
    from controllers.mcpilco.deployment import deploy
    from controllers.registry import controller_config

    text = TABLES.read_text()
    section = re.search(r"^## Balance head.*?(?=^##)", text, flags=re.MULTILINE | re.DOTALL)
    assert section is not None
    rows = re.findall(r"^\| (pendubot|acrobot) \| `([^`]+)` \| `(policy|recovery_policy)` \| ([0-9a-f]{8,})…? \|",
                      section.group(0), flags=re.MULTILINE)
    assert len(rows) == 4, rows
    for robot, rel, option, prefix in rows:
        cfg = controller_config("mcpilco", robot)
        path = deploy.policy_path(robot, cfg) if option == "policy" else deploy.recovery_path(cfg)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert digest == hashlib.sha256((RECORDS / rel).read_bytes()).hexdigest(), (robot, option, path)
        assert digest.startswith(prefix), (robot, option)
