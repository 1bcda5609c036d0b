"""The MC-PILCO deployment's fused step (controllers/mcpilco/deployment/fused.py) against the same controller composed of its
general parts (deploy.build_composed: RateLimited(SwitchingController(PolicyController, LQR))): the same torques and
trajectories bit for bit on disturbed v2 runs of every shipped variant and of options the shipped ones do not
combine, on v3 episodes (resets pause rows) and on the hw stage; and the compiled energy brake against its array
form."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.brake import EnergyBrake
from controllers.mcpilco.deployment.fused import FusedDeployment
from controllers.registry import controller_config
from scoring.robustness import noise_rngs, run_definitions
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


def _config(name: str, robot: str, **changes) -> dict:
    return {**controller_config(name, robot), **changes}


def _sample(robot: str, every: int = 20):
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = run_definitions(stage, params, 0)
    runs = runs[::every] + runs[-8:]  # every sweep, the torque pulses' last profiles too
    return stage, params, runs


def _both(robot: str, cfg: dict, runs, stage, params):
    out = []
    for build in (deploy.build, deploy.build_composed):
        ctrl = build(robot, params, cfg)
        out.append(simulate_batch(ctrl, [r.params for r in runs], [r.disturbances for r in runs], noise_rngs(runs, 0),
                                  config=SimConfig.from_stage(stage)))
    return out


CASES = [
    ("pendubot", "mcpilco", {}),  # ramp hold, limit on the policy + 10 LQR steps, back, recovery + brake, head, lead
    ("acrobot", "mcpilco", {}),  # zoh, limit on the policy + 5 LQR steps, back by distance, recovery + brake, lead,
    # the delay's compensation
    ("pendubot", "mcpilco", {"delay_compensation": 25}),  # the delay's compensation around the ramp hold
    ("pendubot", "mcpilco", {"lqr_lead": None}),  # without the LQR's lead
    ("pendubot", "mcpilco", {"use_lqr": False}),  # the policy alone behind the rate limit
    ("acrobot", "mcpilco", {"rate_limit_lqr_steps": None, "switch_back_rho_factor": 3.0}),  # both backs, limit always
    ("acrobot", "mcpilco", {"velocity_from_positions": None}),  # the measured velocities
    ("pendubot", "mcpilco_report", {}),
    ("acrobot", "mcpilco_global", {}),  # energy brake on the first policy, switch back by region
]


@pytest.mark.parametrize(("robot", "name", "changes"), CASES)
def test_fused_step_equals_the_composed_controller_on_disturbed_v2_runs(robot, name, changes):
    stage, params, runs = _sample(robot)
    fused, composed = _both(robot, _config(name, robot, **changes), runs, stage, params)
    built = deploy.build(robot, params, _config(name, robot, **changes))
    while not isinstance(built, FusedDeployment) and hasattr(built, "inner"):
        built = built.inner  # inside the wrappers (delay compensation, velocity estimate)
    assert isinstance(built, FusedDeployment)
    assert fused.X.tobytes() == composed.X.tobytes()
    assert fused.U_con.tobytes() == composed.U_con.tobytes()
    assert fused.failure == composed.failure == [None] * len(runs)
    # the sample exercises what it is meant to: runs on and off the LQR, and differing trajectories
    assert len({row.tobytes() for row in fused.X[:, -1]}) > len(runs) // 2


def test_fused_attributes_follow_the_composed_ones():
    _stage, params, runs = _sample("pendubot", every=60)
    cfg = _config("mcpilco", "pendubot")
    fused, composed = deploy.build("pendubot", params, cfg), deploy.build_composed("pendubot", params, cfg)
    X = np.array([r.params.l1 for r in runs])[:, None] * 0.0 + np.array([[np.pi, 0.0, 0.0, 0.0]])
    X[::2] = [0.1, 0.2, 0.0, 0.0]
    for ctrl in (fused, composed):
        ctrl.reset_batch(len(X))
        for k in range(25):
            ctrl.get_control_batch(0.002 * k, X + 0.001 * k)
    assert np.array_equal(fused.active_second, composed.active_second)
    assert np.array_equal(fused.switch_times, composed.switch_times, equal_nan=True)
    assert np.array_equal(fused.last, composed.last) and np.array_equal(fused.on_second, composed.on_second)
    assert fused.rho == composed.rho and fused.mode == cfg["hold_mode"] and fused.policy_meta == composed.policy_meta
    with pytest.raises(ValueError, match="reset_batch"):
        fused.get_control_batch(0.0, X[:3])


@pytest.mark.parametrize(("robot", "name"), [("pendubot", "mcpilco_global"), ("acrobot", "mcpilco")])
def test_fused_step_equals_the_composed_controller_on_v3_episodes_with_resets(robot, name):
    """v3 resets pause rows (the acrobot's mcpilco: with the LQR's lead, whose memory restarts there, and the
    delay's compensation, whose torque history does)."""
    from scoring.v3 import simulate_v3

    stage = load_stage("v3")
    params = stage.controller_parameters(robot)
    cfg = _config(name, robot)
    runs = [simulate_v3(build(robot, params, cfg), robot, stage, seeds=(5,), repetitions=2)
            for build in (deploy.build, deploy.build_composed)]
    a, b = (r.result for r in runs)
    assert a.X.tobytes() == b.X.tobytes() and a.U.tobytes() == b.U.tobytes()
    assert runs[0].intervals == runs[1].intervals and len(runs[0].intervals[0]) >= 10


def test_fused_step_equals_the_composed_controller_on_the_hw_stage():
    from scoring.hw import simulate_hw

    stage = load_stage("hw")
    params = stage.controller_parameters("acrobot")
    cfg = controller_config("mcpilco_hw", "acrobot")
    runs = [simulate_hw(build("acrobot", params, cfg), "acrobot", stage, seed=3, n_experiments=4)
            for build in (deploy.build, deploy.build_composed)]
    assert runs[0].result.X.tobytes() == runs[1].result.X.tobytes()


def test_compiled_energy_brake_equals_its_array_form():
    params = load_stage("v2").robot_parameters("pendubot")
    rng = np.random.default_rng(4)
    X = rng.normal(0, 1, (4000, 4)) * [3.0, 3.0, 8.0, 8.0]
    X[:50, 2] = 0.0  # sign(0) and sign(-0)
    X[50:100, 2] = -0.0
    X[100:200] = [np.pi, 0.0, 0.0, 0.0] + rng.normal(0, 1e-3, (100, 4))  # at the margin
    for margin in (0.0, 0.1, 5.0):
        brake = EnergyBrake(lambda S: np.tanh(S[:, 0]), params, 0, margin, 6.0)
        got, want = brake(X), brake.call_numpy(X)
        assert got.tobytes() == want.tobytes()
        assert 0 < np.sum(np.abs(got) == 6.0) < len(X)


def test_energy_brake_leaves_the_balance_heads_catch_alone():
    """brake_head_gate: where the braked policy's balance head has its gate above the level, the policy's torque
    passes the brake unchanged (an arrival at the top with some speed is over the margin); elsewhere the brake acts
    as without the option; the compiled path equals the array form; a policy without a head is braked as before."""
    from controllers.mcpilco.policy.sum_of_gaussians import NumpyPolicy, head_error_numpy

    params = load_stage("v2").robot_parameters("pendubot")
    rng = np.random.default_rng(5)
    arrays = {"log_lengthscales": np.zeros(6), "centers": rng.normal(0, 1, (20, 6)),
              "linear_weights": rng.normal(0, 1, 20), "balance_gain": np.array([20.0, 21.0, 4.8, 3.6]),
              "balance_log_width": np.log([0.5, 0.5, 3.0, 3.0])}
    policy = NumpyPolicy.from_arrays(arrays, 1.5)
    X = np.concatenate([[np.pi, 0.0, 0.0, 0.0] + rng.normal(0, 1, (500, 4)) * [0.1, 0.1, 1.5, 1.5],
                        rng.normal(0, 1, (500, 4)) * [3.0, 3.0, 8.0, 8.0]])
    plain = EnergyBrake(policy, params, 0, 0.1, 1.5)
    gated = EnergyBrake(policy, params, 0, 0.1, 1.5, head_gate=0.5)
    z = head_error_numpy(X) / [0.5, 0.5, 3.0, 3.0]
    open_ = np.exp(-0.5 * (z * z).sum(1)) > 0.5
    free, braked = policy(X), plain(X)
    got = gated(X)
    assert got.tobytes() == gated.call_numpy(X).tobytes()
    assert np.array_equal(got[open_], free[open_]) and np.array_equal(got[~open_], braked[~open_])
    assert (braked[open_] != free[open_]).sum() > 20  # the brake would have overridden the head there
    assert open_.sum() > 100 and (~open_).sum() > 500
    headless = EnergyBrake(lambda S: np.tanh(S[:, 0]), params, 0, 0.1, 1.5, head_gate=0.5)
    assert headless(X).tobytes() == EnergyBrake(lambda S: np.tanh(S[:, 0]), params, 0, 0.1, 1.5)(X).tobytes()
