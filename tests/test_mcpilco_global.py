"""The global MC-PILCO recipe for stage v3 (registry mcpilco_global): the start-state mixture, the RK4 prior, a tiny
training run end to end (the command), the registered controller on v3, the switch back to the policy and the
absorbing switch region in the particle cost."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml

from controllers.mcpilco.learning.costs import AbsorbingRegion
from controllers.mcpilco.learning.rollout import (
    _model_noise_and_masks,
    make_step,
    particle_costs,
    rollout_cost,
)
from controllers.mcpilco.learning.settings import SettingsError, base_model, base_opt, recipe
from controllers.mcpilco.learning.starts import GivenStates, mixture_states, reset_states
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from simulator.stage import load_stage

TINY = {"n_trials": 2, "steps": [4], "explore_seconds": 1.0, "trial_seconds": 1.0, "n_basis": 20,
        "model": {"n_inducing": 10, "hyper_steps": 5}, "opt": {"n_particles": 24, "horizon": 15, "compile": False},
        "starts": {"reset_pool": 30}, "check_particles": 40}


@pytest.fixture(autouse=True)
def _float64():
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def _mixture(**fractions):
    return dataclasses.replace(recipe("global", "pendubot").starts, **fractions)


def test_reset_states_are_the_v3_hand_overs_and_seeded():
    a = reset_states("pendubot", 200, np.random.default_rng(3))
    b = reset_states("pendubot", 200, np.random.default_rng(3))
    assert a.shape == (200, 4) and np.array_equal(a, b)
    assert not np.array_equal(a, reset_states("pendubot", 200, np.random.default_rng(4)))
    # the PID moved the plant from the top at rest: hand-over velocities of several rad/s, poses left the top
    assert np.median(np.abs(a[:, 2])) > 2.0
    assert np.median(np.abs(np.mod(a[:, 0], 2 * np.pi) - np.pi)) > 0.1
    hang = reset_states("acrobot", 50, np.random.default_rng(3), x0=(0.0, 0.0, 0.0, 0.0))
    assert np.median(np.abs(hang[:, :2])) > 0.1


def test_start_states_cover_the_pose_space_and_are_reproducible():
    starts = _mixture(hanging=0.2, pose=0.5, reset=0.3)
    pool = torch.as_tensor(reset_states("pendubot", 50, np.random.default_rng(0)))
    x = mixture_states(starts, pool, 4000, 1e-4, torch.Generator().manual_seed(5))
    y = mixture_states(starts, pool, 4000, 1e-4, torch.Generator().manual_seed(5))
    assert torch.equal(x, y) and x.shape == (4000, 4)
    assert not torch.equal(x, mixture_states(starts, pool, 4000, 1e-4, torch.Generator().manual_seed(6)))
    assert float(x[:, :2].min()) >= -math.pi and float(x[:, :2].max()) < math.pi
    hang, pose = x[:800], x[800:2800]
    assert float(hang.abs().max()) < 0.1  # hanging at rest (+ N(0, 1e-4))
    for j in (0, 1):  # the pose particles fill [-pi, pi) in both joints (as the v3 targets are drawn)
        counts, _ = np.histogram(pose[:, j].numpy(), 8, (-math.pi, math.pi))
        assert counts.min() > 150
    assert 0.8 < float(pose[:, 2:].std()) < 1.2  # pose_velocity_sigma 1
    reset = x[2800:]
    diff = reset[:, None, :] - pool[None, :, :]
    diff[..., :2] = torch.remainder(diff[..., :2] + math.pi, 2 * math.pi) - math.pi  # angles modulo 2 pi
    assert float(diff.norm(dim=2).min(1).values.max()) < 1.5  # pool states + N(0, reset_sigma^2)
    with pytest.raises(SettingsError, match="summing to 1"):
        recipe("global", "pendubot", {"starts": {"hanging": 0.5, "pose": 0.5, "reset": 0.5}})


def test_rk4_prior_is_the_plant_over_one_control_period():
    from simulator.controller import ZeroController
    from simulator.simulate import SimConfig, simulate

    params = load_stage("v3").robot_parameters("acrobot")
    model = SpeedIntegrationModel(params, base_model(prior_substeps=2))
    x0 = np.array([1.0, -2.0, 8.0, -5.0])
    tr = simulate(ZeroController(), params, config=SimConfig(t_final=0.02, x0=tuple(x0)))
    d = model.prior_mean(torch.as_tensor(x0)[None], torch.zeros(1))[:, 0].numpy()
    assert np.abs(d - (tr.X[-1, 2:] - x0[2:])).max() < 1e-3
    euler = SpeedIntegrationModel(params, base_model()).prior_mean(torch.as_tensor(x0)[None], torch.zeros(1))[:, 0]
    assert np.abs(euler.numpy() - (tr.X[-1, 2:] - x0[2:])).max() > 10 * np.abs(d - (tr.X[-1, 2:] - x0[2:])).max()


def test_the_global_recipe_is_the_v3_stage_with_the_rk4_prior():
    cfg = recipe("global", "pendubot")
    assert cfg.stage == "v3" and cfg.u_max == 1.5 and cfg.starts.reset > 0 and cfg.starts.pose > 0
    assert cfg.model.prior_substeps == 2 and cfg.choice == "model_check" and cfg.region_rho_factor is None
    assert recipe("global", "acrobot", {"opt": {"horizon": 7}}).opt.horizon == 7


def _train(tmp_path, out, *extra: str) -> dict:
    """``train --stage v3`` with the TINY settings (eager torch), in this process; the run's policy json."""
    import json

    from controllers.mcpilco import train

    settings = tmp_path / "tiny.yml"
    settings.write_text(yaml.safe_dump({"common": TINY}))
    train.main(["--robot", "pendubot", "--stage", "v3", "--out", str(out), "--settings", str(settings), *extra])
    return json.loads((out / "policy.json").read_text())


def test_tiny_training_runs_end_to_end_and_the_controller_runs_on_v3(tmp_path, torch_globals):
    from controllers.mcpilco.policy.files import load_policy
    from controllers.registry import make_controller
    from scoring.v3 import score_v3, simulate_v3

    saved = _train(tmp_path, tmp_path / "a", "--seed", "3")
    arrays, _ = load_policy(tmp_path / "a" / "policy.npz")
    assert arrays["centers"].shape == (20, 6) and saved["seed"] == 3 and saved["stage"] == "v3"
    for key in ("training_command", "wall_time_s", "interaction_s", "commit", "chosen_trial", "history", "config"):
        assert key in saved
    assert saved["interaction_s"] == 1.0 + 2 * 1.0
    assert saved["config"]["starts"]["reset_pool"] == 30 and len(saved["history"]) == 2
    assert all("model_check_cost" in h for h in saved["history"])
    assert (tmp_path / "a" / "trials" / "trial_2.npz").is_file()
    assert "chosen policy" in (tmp_path / "a" / "train.log").read_text()
    again = _train(tmp_path, tmp_path / "b", "--seed", "3")
    assert np.array_equal(load_policy(tmp_path / "b" / "policy.npz")[0]["linear_weights"], arrays["linear_weights"])
    assert again["chosen_trial"] == saved["chosen_trial"] in (1, 2)
    # continuing from the policy: the record adds the first run's interaction
    cont = _train(tmp_path, tmp_path / "c", "--seed", "4", "--init", str(tmp_path / "a" / "policy.npz"))
    assert cont["interaction_s"] == 2 * saved["interaction_s"] and cont["init_policy"]["training_command"]
    # the registered controller with this policy, on two 60 s v3 episodes
    ctrl = make_controller("mcpilco_global", "pendubot", stage="v3",
                           overrides={"policy": str(tmp_path / "a" / "policy.npz")})
    s = score_v3(simulate_v3(ctrl, "pendubot", "v3", seeds=(11,), repetitions=2))
    assert s["repetitions"] == 2 and s["n_failed"] == 0 and 0.0 <= s["score_mean"] <= 1.0


def train_in_process(capsys, argv: list[str]) -> tuple[int, str]:
    """``python -m controllers.mcpilco.train ARGV`` as its ``main(argv)`` in this process: (exit status, stderr).
    Any exception but the command's SystemExit (a traceback in the real command) fails the test."""
    from controllers.mcpilco import train

    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        train.main(argv)
    return exit_info.value.code, capsys.readouterr().err


def test_cli_stage_v3_rejects_v2_only_flags_and_bad_init(tmp_path, capsys, torch_globals):
    """The real command once (its exit status and stderr), the second input through its main (each real command
    here is a torch start-up of a few seconds)."""
    r = subprocess.run([sys.executable, "-m", "controllers.mcpilco.train", "--robot", "pendubot", "--stage", "v3",
                        "--variant", "report"], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--stage v3" in r.stderr and "Traceback" not in r.stderr
    code, err = train_in_process(capsys, ["--robot", "pendubot", "--stage", "v3", "--init", str(tmp_path / "missing.npz")])
    assert code == 2 and err.startswith("error: --init") and "Traceback" not in err
    # a negative seed (no numpy generator takes one) is refused before any work, by train and by validate
    code, err = train_in_process(capsys, ["--robot", "acrobot", "--seed", "-1"])
    assert code == 2 and "--seed must be >= 0" in err and "Traceback" not in err
    from controllers.mcpilco.learning import validate

    assert validate.main(["--robot", "acrobot", "--seed", "-1"]) == 2
    assert capsys.readouterr().err.strip() == "error: --seed must be >= 0, got -1"


def test_switch_back_rho_factor_hands_back_to_the_policy():
    from controllers.mcpilco.deployment import deploy
    from controllers.mcpilco.deployment.deploy import POLICY_DIR
    from controllers.registry import controller_config

    params = load_stage("v3").robot_parameters("pendubot")
    policy = POLICY_DIR / "pendubot" / "mcpilco_report" / "policy.npz"
    cfg = {**controller_config("mcpilco_global", "pendubot"), "policy": str(policy), "rho_factor": 1.0,
           "switch_back_rho_factor": 2.0}
    ctrl = deploy.build("pendubot", params, cfg)
    ctrl.reset_batch(2)
    top = np.array([[math.pi, 0.0, 0.0, 0.0], [math.pi, 0.0, 0.0, 0.0]])
    ctrl.get_control_batch(0.0, top)
    assert ctrl.active_second.all()
    far = np.array([[math.pi, 0.0, 0.0, 0.0], [0.3, 1.0, 0.0, 0.0]])
    ctrl.get_control_batch(0.002, far)
    assert ctrl.active_second.tolist() == [True, False]
    never = deploy.build("pendubot", params, {**cfg, "switch_back_rho_factor": None})
    never.reset_batch(1)
    never.get_control_batch(0.0, top[:1])
    never.get_control_batch(0.002, far[1:])
    assert never.active_second.tolist() == [True]


def test_validate_v3_cli_bad_input_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "controllers.mcpilco.learning.validate_v3", "--robot", "pendubot",
                        "--policy-dir", str(tmp_path), "--rho-factors", "a,b"], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("error: --rho-factors") and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "controllers.mcpilco.learning.validate_v3", "--robot", "pendubot",
                        "--policy-dir", str(tmp_path), "--lqr-Rs", "none,-1"], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("error: --lqr-Rs") and "Traceback" not in r.stderr


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_shipped_global_policy_on_v3_validation_episodes(robot):
    """The deployed global policy (a v3 run's trial, its record in the manifest) on two v3 validation episodes
    (not scored ones): clearly above the v2 controllers' 0.04-0.15."""
    import json

    from controllers.mcpilco.deployment.deploy import POLICY_DIR
    from controllers.mcpilco.learning.validate import VALIDATION_ENTROPY
    from controllers.registry import make_controller
    from scoring.v3 import score_v3, simulate_v3

    entry = json.loads((POLICY_DIR / "manifest.json").read_text())["files"][f"{robot}/mcpilco_global/policy.npz"]
    assert "--stage v3 --init" in entry["command"] and entry["chain"][-1] == entry["command"]
    s = score_v3(simulate_v3(make_controller("mcpilco_global", robot, stage="v3"), robot, "v3",
                             seeds=(VALIDATION_ENTROPY,), repetitions=2))
    assert s["n_failed"] == 0 and s["score_mean"] > 0.17


# ------------------------------------------------------------------ the absorbing LQR region (region_rho_factor)
def _region_setup(robot="pendubot", n_basis=20, horizon=40):
    from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy

    params = load_stage("v3").robot_parameters(robot)
    model = SpeedIntegrationModel(params, base_model(prior_substeps=2))  # no GP: the prior mean alone
    policy = TorchPolicy.random(n_basis, 1.5, torch.Generator().manual_seed(1))
    cfg = base_opt(horizon=horizon, compile=False)
    return model, policy, cfg


def _hand_made_particles(n_near=300):
    """[goal at rest (inside), hanging at rest (outside)] + near-top states with random velocities (some enter the
    region later, some leave it)."""
    rng = np.random.default_rng(7)
    near = np.c_[np.pi + rng.normal(0, 0.25, n_near), rng.normal(0, 0.25, n_near), rng.normal(0, 1.5, (n_near, 2))]
    near[::3, 0] -= 2 * np.pi  # the other top: q1 = -pi
    return torch.as_tensor(np.r_[[[np.pi, 0, 0, 0], [0, 0, 0, 0]], near])


def test_absorbing_region_is_the_deployments_switch_region():
    from controllers.mcpilco.deployment import deploy
    from controllers.registry import controller_config
    from controllers.switching import in_region

    for robot, factor in (("pendubot", 8.0), ("acrobot", 4.0)):
        region = AbsorbingRegion.for_robot(robot, factor)
        params = load_stage("v3").controller_parameters(robot)
        ctrl = deploy.build(robot, params, {**controller_config("mcpilco_global", robot), "rho_factor": factor})
        assert region.level == pytest.approx(ctrl.rho, rel=1e-12)
        X = _hand_made_particles(2000).numpy()
        X[1002:, :2] += 2 * np.pi * np.random.default_rng(0).integers(-2, 3, (1000, 2))  # any turn
        want = in_region(ctrl.second.S, ctrl.rho, (np.pi, 0.0, 0.0, 0.0))(0.0, X)
        got = region.inside(torch.as_tensor(X)).numpy()
        assert 0.05 < want.mean() < 0.95 and np.array_equal(got == 1.0, want) and set(np.unique(got)) <= {0.0, 1.0}


def test_absorbing_region_gives_the_goal_cost_from_the_first_state_inside_on():
    from controllers.switching import in_region

    model, policy, cfg = _region_setup()
    region = AbsorbingRegion.for_robot("pendubot", 8.0)
    x = _hand_made_particles()
    off, states = particle_costs(model, policy, x, cfg, torch.Generator().manual_seed(2), 0.25)
    on, states_on = particle_costs(model, policy, x, cfg, torch.Generator().manual_seed(2), 0.25, region)
    assert torch.equal(states, states_on)  # the cost changes, not the rollout
    off, on, states = off.detach(), on.detach(), states.detach()
    # inside flags of every state by the deployment's own condition, made absorbing
    cond = in_region(region.S.numpy(), region.level, region.goal.numpy())
    flags = np.stack([cond(0.0, s) for s in states.detach().numpy()])  # [H, N]
    absorbed = np.maximum.accumulate(flags, axis=0)
    assert np.array_equal(on.detach().numpy(), np.where(absorbed, 0.0, off.detach().numpy()))
    # the hand-made particles: at the goal -> 0 throughout; hanging -> never inside, its cost unchanged (> 0)
    assert float(on[:, 0].abs().max()) == 0.0 and float(off[0, 0]) == 0.0
    assert not absorbed[:, 1].any() and torch.equal(on[:, 1], off[:, 1]) and float(on[:, 1].min()) > 0.5
    # among the near-top ones: some enter after t = 0, some start inside and leave (still 0 after leaving)
    enter = (~flags[0]) & absorbed[-1]
    leave = flags[0] & ~flags[-1]
    assert enter.sum() >= 5 and leave.sum() >= 5
    j = int(np.flatnonzero(enter)[0])
    t_in = int(np.argmax(flags[:, j]))
    assert float(on[:t_in, j].min()) > 0.0 and float(on[t_in:, j].abs().max()) == 0.0
    k = int(np.flatnonzero(leave)[0])
    assert float(on[:, k].abs().max()) == 0.0 and float(off[-1, k]) > 0.0
    # the mean cost: the per-particle costs summed over time, averaged over the particles
    J, _ = rollout_cost(model, policy, GivenStates(x), cfg, torch.Generator().manual_seed(2), 0.25, region=region)
    J, on, off = float(J.detach()), float(on.detach().sum(0).mean()), float(off.detach().sum(0).mean())
    assert J == pytest.approx(on, rel=1e-12) and J < off


def test_absorbing_region_gradients_hard_and_soft():
    model, policy, cfg = _region_setup(horizon=25)
    x = _hand_made_particles(100)
    grads = {}
    for soft in (0.0, 0.2):
        region = AbsorbingRegion.for_robot("pendubot", 8.0, softness=soft)
        for q in policy.parameters():
            q.grad = None
        J, _ = rollout_cost(model, policy, GivenStates(x), cfg, torch.Generator().manual_seed(3), 0.0, region=region)
        J.backward()
        grads[soft] = torch.cat([q.grad.flatten() for q in policy.parameters()])
        assert torch.isfinite(grads[soft]).all() and float(grads[soft].abs().max()) > 0.0
        w = region.inside(x)
        assert float(w.min()) >= 0.0 and float(w.max()) <= 1.0
    # the soft mask adds the gradient of entering the region (its weights depend on the states)
    assert not torch.allclose(grads[0.0], grads[0.2])
    with pytest.raises(SettingsError, match="region_rho_factor"):
        recipe("global", "pendubot", {"region_rho_factor": -1.0})


def test_region_off_by_default_and_the_rollout_unchanged():
    """Default (recipes.yml region_rho_factor null): no region, and the rollout is the one before the option
    (written out here as it was), bit for bit, value and gradients."""
    from controllers.mcpilco.learning.costs import saturated_cost

    for robot in ("pendubot", "acrobot"):
        assert recipe("global", robot).region_rho_factor is None
    on = recipe("global", "pendubot", {"region_rho_factor": 8.0})
    assert on.to_dict()["region_rho_factor"] == 8.0 and on.to_dict()["region_softness"] == 0.0
    model, policy, cfg = _region_setup(horizon=20)
    x = _hand_made_particles(50)

    def before(x, gen, p_drop):
        N, H = x.shape[0], cfg.horizon
        eps, masks = _model_noise_and_masks(N, H, policy.linear_weights.shape[0], p_drop, gen, x.dtype)
        step = make_step(model, policy.u_max, cfg.cost_lc, cfg.compile)
        ll, c, w = policy.parameters()
        cost = saturated_cost(x, cfg.cost_lc).mean()
        for t in range(H - 1):
            x, ct = step(x, masks[t], eps[t], ll, c, w)
            cost = cost + ct
        return cost

    out = []
    for fn in (lambda: before(x, torch.Generator().manual_seed(4), 0.25),
               lambda: rollout_cost(model, policy, GivenStates(x), cfg, torch.Generator().manual_seed(4), 0.25)[0]):
        for q in policy.parameters():
            q.grad = None
        J = fn()
        J.backward()
        out.append((J.detach().clone(), [q.grad.clone() for q in policy.parameters()]))
    assert torch.equal(out[0][0], out[1][0]) and all(torch.equal(a, b) for a, b in zip(out[0][1], out[1][1]))


def test_cli_region_flags_are_checked(capsys, torch_globals):
    """The real command for the first input, its main in this process for the others (as above)."""
    for i, extra in enumerate((["--stage", "v2", "--region-factor", "8"], ["--stage", "v3", "--region-factor", "0"],
                               ["--stage", "v3", "--region-softness", "0.1"])):
        if i == 0:
            r = subprocess.run([sys.executable, "-m", "controllers.mcpilco.train", "--robot", "pendubot", *extra],
                               check=False, capture_output=True, text=True, timeout=120)
            code, err = r.returncode, r.stderr
        else:
            code, err = train_in_process(capsys, ["--robot", "pendubot", *extra])
        assert code == 2 and "region" in err and "Traceback" not in err
    for extra in (["--stage", "v2", "--variant", "report", "--u-max", "3"], ["--stage", "v2", "--u-max", "7"],
                  ["--stage", "v3", "--u-max", "0"], ["--stage", "v3", "--u-max", "6.5"]):
        code, err = train_in_process(capsys, ["--robot", "pendubot", *extra])
        assert code == 2 and "Traceback" not in err
        assert "--u-max is for --stage v3 or the robust variant on v2 and must be in (0, 6] Nm" in err
    for extra in (["--variant", "report", "--n-starts", "0"], ["--variant", "report", "--n-starts", "101"],
                  ["--variant", "robust", "--n-starts", "8"], ["--stage", "v3", "--n-starts", "8"]):
        code, err = train_in_process(capsys, ["--robot", "pendubot", *extra])
        assert code == 2 and "Traceback" not in err
        assert "--n-starts is for a stage-v2 run from a random policy (the report variant or --init none)" in err
