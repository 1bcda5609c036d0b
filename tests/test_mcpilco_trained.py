"""The shipped MC-PILCO policies (trained_policies/): exactly the files the registered deployments run, each listed in
the manifest with its sha256, command, seed, commit, wall time and robot time within the budgets; the report
policy's fast swing-up, the deployed controllers end upright, the ``mcpilco`` policies balance with the LQR off,
and the score bars of the shipped ``mcpilco``. (The rounds that chose them are checked by ``make records``.)"""

from __future__ import annotations

import hashlib
import json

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
DEPLOYMENTS = ("mcpilco", "mcpilco_report", "mcpilco_hw", "mcpilco_global")
MANIFEST = json.loads((POLICY_DIR / "manifest.json").read_text())["files"]


def _deployed_files() -> dict[str, tuple[str, str]]:
    """Every policy file the registered deployments run: {path under trained_policies/: (deployment, option)}."""
    out = {}
    for name in DEPLOYMENTS:
        for robot in ROBOTS:
            opts = deploy.options(controller_config(name, robot))
            for option, given in (("policy", opts.policy), ("recovery_policy", opts.recovery_policy)):
                if given is not None:
                    out[str(deploy.resolve(given).relative_to(POLICY_DIR))] = (name, option)
    return out


def test_the_shipped_files_are_the_deployed_ones_with_the_manifest():
    deployed = _deployed_files()
    shipped = sorted(str(p.relative_to(POLICY_DIR)) for p in POLICY_DIR.rglob("*") if p.is_file()
                     and "__pycache__" not in p.parts)
    want = sorted([*deployed, *(str(POLICY_DIR.joinpath(f).with_suffix(".json").relative_to(POLICY_DIR))
                                for f in deployed), "__init__.py", "manifest.json"])
    assert shipped == want
    assert sorted(MANIFEST) == sorted(deployed)
    for rel, (name, option) in deployed.items():
        entry = MANIFEST[rel]
        assert (entry["deployment"], entry["option"]) == (name, option)
        assert hashlib.sha256((POLICY_DIR / rel).read_bytes()).hexdigest() == entry["sha256"]
        assert entry["command"] is None or entry["command"].startswith("python -m controllers.mcpilco.")
        assert isinstance(entry["seed"], int) and entry["commit"] and entry["wall_time_s"] > 0
        assert entry["robot_time_s"] > 0
        load_policy(POLICY_DIR / rel)  # a valid policy file with its json


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_mcpilco_deployment_was_trained_within_the_budget(robot):
    """The files of the registered mcpilco: trained by one pipeline run in at most 30 min and 60 s of robot time."""
    entries = [e for e in MANIFEST.values() if e["deployment"] == "mcpilco" and f"--robot {robot}" in e["command"]]
    assert {e["option"] for e in entries} == {"policy", "recovery_policy"}
    assert all(e["deployment_wall_time_s"] <= 30 * 60 and e["deployment_robot_time_s"] <= 60.0 for e in entries)
    assert all(e["wall_time_s"] <= e["deployment_wall_time_s"] and e["robot_time_s"] <= 60.0 for e in entries)


@pytest.mark.parametrize("robot", ROBOTS)
def test_report_policy_metadata(robot):
    arrays, meta = load_policy(deploy.policy_path(robot, controller_config("mcpilco_report", robot)))
    assert arrays["centers"].shape == (200, 6)
    assert meta["u_max"] == 1.5 and meta["robot"] == robot
    assert meta["training_command"].startswith(f"python -m controllers.mcpilco.train --robot {robot}")
    assert meta["interaction_s"] <= 60.0
    assert meta["wall_time_s"] > 0 and isinstance(meta["seed"], int) and meta["commit"]


@pytest.mark.parametrize("robot, t_max", [("pendubot", 1.5), ("acrobot", 1.5)])
def test_report_policy_swings_up_fast(robot, t_max):
    arrays, meta = load_policy(deploy.policy_path(robot, controller_config("mcpilco_report", robot)))
    params = load_stage("v2").robot_parameters(robot)
    ctrl = PolicyController(NumpyPolicy.from_arrays(arrays, meta["u_max"]), active=meta["active_joint"])
    tr = simulate(ctrl, params, config=SimConfig(t_final=t_max))
    h = plant.end_effector_height(tr.X, params)
    assert h.max() > 0.45  # above 0.9 (l1 + l2) within t_max seconds, policy alone
    assert np.abs(tr.U).max() <= 1.5


@pytest.mark.parametrize("name", ["mcpilco", "mcpilco_report"])
@pytest.mark.parametrize("robot", ROBOTS)
def test_deployed_mcpilco_ends_upright(robot, name):
    params = load_stage("v2").robot_parameters(robot)
    tr = simulate(make_controller(name, robot), params, config=SimConfig(t_final=6.0))
    y = tr.X[-1]
    assert abs(np.mod(y[0], 2 * np.pi) - np.pi) < 0.05 and abs(np.mod(y[1] + np.pi, 2 * np.pi) - np.pi) < 0.05
    assert np.abs(y[2:]).max() < 0.1


def balances_alone(robot: str, cfg: dict) -> bool:
    """The nominal 10 s run of the deployment ``cfg`` is in the stage's success box for the whole last second."""
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    tr = simulate(deploy.build(robot, params, cfg), params, config=SimConfig.from_stage(stage))
    last = tr.T >= tr.T[-1] - 1.0
    return bool(final_state_success(tr.X[last], stage.goal, stage.robustness["success_epsilon"]).all())


@pytest.mark.parametrize("robot", ROBOTS)
def test_mcpilco_with_the_lqr_off_ends_in_the_success_box(robot):
    """use_lqr: false: the nominal 10 s run of mcpilco ends inside the stage's success box, and by balancing: in
    the box for the whole last second. What balances is a balance head with an LQR gain: the pendubot's recovery
    policy's (the learnt model's LQR, frozen), the acrobot's the stabiliser's design on the nominal model
    (balance_head_level) - docs/mcpilco.md."""
    assert balances_alone(robot, {**controller_config("mcpilco", robot), "use_lqr": False})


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


@pytest.mark.parametrize("robot, tol", [("pendubot", 0.02), ("acrobot", 0.005)])  # measured 0.010, 0.0015 Nm
def test_with_the_lqr_off_the_balancing_is_the_heads_lqr_feedback(robot, tol):
    """What holds mcpilco's nominal run at the top with the LQR off is the recovery policy's balance head: from the
    first state after recovery_after where its gate is above 0.99 on, the policy's torque is the head's linear
    feedback u_M tanh(k.e / u_M) to within ``tol`` Nm (k: the pendubot's head, the learnt model's LQR gain; the
    acrobot's, the stabiliser's LQR gain on the nominal model, balance_head_level)."""
    from controllers.mcpilco.policy.sum_of_gaussians import head_error_numpy

    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    cfg = {**controller_config("mcpilco", robot), "use_lqr": False}
    recovery = deploy._parts(robot, params, cfg)["first"]
    head = getattr(recovery.later, "policy", recovery.later)  # the recovery policy behind its energy brake
    tr = simulate(deploy.build(robot, params, cfg), params, config=SimConfig.from_stage(stage))
    caught = np.flatnonzero((head.head_gate(tr.X) > 0.99) & (tr.T >= recovery.later_from))
    after = tr.X[caught[0]:]
    assert tr.T[caught[0]] < 3.0 and len(after) > 3000
    feedback = head.u_max * np.tanh(head_error_numpy(after) @ head.head[0] / head.u_max)
    assert np.abs(head(after) - feedback).max() < tol
