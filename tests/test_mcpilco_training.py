"""MC-PILCO policy optimisation and learning loop, at smoke-test size (seconds)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from controllers.mcpilco.learning.costs import saturated_cost
from controllers.mcpilco.learning.loop import learn
from controllers.mcpilco.learning.optimise import PlateauMonitor, optimise_policy
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.learning.settings import base_model, base_opt, recipe
from controllers.mcpilco.learning.starts import GaussianStarts
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy
from simulator.stage import load_stage

torch.set_default_dtype(torch.float64)


def test_cost_has_gradient_at_rest_and_is_zero_at_goal():
    x0 = torch.zeros(1, 4)
    assert abs(saturated_cost(x0, 3.0).item() - (1 - math.exp(-math.pi**2 / 3))) < 1e-12
    x = torch.tensor([[0.01, 0.0, 0.0, 0.0], [-0.01, 0.0, 0.0, 0.0]], requires_grad=True)
    saturated_cost(x, 3.0).sum().backward()
    # |q1| - pi form: a non-zero gradient next to the hanging rest state, pointing away from it on both sides
    assert x.grad[0, 0].item() < -0.05 and x.grad[1, 0].item() > 0.05
    goal = torch.tensor([[math.pi, 0.0, 0.0, 0.0]])
    assert saturated_cost(goal, 3.0).item() == 0.0
    assert saturated_cost(-goal, 3.0).item() == 0.0  # either direction of the swing


def test_plateau_monitor_is_small_on_flat_noisy_costs_and_large_on_trends():
    rng = np.random.default_rng(0)
    flat, trend = PlateauMonitor(0.99), PlateauMonitor(0.99)
    for k in range(600):
        r_flat = flat.update(10.0 + rng.normal())
        r_trend = trend.update(100.0 - 0.5 * k + 0.1 * rng.normal())
    assert abs(r_flat) < 0.08
    assert r_trend < -0.5


def test_policy_optimisation_lowers_the_particle_cost():
    params = load_stage("v2").robot_parameters("pendubot")
    model = SpeedIntegrationModel(params, base_model())
    gen = torch.Generator().manual_seed(0)
    policy = TorchPolicy.random(30, 1.5, gen)
    cfg = base_opt(n_particles=16, horizon=40, lr=0.05, max_steps=25, p_drop=0.0, min_step=1000, compile=False)
    starts = GaussianStarts(cfg.x0_var)

    def cost() -> float:
        with torch.no_grad():
            J, _ = rollout_cost(model, policy, starts, cfg, torch.Generator().manual_seed(7), 0.0)
        return float(J)

    before = cost()
    trace = optimise_policy(policy, lambda pol, g, p: rollout_cost(model, pol, starts, cfg, g, p)[0], cfg, gen)
    assert len(trace["J"]) == 25 and all(np.isfinite(trace["J"]))
    assert cost() < before - 0.5


def test_smoke_learning_loop_is_deterministic_and_improves():
    cfg = recipe("report", "acrobot", {
        "explore_seconds": 1.0, "trial_seconds": 0.6, "n_trials": 2, "steps": [12], "n_starts": 2, "start_steps": 4,
        "model": {"n_inducing": 20, "hyper_steps": 30},
        "opt": {"n_particles": 12, "horizon": 30, "lr": 0.05, "min_step": 1000, "compile": False}})
    a = learn(cfg, seed=4, log=lambda m: None)
    b = learn(cfg, seed=4, log=lambda m: None)
    for k in a["arrays"]:
        np.testing.assert_array_equal(a["arrays"][k], b["arrays"][k])
    assert a["interaction_seconds"] == 1.0 + 2 * 0.6
    hist = a["history"]
    assert len(hist) == 2 and hist[-1]["model"]["n"] == (1.0 + 0.6) / 0.02
    assert all(h["J_last_mean10"] < h["J_first"] for h in hist)


#: the shipped runs whose recorded configuration the recipes must give (robot, recipe, a shipped file's record; the
#: other runs' records: tests_records/test_mcpilco_recipes.py)
RECORDED_RUNS = [("pendubot", "report", "pendubot/mcpilco_report/policy.json"),
                 ("acrobot", "report", "acrobot/mcpilco_report/policy.json"),
                 ("pendubot", "robust", "pendubot/mcpilco/policy.json"),
                 ("pendubot", "hw", "pendubot/mcpilco_hw/policy.json"), ("acrobot", "hw", "acrobot/mcpilco_hw/policy.json")]


def recipe_matches_record(robot: str, name: str, recorded: dict) -> None:
    """The recipe reproduces the record's configuration key for key (the particle distribution, the initial policy
    and the balance head come from the command)."""
    ours = json.loads(json.dumps(recipe(name, robot).to_dict()))
    if "hold_mode" not in recorded["opt"]:  # the records of the time kept it beside opt
        ours["opt"].pop("hold_mode")
    if "prior_substeps" in recorded:  # the v3 loop recorded the RK4 prior's steps beside the model
        assert recorded.pop("prior_substeps") == ours["model"]["prior_substeps"]
    if "prior_substeps" in recorded["model"]:  # the one loop records them in the model
        assert recorded["model"].pop("prior_substeps") == ours["model"]["prior_substeps"]
    ours["model"].pop("prior_substeps")
    for key in ("randomise", "init_policy", "balance_head", "hold_mode"):
        recorded.pop(key, None)
        ours.pop(key, None)
    assert {k: ours.get(k) for k in recorded} == recorded


@pytest.mark.parametrize(("robot", "name", "record"), RECORDED_RUNS)
def test_the_recipes_give_the_configuration_the_shipped_policies_were_trained_with(robot, name, record):
    """The settings live in controllers/mcpilco/learning/recipes.yml; each shipped run's json records the
    configuration it was trained with (before the recipes, by the three loops' own settings files), which the
    recipe must reproduce."""
    from controllers.mcpilco.learning.records import PROJECT_ROOT

    recipe_matches_record(robot, name, json.loads((PROJECT_ROOT / "trained_policies" / record).read_text())["config"])
