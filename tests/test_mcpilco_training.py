"""MC-PILCO policy optimisation and learning loop, at smoke-test size (seconds)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from controllers.mcpilco.loop import LoopConfig, learn
from controllers.mcpilco.model import ModelConfig, SpeedIntegrationModel
from controllers.mcpilco.particles import (
    OptConfig,
    PlateauMonitor,
    optimise_policy,
    rollout_cost,
    saturated_cost,
)
from controllers.mcpilco.policy import TorchPolicy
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
    model = SpeedIntegrationModel(params, ModelConfig())
    gen = torch.Generator().manual_seed(0)
    policy = TorchPolicy.random(30, 1.5, gen)
    cfg = OptConfig(n_particles=16, horizon=40, lr=0.05, max_steps=25, p_drop=0.0, min_step=1000)

    def cost() -> float:
        with torch.no_grad():
            J, _ = rollout_cost(model, policy, torch.zeros(4), cfg, torch.Generator().manual_seed(7), 0.0)
        return float(J)

    before = cost()
    trace = optimise_policy(model, policy, np.zeros(4), cfg, gen)
    assert len(trace["J"]) == 25 and all(np.isfinite(trace["J"]))
    assert cost() < before - 0.5


def test_smoke_learning_loop_is_deterministic_and_improves():
    cfg = LoopConfig(
        robot="acrobot",
        explore_seconds=1.0,
        trial_seconds=0.6,
        n_trials=2,
        steps=(12,),
        n_starts=2,
        start_steps=4,
        model=ModelConfig(n_inducing=20, hyper_steps=30),
        opt=OptConfig(n_particles=12, horizon=30, lr=0.05, min_step=1000),
    )
    a = learn(cfg, seed=4, log=lambda m: None)
    b = learn(dataclasses.replace(cfg), seed=4, log=lambda m: None)
    for k in a["arrays"]:
        np.testing.assert_array_equal(a["arrays"][k], b["arrays"][k])
    assert a["interaction_seconds"] == 1.0 + 2 * 0.6
    hist = a["history"]
    assert len(hist) == 2 and hist[-1]["model"]["n"] == (1.0 + 0.6) / 0.02
    assert all(h["J_last_mean10"] < h["J_first"] for h in hist)


@pytest.mark.parametrize("variant", ["report", "robust"])
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_train_yml_gives_the_configuration_the_shipped_policies_were_trained_with(variant, robot):
    """The settings live in controllers/mcpilco/train.yml; each shipped policy's json records the configuration it
    was trained with (before the move to the YAML), which the YAML must reproduce."""
    import json

    from controllers.mcpilco.train import ROOT_POLICIES, settings

    recorded = json.loads((ROOT_POLICIES / robot / variant / "policy.json").read_text())["config"]
    ours = settings(variant, robot).to_dict()
    for key in ("randomise", "init_policy"):  # given on the command line / by robust.yml, not by train.yml
        recorded.pop(key, None)
        ours.pop(key, None)
    ours = json.loads(json.dumps(ours))
    assert {k: ours.get(k) for k in recorded} == recorded
    # the report policies were trained before these robust-variant fields existed; the YAML leaves them at default
    defaults = LoopConfig().to_dict()
    assert all(ours[k] == defaults[k] for k in set(ours) - set(recorded)), set(ours) - set(recorded)
