"""Where the MC-PILCO records are (docs/notebook/mcpilco/records/: the training runs, validation grids and
pipeline records of the rounds, laid out as trained_policies/<robot>/ was when they were made), and the shorthands
the record checks share."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.learning.validate import evaluate, validation_runs
from simulator.stage import load_stage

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
    """controllers.mcpilco.learning.validate's row of the deployment ``cfg`` (performance runs within +-1 %)."""
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = validation_runs(stage, params, n, n_perf, seed, perf_spread=0.01)
    return evaluate(lambda: deploy.build(robot, params, cfg), runs, stage)


def rows_by_options(path: Path) -> dict[str, dict[bool, dict]]:
    """A validation record's rows keyed by their options (json, sorted keys, use_lqr left out), then by use_lqr."""
    by: dict[str, dict[bool, dict]] = {}
    for r in read(path):
        opts = {k: v for k, v in r["options"].items() if k != "use_lqr"}
        by.setdefault(json.dumps(opts, sort_keys=True), {})[r["options"]["use_lqr"]] = r
    return by
