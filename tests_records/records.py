"""Where the MC-PILCO records are (docs/notebook/mcpilco/records/: the training runs, validation grids and
pipeline records of the rounds, laid out as trained_policies/<robot>/ was when they were made), and the shorthands
the record checks share."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.learning import validate as validate_module
from controllers.mcpilco.learning.validate import FAMILIES, validation_runs
from simulator.stage import load_stage
from tests.tolerance import assert_within, fraction_tolerance, mean_of_tolerance, score_tolerance

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "docs" / "notebook" / "mcpilco" / "records"


def record_path(recorded: str | Path) -> Path:
    """A file a record names as it was then (``trained_policies/<robot>/...``): its place in the records."""
    rel = Path(recorded).relative_to("trained_policies") if str(recorded).startswith("trained_policies/") else Path(recorded)
    return RECORDS / rel


def read(path: Path):
    return json.loads(Path(path).read_text())


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_record(policy_file: Path) -> tuple[Path, dict]:
    """The training run a policy file comes from: its folder (a trial's is the folder above trials/) and the run's
    record (policy.json there)."""
    run = policy_file.parent.parent if policy_file.parent.name == "trials" else policy_file.parent
    return run, read(run / "policy.json")


def validate(robot: str, cfg: dict, n: int, n_perf: int, seed: int) -> dict:
    """controllers.mcpilco.learning.validate's row of the deployment ``cfg`` (performance runs within +-1 %), with
    the performance runs' own scores (``perf_scores``, for their spread) and ``n``."""
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = validation_runs(stage, params, n, n_perf, seed, perf_spread=0.01)
    scored: list[float] = []
    score = validate_module.realai_score

    def recorded(*args):
        scored.append(score(*args))
        return scored[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(validate_module, "realai_score", recorded)
        row = validate_module.evaluate(lambda: deploy.build(robot, params, cfg), runs, stage)
    # a run the controller failed in scores 0 without a realai_score call
    return row | {"perf_scores": scored + [0.0] * (n_perf - len(scored)), "n": n}


def assert_row(got: dict, want: dict, what: str, keys: tuple[str, ...] = ("perf_success", "perf")) -> None:
    """A recomputed validation row against a record's: every value is a chaotic run family's (policy-only
    balancing, swing-ups on changed plants), so each within its tolerance (tests/tolerance.py): the success fraction
    binomial over the performance runs, the mean score by the spread of their scores, ``rob`` (the mean of the six
    families' success fractions over ``n`` runs each) by the families' binomial tolerances."""
    tolerance = {"perf_success": fraction_tolerance(want["perf_success"], len(got["perf_scores"])),
                 "perf": score_tolerance(got["perf_scores"])}
    if "rob" in keys:
        tolerance["rob"] = mean_of_tolerance([fraction_tolerance(want[f], got["n"]) for f in FAMILIES])
    for key in keys:
        assert_within(got[key], want[key], tolerance[key], f"{what}: {key}")


def rows_by_options(path: Path) -> dict[str, dict[bool, dict]]:
    """A validation record's rows keyed by their options (json, sorted keys, use_lqr left out), then by use_lqr."""
    by: dict[str, dict[bool, dict]] = {}
    for r in read(path):
        opts = {k: v for k, v in r["options"].items() if k != "use_lqr"}
        by.setdefault(json.dumps(opts, sort_keys=True), {})[r["options"]["use_lqr"]] = r
    return by
