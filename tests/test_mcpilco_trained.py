"""The trained MC-PILCO policies shipped in trained_policies/<robot>/<variant>/ (skipped with a message where they
are absent): metadata and budgets, the report variant's fast swing-up, the deployed controllers end upright, and
the robust variant's policies balance by themselves (LQR off)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.deploy import POLICY_DIR
from controllers.mcpilco.deployment.hold import PolicyController
from controllers.mcpilco.policy.files import load_policy
from controllers.mcpilco.policy.sum_of_gaussians import NumpyPolicy
from controllers.registry import controller_config, make_controller
from scoring.robustness import final_state_success
from simulator import plant
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage

ROBOTS = ["pendubot", "acrobot"]
VARIANTS = {"robust": "mcpilco", "report": "mcpilco_report"}
#: the pendubot's handover options from the fourth to the fourteenth round (the fifteenth and sixteenth changed them)
TENTH_ROUND_HANDOVER = {"recovery_after": 1.5, "rate_limit": 0.2, "rate_limit_lqr_steps": 10, "hold_mode": "ramp"}
#: the acrobot's files from the fifth to the eighteenth round (the nineteenth shipped a budget retrain)
ACROBOT_FIFTH_ROUND_FILES = {"policy": "trained_policies/acrobot/robust/trials/trial_4.npz",
                             "recovery_policy": "trained_policies/acrobot/balance/policy.npz", "balance_head_level": None}
#: each robot's budget pipeline run that deploy.yml ships (twelfth round: pendubot; nineteenth: acrobot)
BUDGET_RUNS = {"pendubot": "pipeline_seed0_starts12", "acrobot": "pipeline_seed3"}


def _load(robot: str, variant: str):
    path = POLICY_DIR / robot / variant / "policy.npz"
    if not path.is_file():
        pytest.skip(f"no trained policy at {path} (python -m controllers.mcpilco.train --robot {robot} --variant {variant})")
    return load_policy(path)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("robot", ROBOTS)
def test_trained_policy_metadata_and_budget(robot, variant):
    arrays, meta = _load(robot, variant)
    assert arrays["centers"].shape == (200, 6)
    assert meta["u_max"] == 1.5 and meta["robot"] == robot
    assert meta["training_command"].startswith(f"python -m controllers.mcpilco.train --robot {robot}")
    assert meta["interaction_s"] <= 60.0
    assert meta["wall_time_s"] > 0 and isinstance(meta["seed"], int) and meta["commit"]
    if variant == "robust":
        assert meta["variant"] == "robust" and "--variant robust" in meta["training_command"]
        assert meta["wall_time_s"] <= 30 * 60  # including the report policy it starts from
        assert meta["config"]["randomise"]["params"]["enabled"]


@pytest.mark.parametrize("robot, t_max", [("pendubot", 1.5), ("acrobot", 1.5)])
def test_report_policy_swings_up_fast(robot, t_max):
    arrays, meta = _load(robot, "report")
    params = load_stage("v2").robot_parameters(robot)
    ctrl = PolicyController(NumpyPolicy.from_arrays(arrays, meta["u_max"]), active=meta["active_joint"])
    tr = simulate(ctrl, params, config=SimConfig(t_final=t_max))
    h = plant.end_effector_height(tr.X, params)
    assert h.max() > 0.45  # above 0.9 (l1 + l2) within t_max seconds, policy alone
    assert np.abs(tr.U).max() <= 1.5


@pytest.mark.parametrize("name", sorted(VARIANTS.values()))
@pytest.mark.parametrize("robot", ROBOTS)
def test_deployed_mcpilco_ends_upright(robot, name):
    _load(robot, "robust" if name == "mcpilco" else "report")
    params = load_stage("v2").robot_parameters(robot)
    tr = simulate(make_controller(name, robot), params, config=SimConfig(t_final=6.0))
    y = tr.X[-1]
    assert abs(np.mod(y[0], 2 * np.pi) - np.pi) < 0.05 and abs(np.mod(y[1] + np.pi, 2 * np.pi) - np.pi) < 0.05
    assert np.abs(y[2:]).max() < 0.1


def _balances_alone(robot: str, cfg: dict) -> bool:
    """The nominal 10 s run of the deployment ``cfg`` is in the stage's success box for the whole last second."""
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    tr = simulate(deploy.build(robot, params, cfg), params, config=SimConfig.from_stage(stage))
    last = tr.T >= tr.T[-1] - 1.0
    return bool(final_state_success(tr.X[last], stage.goal, stage.robustness["success_epsilon"]).all())


def _record(path: Path):
    """A validation record's json (the test is skipped where it is absent)."""
    if not path.is_file():
        pytest.skip(f"no record at {path}")
    return json.loads(path.read_text())


def _validate(robot: str, cfg: dict, n: int, n_perf: int, seed: int) -> dict:
    """controllers.mcpilco.learning.validate's row of the deployment ``cfg`` (performance runs within +-1 %)."""
    from controllers.mcpilco.learning.validate import evaluate, validation_runs

    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = validation_runs(stage, params, n, n_perf, seed, perf_spread=0.01)
    return evaluate(lambda: deploy.build(robot, params, cfg), runs, stage)


@pytest.mark.parametrize("robot", ROBOTS)
def test_robust_policy_alone_ends_in_the_success_box(robot):
    """use_lqr: false: the nominal 10 s run of mcpilco ends inside the stage's success box, and by balancing: in
    the box for the whole last second (the fourth deployment's acrobot run ends in the box by passing through it
    at 9.7 s, which is not what the issue asks for)."""
    _load(robot, "robust")
    assert _balances_alone(robot, {**controller_config("mcpilco", robot), "use_lqr": False})


def test_budget_deployment_balances_alone_with_the_head_gate():
    """The pendubot's budget deployment (the pipeline's run, trained_policies/pendubot/pipeline_seed0_starts12/, shipped
    since the twelfth round) with deploy.yml's options of the tenth round: policy-only, its nominal run ends in the box for the whole last second since the recovery
    policy's energy brake no longer acts inside the balance head's gate (brake_head_gate); with the brake everywhere
    (the option off) it falls again after the catch at 1.5 s."""
    folder = POLICY_DIR / "pendubot" / "pipeline_seed0_starts12"
    if not (folder / "main" / "policy.npz").is_file():
        pytest.skip(f"no pipeline run at {folder}")
    cfg = {**controller_config("mcpilco", "pendubot"), "use_lqr": False, **TENTH_ROUND_HANDOVER}
    assert cfg["policy"] == str((folder / "main" / "policy.npz").relative_to(POLICY_DIR.parent))
    ends = [_balances_alone("pendubot", {**cfg, "brake_head_gate": gate}) for gate in (0.5, None)]
    assert ends == [True, False]


def _run_record(policy_file: Path) -> tuple[Path, dict]:
    """The training run a policy file comes from: its folder (a trial's is the folder above trials/) and the run's
    record (policy.json there)."""
    run = policy_file.parent.parent if policy_file.parent.name == "trials" else policy_file.parent
    return run, json.loads((run / "policy.json").read_text())


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("robot", ROBOTS)
def test_balance_head_policy_record(robot):
    """The recovery policy with its balance head that deploy.yml names comes from the training command with
    --balance-head: the run's record, its interaction budget (with the global policy it starts from) and the head;
    its sum of Gaussians is the global policy it started from (frozen), identified by the record's sha256."""
    deployed = POLICY_DIR.parent / controller_config("mcpilco", robot)["recovery_policy"]
    if not deployed.is_file():
        pytest.skip(f"no balance-head policy at {deployed}")
    run, meta = _run_record(deployed)
    assert "--balance-head" in meta["training_command"] and meta["config"]["balance_head"]["freeze_rbf"]
    assert meta["interaction_s"] <= 60.0 and meta["own_interaction_s"] <= 12.0
    assert meta["policy_form"].endswith("+balance_head")
    init_file = run.parent / Path(meta["init_policy"]["path"]).parent.name / "policy.npz"
    assert _sha256(init_file) == meta["init_policy"]["sha256"]
    rec, _ = load_policy(deployed)
    chosen, _ = load_policy(run / "policy.npz")
    init, _ = load_policy(init_file)
    for a in (chosen, rec):  # the sum of Gaussians is the global policy's (frozen), the head is new
        for k in ("log_lengthscales", "centers", "linear_weights"):
            assert np.array_equal(a[k], init[k])
        assert np.abs(a["balance_gain"]).max() > 10.0


@pytest.mark.parametrize("robot", ROBOTS)
def test_deployment_within_the_training_budget(robot):
    """Twelfth (pendubot) and nineteenth (acrobot) rounds: the deployed files are a budget pipeline run's; its
    deployment.json records at most 30 min of wall time and 60 s of interaction for the whole chain, names these
    two files as its deployment, and each file's run record is the step's command."""
    folder = POLICY_DIR / robot / BUDGET_RUNS[robot]
    if not (folder / "deployment.json").is_file():
        pytest.skip(f"no pipeline run at {folder}")
    rec = json.loads((folder / "deployment.json").read_text())
    assert rec["fresh"] and rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
    assert rec["interaction_s"] == sum(step["interaction_s"] for step in rec["steps"].values())
    cfg = controller_config("mcpilco", robot)
    out = Path(rec["command"].split("--out ")[1])
    for key in ("policy", "recovery_policy"):
        shipped = POLICY_DIR.parent / cfg[key]
        assert shipped.relative_to(folder) == Path(rec["deploy"][key]).relative_to(out)
        run, meta = _run_record(shipped)
        assert meta["training_command"] == rec["steps"][run.name]["command"]
        assert meta["wall_time_s"] <= rec["wall_time_s"] and meta["interaction_s"] <= 60.0


def test_acrobot_policy_only_validation_record():
    """Thirteenth round (trained_policies/acrobot/validation_round13_seed7.json): the shipped acrobot deployment's
    policy-only performance row on validation seed 7 (100 plants within +-1 %) is recomputed, and every retrain
    the rule looked at is within the budget and balances alone in fewer than half of those runs."""
    rows = {r["name"]: r for r in _record(POLICY_DIR / "acrobot" / "validation_round13_seed7.json")}
    got = _validate("acrobot", {**controller_config("mcpilco", "acrobot"), **ACROBOT_FIFTH_ROUND_FILES,
                                "use_lqr": False}, 0, 100, 7)
    want = rows["shipped"]["policy_only"]
    assert got["perf_success"] == want["perf_success"] == 0.27
    np.testing.assert_allclose(got["perf"], want["perf"], rtol=1e-9)
    for seed in (2, 3):
        row = rows[f"pipeline_seed{seed}"]
        rec = json.loads((POLICY_DIR / "acrobot" / f"pipeline_seed{seed}" / "deployment.json").read_text())
        assert rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
        assert Path(row["policy"]).name == Path(rec["deploy"]["policy"]).name
        assert row["policy_only"]["perf_success"] < 0.5


def test_acrobot_gated_head_record():
    """Nineteenth round (acrobot/pipeline_seed{0..3}/validation_round19_seed0.json, pipeline_seed3/
    validation_round19_seed12.json): the rule's choice is recomputed from the seed-0 grid (per retrain the highest
    policy-only success within 0.009 of its best avg with the LQR; of those with at least half, the highest avg with
    the LQR) and is deploy.yml's; its seed-12 test rows (policy-only success >= 0.5, avg >= 0.60 with the LQR) are
    recomputed for the performance runs; without the head the same files balance alone in 3 % of seed 0's runs."""
    picks = []
    for seed in range(4):
        grid = _rows_by_options(POLICY_DIR / "acrobot" / f"pipeline_seed{seed}" / "validation_round19_seed0.json")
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
    assert cfg["policy"] == row["policy"] and cfg["recovery_policy"] == row["recovery_policy"]
    test = _record(POLICY_DIR / "acrobot" / "pipeline_seed3" / "validation_round19_seed12.json")
    with_lqr, alone_row = (next(r for r in test if r["options"]["use_lqr"] is u) for u in (True, False))
    assert alone_row["perf_success"] >= 0.5 and with_lqr["avg"] >= 0.60
    for use, want in ((True, with_lqr), (False, alone_row)):
        got = _validate("acrobot", {**cfg, "use_lqr": use}, 0, 100, 12)
        assert got["perf_success"] == want["perf_success"]
        np.testing.assert_allclose(got["perf"], want["perf"], rtol=1e-9)
    without = _validate("acrobot", {**cfg, "use_lqr": False, "balance_head_level": None}, 0, 100, 0)
    assert without["perf_success"] == 0.03


def test_pendubot_lqr_options_record():
    """Fourteenth round (pendubot/pipeline_seed0_starts12/validation_round14_options_seed0.json): the deployed
    LQR options are the best row of the grid, and that row is recomputed on the same validation runs."""
    rows = _record(POLICY_DIR / "pendubot" / "pipeline_seed0_starts12" / "validation_round14_options_seed0.json")
    cfg = controller_config("mcpilco", "pendubot")
    best = max(rows, key=lambda r: r["avg"])
    assert all(cfg[k] == v for k, v in best["options"].items()) and len(rows) == 29
    # the other options as they were in that round (the fifteenth and sixteenth rounds changed the handover)
    got = _validate("pendubot", {**cfg, **TENTH_ROUND_HANDOVER, "brake_head_gate": 0.5}, 300, 100, best["seed"])
    np.testing.assert_allclose([got["perf"], got["rob"]], [best["perf"], best["rob"]], rtol=1e-9)


def test_pendubot_handover_record():
    """Sixteenth round (pendubot/pipeline_seed0_starts12/validation_round16_seed9.json): deploy.yml has the adopted
    options, and their policy-only performance-run success rate on validation seed 9 is recomputed (the runs
    alone), more than 0.05 above the options before."""
    record = _record(POLICY_DIR / "pendubot" / "pipeline_seed0_starts12" / "validation_round16_seed9.json")
    rows = [r for r in record if r["options"].get("use_lqr") is False]
    before, after = rows
    cfg = {**controller_config("mcpilco", "pendubot"), "use_lqr": False}
    assert all(cfg[k] == v for k, v in after["options"].items())
    got = _validate("pendubot", cfg, 0, 100, 9)
    assert got["perf_success"] == after["perf_success"] > before["perf_success"] + 0.05
    np.testing.assert_allclose(got["perf"], after["perf"], rtol=1e-9)


def test_acrobot_retrain_with_the_recorded_seed_reproduces_the_shipped_files():
    """Nineteenth round (acrobot/pipeline_seed3/retrain_check_round19.json): the pipeline run repeated with the
    recorded seed, fresh, within 30 min and 60 s, chose the same trial under deploy.yml's options (the gated head
    included) and wrote every shipped file byte for byte (sha256)."""
    folder = POLICY_DIR / "acrobot" / "pipeline_seed3"
    check = _record(folder / "retrain_check_round19.json")
    rec = check["deployment"]
    assert rec["fresh"] and rec["seed"] == 3 and rec["wall_time_s"] <= 30 * 60 and rec["interaction_s"] <= 60.0
    shipped = json.loads((folder / "deployment.json").read_text())
    for key in ("policy", "recovery_policy"):
        assert Path(rec["deploy"][key]).name == Path(shipped["deploy"][key]).name
    for rel, sha in check["sha256"].items():
        assert _sha256(folder / rel) == sha, rel
    assert {"robust/trials/trial_4.npz", "head/trials/trial_0.npz"} <= set(check["sha256"])


#: issue 9's average targets, (performance + robustness) / 2 over scoring.run seeds 0, 1, 2
ISSUE_9_TARGETS = {"pendubot": 0.72, "acrobot": 0.63}


@pytest.mark.parametrize("robot", ROBOTS)
def test_issue_9_score_bars(robot):
    """The shipped mcpilco over seeds 0-2 (as python -m scoring.run --seeds 0-2 computes it): the average reaches
    issue 9's target, and each robustness sub-score's mean is at least mcpilco_report's on the same seeds."""
    import scoring

    ev = {name: scoring.evaluate(name, robot, seeds=[0, 1, 2], jobs=1, plots=False, progress=False)
          for name in ("mcpilco", "mcpilco_report")}
    ours = ev["mcpilco"]
    avg = 0.5 * (ours.performance["realai_score"] + ours.mean["overall"])
    assert avg >= ISSUE_9_TARGETS[robot], avg
    for family in ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation"):
        assert ours.mean[family] >= ev["mcpilco_report"].mean[family], family


def _rows_by_options(path: Path) -> dict[str, dict[bool, dict]]:
    """A validation record's rows keyed by their options (json, sorted keys, use_lqr left out), then by use_lqr."""
    by: dict[str, dict[bool, dict]] = {}
    for r in _record(path):
        opts = {k: v for k, v in r["options"].items() if k != "use_lqr"}
        by.setdefault(json.dumps(opts, sort_keys=True), {})[r["options"]["use_lqr"]] = r
    return by


@pytest.mark.parametrize("round_, test_seed, n_candidates", [(21, 14, 18), (22, 15, 24)])
def test_acrobot_options_rounds_record(round_, test_seed, n_candidates):
    """Twenty-first (stabiliser: rho_factor x lqr_R x balance_head_level) and twenty-second (handover) rounds,
    acrobot/pipeline_seed3/validation_round{21,22}_seed*.json: the grid's pick among the candidates that balance
    alone in at least half of the runs is recomputed from the record; on the unseen seed it does not beat the
    deployed point by more than 0.009, so deploy.yml keeps the deployed one; the test seed's performance rows of
    both are recomputed."""
    folder = POLICY_DIR / "acrobot" / "pipeline_seed3"
    by = _rows_by_options(folder / f"validation_round{round_}_seed0.json")
    assert len(by) == n_candidates and all(len(v) == 2 for v in by.values())
    pick = json.loads(max((v[True]["avg"], k) for k, v in by.items() if v[False]["perf_success"] >= 0.5)[1])
    cfg = controller_config("mcpilco", "acrobot")
    deployed = {k: cfg.get(k) for k in pick}  # an option the file does not give: its default, null
    if "hold_mode" in deployed and deployed["hold_mode"] is None:  # null: the policy json's, zoh here
        _, meta = load_policy(POLICY_DIR.parent / cfg["policy"])
        deployed["hold_mode"] = meta.get("hold_mode") or "zoh"
    assert pick != deployed and json.dumps(deployed, sort_keys=True) in by
    test = _rows_by_options(folder / f"validation_round{round_}_seed{test_seed}.json")
    old, new = (test[json.dumps(o, sort_keys=True)][True] for o in (deployed, pick))
    assert new["avg"] <= old["avg"] + 0.009
    for opts, row in ((deployed, old), (pick, new)):
        got = _validate("acrobot", {**cfg, **opts, "use_lqr": True}, 0, 100, test_seed)
        np.testing.assert_allclose(got["perf"], row["perf"], rtol=1e-9)
