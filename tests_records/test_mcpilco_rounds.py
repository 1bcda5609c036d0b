"""The MC-PILCO rounds replayed from their records (docs/notebook/mcpilco/records/, the narrative in
docs/notebook/mcpilco/2026-12-22-trained-policies.md): the manifest's facts are the records', the shipped files are
the records' files, each round's choice is recomputed from its grid and its test rows from the validation runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.deploy import POLICY_DIR
from controllers.mcpilco.learning.randomise import validate_config
from controllers.mcpilco.policy.files import load_policy
from controllers.registry import controller_config
from tests.test_mcpilco_trained import balances_alone
from tests.tolerance import assert_within, fraction_tolerance
from tests_records.records import (
    RECORDS,
    ROOT,
    assert_row,
    read,
    record_path,
    rows_by_options,
    run_record,
    sha256,
    validate,
)

ROBOTS = ["pendubot", "acrobot"]
MANIFEST = read(POLICY_DIR / "manifest.json")["files"]
#: the pendubot's handover options from the fourth to the fourteenth round (the fifteenth and sixteenth changed them)
TENTH_ROUND_HANDOVER = {"recovery_after": 1.5, "rate_limit": 0.2, "rate_limit_lqr_steps": 10, "hold_mode": "ramp"}
#: the acrobot's files from the fifth to the eighteenth round (the nineteenth shipped a budget retrain)
ACROBOT_FIFTH_ROUND_FILES = {"policy": str(RECORDS / "acrobot/robust/trials/trial_4.npz"),
                             "recovery_policy": str(RECORDS / "acrobot/balance/policy.npz"), "balance_head_level": None}
#: each robot's budget pipeline run that mcpilco ships (twelfth round: pendubot; nineteenth: acrobot)
BUDGET_RUNS = {"pendubot": "pipeline_seed0_starts12", "acrobot": "pipeline_seed3"}


def _source(entry: dict) -> Path:
    """The records' file a manifest entry ships (a pipeline's output, or a run's)."""
    return ROOT / Path(entry["record"]).parent / entry["output"]


@pytest.mark.parametrize("rel", sorted(MANIFEST))
def test_the_manifest_is_the_records(rel):
    """Each shipped file is its record's file, and its seed, commit, wall time and robot time are the record's."""
    entry = MANIFEST[rel]
    source = _source(entry)
    assert sha256(source) == sha256(POLICY_DIR / rel) == entry["sha256"]
    assert source.with_suffix(".json").read_bytes() == (POLICY_DIR / rel).with_suffix(".json").read_bytes()
    _, meta = run_record(source)
    assert (meta["seed"], meta["commit"], meta["wall_time_s"], meta["interaction_s"], meta["training_command"]) == (
        entry["seed"], entry["commit"], entry["wall_time_s"], entry["robot_time_s"], entry["recorded_command"])
    if "deployment_robot_time_s" in entry:  # a pipeline's file
        rec = read(ROOT / entry["record"])
        assert (rec["wall_time_s"], rec["interaction_s"]) == (entry["deployment_wall_time_s"],
                                                             entry["deployment_robot_time_s"])


@pytest.mark.parametrize("robot", ROBOTS)
def test_robust_variant_record_and_budget(robot):
    arrays, meta = load_policy(RECORDS / robot / "robust" / "policy.npz")
    assert arrays["centers"].shape == (200, 6) and meta["u_max"] == 1.5 and meta["robot"] == robot
    assert meta["variant"] == "robust" and "--variant robust" in meta["training_command"]
    assert meta["interaction_s"] <= 60.0 and meta["wall_time_s"] <= 30 * 60  # including the report policy
    assert meta["config"]["randomise"]["params"]["enabled"]


def test_budget_deployment_balances_alone_with_the_head_gate():
    """Tenth round: the pendubot's budget deployment (pipeline_seed0_starts12/) with the tenth round's options,
    policy-only, ends in the box for the whole last second since the recovery policy's energy brake no longer acts
    inside the balance head's gate (brake_head_gate); with the brake everywhere it falls after the catch at 1.5 s."""
    folder = RECORDS / "pendubot" / "pipeline_seed0_starts12"
    cfg = {**controller_config("mcpilco", "pendubot"), "use_lqr": False, **TENTH_ROUND_HANDOVER}
    assert sha256(deploy.policy_path("pendubot", cfg)) == sha256(folder / "main" / "policy.npz")
    ends = [balances_alone("pendubot", {**cfg, "brake_head_gate": gate}) for gate in (0.5, None)]
    assert ends == [True, False]


@pytest.mark.parametrize("robot", ROBOTS)
def test_balance_head_policy_record(robot):
    """The recovery policy with its balance head comes from the training command with --balance-head: the run's
    record, its interaction budget and the head; its sum of Gaussians is the global policy it started from
    (frozen), identified by the record's sha256."""
    source = _source(MANIFEST[f"{robot}/mcpilco/recovery_policy.npz"])
    run, meta = run_record(source)
    assert "--balance-head" in meta["training_command"] and meta["config"]["balance_head"]["freeze_rbf"]
    assert meta["interaction_s"] <= 60.0 and meta["own_interaction_s"] <= 12.0
    assert meta["policy_form"].endswith("+balance_head")
    init_file = run.parent / Path(meta["init_policy"]["path"]).parent.name / "policy.npz"
    assert sha256(init_file) == meta["init_policy"]["sha256"]
    rec, _ = load_policy(source)
    chosen, _ = load_policy(run / "policy.npz")
    init, _ = load_policy(init_file)
    for a in (chosen, rec):  # the sum of Gaussians is the global policy's (frozen), the head is new
        for k in ("log_lengthscales", "centers", "linear_weights"):
            assert np.array_equal(a[k], init[k])
        assert np.abs(a["balance_gain"]).max() > 10.0


@pytest.mark.parametrize("robot", ROBOTS)
def test_deployment_within_the_training_budget(robot):
    """Twelfth (pendubot) and nineteenth (acrobot) rounds: the shipped files are a budget pipeline run's; its
    deployment.json records at most 30 min of wall time and 60 s of interaction for the whole chain, names these
    two files as its deployment, and each file's run record is the step's command."""
    folder = RECORDS / robot / BUDGET_RUNS[robot]
    rec = read(folder / "deployment.json")
    assert rec["fresh"] and rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
    assert rec["interaction_s"] == sum(step["interaction_s"] for step in rec["steps"].values())
    cfg = controller_config("mcpilco", robot)
    out = Path(rec["command"].split("--out ")[1].split()[0])
    for key, path in (("policy", deploy.policy_path(robot, cfg)), ("recovery_policy", deploy.recovery_path(cfg))):
        source = folder / Path(rec["deploy"][key]).relative_to(out)
        assert sha256(source) == sha256(path)
        run, meta = run_record(source)
        assert meta["training_command"] == rec["steps"][run.name]["command"]
        assert meta["wall_time_s"] <= rec["wall_time_s"] and meta["interaction_s"] <= 60.0


def test_acrobot_policy_only_validation_record():
    """Thirteenth round (acrobot/validation_round13_seed7.json): the acrobot deployment of then, policy-only, on
    validation seed 7 (100 plants within +-1 %) is recomputed, and every retrain the rule looked at is within the
    budget and balances alone in fewer than half of those runs."""
    rows = {r["name"]: r for r in read(RECORDS / "acrobot" / "validation_round13_seed7.json")}
    got = validate("acrobot", {**controller_config("mcpilco", "acrobot"), **ACROBOT_FIFTH_ROUND_FILES,
                               "use_lqr": False}, 0, 100, 7)
    want = rows["shipped"]["policy_only"]
    assert want["perf_success"] == 0.27
    assert_row(got, want, "round 13, acrobot policy-only, validation seed 7")
    for seed in (2, 3):
        row = rows[f"pipeline_seed{seed}"]
        rec = read(RECORDS / "acrobot" / f"pipeline_seed{seed}" / "deployment.json")
        assert rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
        assert Path(row["policy"]).name == Path(rec["deploy"]["policy"]).name
        assert row["policy_only"]["perf_success"] < 0.5


def test_acrobot_gated_head_record():
    """Nineteenth round (acrobot/pipeline_seed{0..3}/validation_round19_seed0.json, pipeline_seed3/
    validation_round19_seed12.json): the rule's choice is recomputed from the seed-0 grid (per retrain the highest
    policy-only success within 0.009 of its best avg with the LQR; of those with at least half, the highest avg with
    the LQR) and is the shipped deployment; its seed-12 test rows are recomputed for the performance runs; without
    the head the same files balance alone in 3 % of seed 0's runs."""
    picks = []
    for seed in range(4):
        grid = rows_by_options(RECORDS / "acrobot" / f"pipeline_seed{seed}" / "validation_round19_seed0.json")
        by = {json.loads(k)["balance_head_level"]: v for k, v in grid.items()}
        assert sorted(by, key=str) == sorted([None, 4, 8, 16], key=str) and all(len(v) == 2 for v in by.values())
        best = max(v[True]["avg"] for v in by.values())
        alone, avg, level = max((v[False]["perf_success"], v[True]["avg"], lv) for lv, v in by.items()
                                if v[True]["avg"] >= best - 0.009)
        picks.append((avg, seed, level, alone, by[level][True]))
    assert all(p[3] >= 0.5 for p in picks)  # every retrain's pick balances alone in at least half of the runs
    _, seed, level, _, row = max(p for p in picks if p[3] >= 0.5)
    cfg = controller_config("mcpilco", "acrobot")
    assert (seed, level) == (3, 4) and cfg["balance_head_level"] == level
    assert sha256(deploy.policy_path("acrobot", cfg)) == sha256(record_path(row["policy"]))
    assert sha256(deploy.recovery_path(cfg)) == sha256(record_path(row["recovery_policy"]))
    test = read(RECORDS / "acrobot" / "pipeline_seed3" / "validation_round19_seed12.json")
    with_lqr, alone_row = (next(r for r in test if r["options"]["use_lqr"] is u) for u in (True, False))
    assert alone_row["perf_success"] >= 0.5 and with_lqr["avg"] >= 0.60
    for use, want in ((True, with_lqr), (False, alone_row)):
        got = validate("acrobot", {**cfg, "use_lqr": use}, 0, 100, 12)
        assert_row(got, want, f"round 19, acrobot gated head, use_lqr {use}, validation seed 12")
    without = validate("acrobot", {**cfg, "use_lqr": False, "balance_head_level": None}, 0, 100, 0)
    # 3 of 100 policy-only runs balance (binomial tolerance: 3 % is a chaotic family's rate, as above)
    assert_within(without["perf_success"], 0.03, fraction_tolerance(0.03, 100), "round 19, without the head")


def test_pendubot_lqr_options_record():
    """Fourteenth round (pendubot/pipeline_seed0_starts12/validation_round14_options_seed0.json): the deployed
    LQR options are the best row of the grid, and that row is recomputed on the same validation runs."""
    rows = read(RECORDS / "pendubot" / "pipeline_seed0_starts12" / "validation_round14_options_seed0.json")
    cfg = controller_config("mcpilco", "pendubot")
    best = max(rows, key=lambda r: r["avg"])
    assert all(cfg[k] == v for k, v in best["options"].items()) and len(rows) == 29
    # the other options as they were in that round (the fifteenth and sixteenth rounds changed the handover)
    got = validate("pendubot", {**cfg, **TENTH_ROUND_HANDOVER, "brake_head_gate": 0.5}, 300, 100, best["seed"])
    assert_row(got, best, "round 14, pendubot LQR options", keys=("perf", "rob"))


def test_pendubot_handover_record():
    """Sixteenth round (pendubot/pipeline_seed0_starts12/validation_round16_seed9.json): the deployment has the
    adopted options, and their policy-only performance-run success rate on validation seed 9 is recomputed (the runs
    alone), more than 0.05 above the options before."""
    record = read(RECORDS / "pendubot" / "pipeline_seed0_starts12" / "validation_round16_seed9.json")
    rows = [r for r in record if r["options"].get("use_lqr") is False]
    before, after = rows
    cfg = {**controller_config("mcpilco", "pendubot"), "use_lqr": False}
    assert all(cfg[k] == v for k, v in after["options"].items())
    got = validate("pendubot", cfg, 0, 100, 9)
    assert after["perf_success"] > before["perf_success"] + 0.05  # the record's own numbers
    assert_row(got, after, "round 16, pendubot policy-only, validation seed 9")


def test_acrobot_retrain_with_the_recorded_seed_reproduces_the_shipped_files():
    """Nineteenth round (acrobot/pipeline_seed3/retrain_check_round19.json): the pipeline run repeated with the
    recorded seed, fresh, within 30 min and 60 s, chose the same trial (the gated head included) and wrote every
    shipped file byte for byte (sha256)."""
    folder = RECORDS / "acrobot" / "pipeline_seed3"
    check = read(folder / "retrain_check_round19.json")
    rec = check["deployment"]
    assert rec["fresh"] and rec["seed"] == 3 and rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
    shipped = read(folder / "deployment.json")
    for key in ("policy", "recovery_policy"):
        assert Path(rec["deploy"][key]).name == Path(shipped["deploy"][key]).name
    for rel, sha in check["sha256"].items():
        assert sha256(folder / rel) == sha, rel
    assert {"robust/trials/trial_4.npz", "head/trials/trial_0.npz"} <= set(check["sha256"])
    assert check["sha256"]["robust/trials/trial_4.npz"] == MANIFEST["acrobot/mcpilco/policy.npz"]["sha256"]


@pytest.mark.parametrize("round_, test_seed, n_candidates", [(21, 14, 18), (22, 15, 24)])
def test_acrobot_options_rounds_record(round_, test_seed, n_candidates):
    """Twenty-first (stabiliser: rho_factor x lqr_R x balance_head_level) and twenty-second (handover) rounds,
    acrobot/pipeline_seed3/validation_round{21,22}_seed*.json: the grid's pick among the candidates that balance
    alone in at least half of the runs is recomputed from the record; on the unseen seed it does not beat the
    deployed point by more than 0.009, so the deployment keeps the deployed one; the test seed's performance rows of
    both are recomputed."""
    folder = RECORDS / "acrobot" / "pipeline_seed3"
    by = rows_by_options(folder / f"validation_round{round_}_seed0.json")
    assert len(by) == n_candidates and all(len(v) == 2 for v in by.values())
    pick = json.loads(max((v[True]["avg"], k) for k, v in by.items() if v[False]["perf_success"] >= 0.5)[1])
    cfg = controller_config("mcpilco", "acrobot")
    deployed = {k: cfg.get(k) for k in pick}  # an option the file does not give: its default, null
    if "hold_mode" in deployed and deployed["hold_mode"] is None:  # null: the policy json's, zoh here
        _, meta = load_policy(deploy.policy_path("acrobot", cfg))
        deployed["hold_mode"] = meta.get("hold_mode") or "zoh"
    assert pick != deployed and json.dumps(deployed, sort_keys=True) in by
    test = rows_by_options(folder / f"validation_round{round_}_seed{test_seed}.json")
    old, new = (test[json.dumps(o, sort_keys=True)][True] for o in (deployed, pick))
    assert new["avg"] <= old["avg"] + 0.009
    for opts, row in ((deployed, old), (pick, new)):
        got = validate("acrobot", {**cfg, **opts, "use_lqr": True}, 0, 100, test_seed)
        assert_row(got, row, f"round {round_}, acrobot options {opts}", keys=("perf",))


@pytest.mark.parametrize("robot", ROBOTS)
def test_global_variant_record(robot):
    """The first global run (global/): the v3 stage, its command and the start mixture with reset hand-overs."""
    _, meta = load_policy(RECORDS / robot / "global" / "policy.npz")
    assert meta["stage"] == "v3" and "--stage v3" in meta["training_command"] and meta["commit"]
    assert meta["interaction_s"] > 0 and meta["wall_time_s"] > 0 and isinstance(meta["seed"], int)
    assert meta["config"]["starts"]["reset"] > 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_hw_retraining_record_trials_and_transitions(robot):
    """The hw retraining run (hw/): the kept policy is its chosen trial's file, and its transitions are every
    trial's data (the initial policy's run included)."""
    folder = RECORDS / robot / "hw"
    arrays, meta = load_policy(folder / "policy.npz")
    chosen, _ = load_policy(folder / "trials" / f"trial_{meta['chosen_trial']}.npz")
    assert all(np.array_equal(arrays[k], chosen[k]) for k in arrays)
    with np.load(folder / "transitions.npz") as z:
        assert len(z["U"]) == sum(round(h["seconds"] / 0.02) - 1 for h in meta["history"])


@pytest.mark.parametrize("term", ["velocity", "torque", "torque_change", "energy"])
def test_each_cost_term_ablation_differs_from_cost_only_in_that_weight_alone(term):
    """records/configs/cost_only_no_<term>.yml (the ablation rows' particle distributions): the cost-only row
    (controllers/mcpilco/learning/particles/cost_only.yml) with exactly one weight set to 0."""
    base = validate_config(yaml.safe_load((ROOT / "controllers/mcpilco/learning/particles/cost_only.yml").read_text()))
    cfg = validate_config(yaml.safe_load((RECORDS / "configs" / f"cost_only_no_{term}.yml").read_text()))
    assert cfg["cost"][term] == 0.0 and base["cost"][term] > 0.0
    assert {k: v for k, v in cfg.items() if k != "cost"} == {k: v for k, v in base.items() if k != "cost"}
    assert {k: v for k, v in cfg["cost"].items() if k != term} == {k: v for k, v in base["cost"].items() if k != term}
