"""The trained MC-PILCO policies shipped in trained_policies/ (skipped with a message where they are absent)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.mcpilco.deploy import POLICY_DIR, PolicyController
from controllers.mcpilco.io import load_policy
from controllers.mcpilco.policy import NumpyPolicy
from controllers.registry import make_controller
from simulator import plant
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage


def _load(robot: str):
    path = POLICY_DIR / robot / "policy.npz"
    if not path.is_file():
        pytest.skip(f"no trained policy at {path} (python -m controllers.mcpilco.train --robot {robot})")
    return load_policy(path)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_trained_policy_metadata_and_budget(robot):
    arrays, meta = _load(robot)
    assert arrays["centers"].shape == (200, 6)
    assert meta["u_max"] == 1.5 and meta["robot"] == robot
    assert meta["training_command"].startswith(f"python -m controllers.mcpilco.train --robot {robot}")
    assert meta["interaction_s"] <= 60.0
    assert meta["wall_time_s"] > 0 and isinstance(meta["seed"], int) and meta["commit"]


@pytest.mark.parametrize("robot, t_max", [("pendubot", 1.5), ("acrobot", 1.5)])
def test_trained_policy_swings_up_fast(robot, t_max):
    arrays, meta = _load(robot)
    params = load_stage("v2").robot_parameters(robot)
    ctrl = PolicyController(NumpyPolicy.from_arrays(arrays, meta["u_max"]), active=meta["active_joint"])
    tr = simulate(ctrl, params, config=SimConfig(t_final=t_max))
    h = plant.end_effector_height(tr.X, params)
    assert h.max() > 0.45  # above 0.9 (l1 + l2) within t_max seconds, policy alone
    assert np.abs(tr.U).max() <= 1.5


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_deployed_mcpilco_ends_upright(robot):
    _load(robot)
    params = load_stage("v2").robot_parameters(robot)
    tr = simulate(make_controller("mcpilco", robot), params, config=SimConfig(t_final=4.0))
    y = tr.X[-1]
    assert abs(np.mod(y[0], 2 * np.pi) - np.pi) < 0.05 and abs(np.mod(y[1] + np.pi, 2 * np.pi) - np.pi) < 0.05
    assert np.abs(y[2:]).max() < 0.1
