"""Pinned results: what the project publishes (leaderboard/results, the README tables built from them, the sha256
tables of the MC-PILCO policies) is recomputed here, so a change that moves a published number fails a test.

What the arithmetic fixes on any machine is pinned to 1e-12 (the nominal runs, the TVLQR's robustness sweep); the
scores of chaotic run families (the MC-PILCO robustness sweeps, stages v3 and hw) are compared within their stated
tolerance (tests/tolerance.py), and a difference from the stored value is reported with the machine the stored
result was made on (docs/reproducibility.md)."""

from __future__ import annotations

import csv
import hashlib
import json
import re
from pathlib import Path

import pytest

from controllers.registry import make_controller
from scoring.machine import LIBRARIES, differences
from scoring.performance import PERFORMANCE_KEYS, score_trajectory
from scoring.runner import Benchmark
from simulator.stage import load_stage
from tests.tolerance import (
    assert_within,
    fraction_tolerance,
    mean_of_tolerance,
    mean_tolerance,
    score_tolerance,
)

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
#: the MC-PILCO deployments, whose robustness runs are chaotic (swing-ups on changed plants, under noise and pulses):
#: their robustness result is recomputed and compared within its tolerance
ROBUSTNESS_CHAOTIC = [("pendubot", "mcpilco"), ("acrobot", "mcpilco")]
#: stored results of chaotic run families recomputed here (seconds each): v3 of the global policies (the acrobot's
#: is the issue's example, 0.310 +- 0.055 here and 0.293 +- 0.063 on another AMD EPYC) and hw of the hw policies
CHAOTIC_PINNED = [("v3", "acrobot", "mcpilco_global"), ("v3", "pendubot", "mcpilco_global"),
                  ("hw", "pendubot", "mcpilco_hw"), ("hw", "acrobot", "mcpilco_hw")]
ALL_STORED = sorted(RESULTS.glob("**/scores.json"))


def _made_on(stored: dict) -> str:
    """Where a stored result was made, for the message of a comparison within a tolerance."""
    other = differences(stored.get("machine"))
    return f"(stored on another machine: {'; '.join(other)})" if other else "(stored on this machine)"


def close(got: float, ref: float, rtol: float) -> bool:
    return got == ref or abs(got - ref) <= rtol * abs(ref)


def test_every_robot_and_registered_controller_has_a_committed_result():
    names = {(p.parent.name, p.name) for p in COMMITTED}
    assert {(r, n) for r in ("pendubot", "acrobot") for n in ("lqr", "tvlqr", "ilqr_riccati", "ilqr_mpc")} <= names


@pytest.mark.parametrize("folder", COMMITTED, ids=[f"{p.parent.name}-{p.name}" for p in COMMITTED])
def test_nominal_performance_of_committed_result(folder):
    robot, name = folder.parent.name, folder.name
    committed = json.loads((folder / "scores.json").read_text())
    assert committed["seeds"] == [0] and committed["stage"] == "v2" and committed["kind"] == "v2"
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


def _robustness(robot: str, name: str, checkpoint: Path) -> tuple[dict, list[dict], dict[str, float]]:
    """The stored result of ``name`` on ``robot``, and its 722 robustness runs and sub-scores recomputed."""
    from scoring.robustness import sub_scores

    committed = json.loads((RESULTS / robot / name / "scores.json").read_text())
    with Benchmark(name, robot, STAGE.robot_parameters(robot), STAGE, 0, 1, progress_bar=False) as bench:
        rows = bench.robustness(checkpoint)
    return committed, rows, sub_scores(rows, STAGE)


@pytest.mark.parametrize(("robot", "name"), ROBUSTNESS_PINNED)
def test_full_robustness_result_of_committed_result(robot, name, tmp_path):
    """Exact: the TVLQR's outcomes are not chaotic. Its runs' last bits change with OpenBLAS's kernels (make
    test-generic), its 722 outcomes and sub-scores do not (docs/reproducibility.md)."""
    folder = RESULTS / robot / name
    committed, rows, scores = _robustness(robot, name, tmp_path / "checkpoint")
    for key, value in committed["robustness"].items():
        assert close(scores[key], value, 1e-12), (key, scores[key], value)
    with open(folder / "robustness_runs.csv") as fh:
        stored = list(csv.DictReader(fh))
    assert len(stored) == len(rows) == 722
    assert [r["success"] for r in stored] == [str(r["success"]) for r in rows]
    assert [r["seed"] for r in stored] == [r["seed"] for r in rows]


@pytest.mark.parametrize(("robot", "name"), ROBUSTNESS_CHAOTIC)
def test_chaotic_robustness_result_within_its_tolerance(robot, name, tmp_path):
    """Each sub-score is a success fraction (the noise criteria: of the noise levels whose runs succeed in more
    than half of their repetitions), so it is compared within its binomial tolerance over its runs (levels), and
    the overall score (their mean) within the tolerance of a mean of six such estimates (tests/tolerance.py)."""
    from scoring.robustness import CRITERIA

    committed, rows, scores = _robustness(robot, name, tmp_path / "checkpoint")
    sizes = {c: len({r["value"] for r in rows if r["criterion"] == c}) if c in ("measurement_noise", "u_noise") else
             sum(r["criterion"] == c for r in rows) for c in CRITERIA}
    tolerance = {c: fraction_tolerance(committed["robustness"][c], sizes[c]) for c in CRITERIA}
    tolerance["overall"] = mean_of_tolerance([tolerance[c] for c in CRITERIA])
    for key, tol in tolerance.items():
        assert_within(scores[key], committed["robustness"][key], tol, f"v2/{robot}/{name} {key} {_made_on(committed)}")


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


@pytest.mark.parametrize("path", ALL_STORED, ids=[str(p.parent.relative_to(RESULTS)) for p in ALL_STORED])
def test_every_stored_result_names_its_machine(path):
    """Each stored scores.json records the CPU model, numba's target and the versions it was made with."""
    machine = json.loads(path.read_text()).get("machine")
    assert isinstance(machine, dict), "no machine field"
    assert {"cpu", "arch", "numba_cpu", "python", *LIBRARIES} <= set(machine) and all(machine.values()), machine


def _stored_runs(folder: Path, kind: str) -> list[dict[str, str]]:
    with open(folder / ("v3_runs.csv" if kind == "v3" else "hw_experiments.csv")) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize(("kind", "robot", "name"), CHAOTIC_PINNED)
def test_chaotic_stored_result_within_its_tolerance(kind, robot, name, tmp_path):
    """The stored v3 / hw result recomputed: the runs' setups are fixed by the seed, but which of them swing up,
    fall and recover is chaotic, so the mean score, the swing-up count and the success count are compared within
    the tolerance of their own spread over the stored runs (tests/tolerance.py), never exactly; the best score of
    an hw result (a maximum over 10 experiments) has no such tolerance and is not compared."""
    from scoring.stages_cli import evaluate_stage

    folder = RESULTS / kind / robot / name
    stored = json.loads((folder / "scores.json").read_text())
    runs = _stored_runs(folder, kind)
    part = stored[kind]
    n = len(runs)
    assert n == (part["repetitions"] * len(stored["seeds"]) if kind == "v3" else part["n_experiments"])
    per_seed = part["repetitions"] if kind == "v3" else n
    got = evaluate_stage(name, robot, load_stage(kind), stored["seeds"], tmp_path, plots=False, quiet=True,
                         runs=per_seed)[kind]
    what = f"{kind}/{robot}/{name} {_made_on(stored)}"
    if kind == "v3":
        assert (got["repetitions"], got["controller_passive_limit"]) == (part["repetitions"],
                                                                          part["controller_passive_limit"])
        # uptime scores and swing-up counts: the sample spread of the stored runs
        assert_within(got["score_mean"], part["score_mean"], mean_tolerance(part["score_std"], n), what + " score")
        assert_within(got["swingups_mean"], part["swingups_mean"], mean_tolerance(part["swingups_std"], n),
                      what + " swing-ups")
        assert_within(got["n_failed"] / n, part["n_failed"] / n, fraction_tolerance(part["n_failed"] / n, n),
                      what + " failed runs")  # binomial
    else:
        assert got["n_experiments"] == n
        # successes: binomial; mean score (0 for a failed experiment): the spread of the stored scores
        assert_within(got["successes"] / n, part["successes"] / n, fraction_tolerance(part["successes"] / n, n),
                      what + " successes")
        assert_within(got["mean"], part["mean"], score_tolerance([float(r["score"]) for r in runs]),
                      what + " mean score")
