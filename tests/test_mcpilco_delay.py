"""The measurement delay's identification and compensation (controllers/mcpilco/deployment/delay.py, deploy.yml
``delay_compensation``): the delay read off the onset of the motion, the prediction against the true state, that
runs without a delay get the deployment's torques bit for bit, the row memory (paused rows, gaps in the calls)
and the input checks. The fused deployment against the composed one with it: tests/test_mcpilco_fused.py."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.delay import DelayCompensation
from controllers.registry import controller_config
from scoring.robustness import noise_rngs, run_definitions
from simulator.common import HarnessError
from simulator.controller import BatchController
from simulator.disturbances import Delay, Disturbances, MeasurementNoise
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage

STEPS = [0, 1, 2, 5, 13, 20]


def _deployment(robot: str, **changes):
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    return stage, params, {**controller_config("mcpilco", robot), **changes}


class Spy(BatchController):
    """A batch controller that records the states it is fed and answers with ``inner``'s torques."""

    supports_active = True

    def __init__(self, inner):
        self.inner, self.seen = inner, []

    def reset_batch(self, n):
        self.inner.reset_batch(n)
        self.seen = []

    def get_control_batch(self, t, X, active=None):
        self.seen.append(np.array(X))
        return self.inner.get_control_batch(t, X) if active is None else self.inner.get_control_batch(t, X, active=active)


@pytest.mark.parametrize("robot", ["acrobot", "pendubot"])
def test_delay_is_identified_and_the_prediction_is_the_true_state(robot):
    """Delays of 0-20 steps (the benchmark's sweep, mode posvel): each run's delay is read off exactly, and from the
    identification on (call k + 2: the first torque at call 0 moves the plant, seen k steps later) the controller
    inside is fed the plant's true state (to rounding: h is the difference of accumulated times)."""
    stage, params, cfg = _deployment(robot, delay_compensation=None)
    spy = Spy(deploy.build(robot, params, cfg))
    ctrl = DelayCompensation(spy, params, 25)
    dists = [Disturbances(delay=Delay(k * stage.dt + 1e-9, "posvel")) for k in STEPS]
    res = simulate_batch(ctrl, [params] * len(STEPS), dists, [None] * len(STEPS), config=SimConfig.from_stage(stage))
    assert ctrl.delays.tolist() == STEPS
    seen = np.array(spy.seen)  # (calls, runs, 4)
    for r, k in enumerate(STEPS):
        start = k + 2 if k else 0
        err = np.abs(seen[start:, r] - res.X[r, start:len(seen)]).max()
        assert err < 1e-11, (k, err)
        if k:  # before it, the stale measurement (the start state)
            assert np.array_equal(seen[1, r], res.X[r, 0]) and not np.array_equal(seen[1, r], res.X[r, 1])


def test_delay_longer_than_the_bound_or_hidden_by_noise_is_not_compensated():
    """A delay beyond ``max_steps`` and noisy positions give k = 0 (measurement passed on); velocity noise alone
    (the benchmark's mode vel) leaves the positions, and the identification, as they are."""
    stage, params, cfg = _deployment("acrobot", delay_compensation=None)
    dists = [Disturbances(delay=Delay(8 * stage.dt + 1e-9, "posvel")),
             Disturbances(delay=Delay(4 * stage.dt + 1e-9, "posvel"),
                          measurement_noise=MeasurementNoise(0.01, "posvel")),
             Disturbances(delay=Delay(4 * stage.dt + 1e-9, "posvel"), measurement_noise=MeasurementNoise(0.1, "vel"))]
    ctrl = DelayCompensation(deploy.build("acrobot", params, cfg), params, 5)
    rngs = [None, np.random.default_rng(1), np.random.default_rng(2)]
    simulate_batch(ctrl, [params] * 3, dists, rngs, config=dataclasses.replace(SimConfig.from_stage(stage), t_final=0.2))
    assert ctrl.delays.tolist() == [0, 0, 4]


def test_runs_without_a_delay_get_the_deployments_torques_bit_for_bit():
    """Every kind of v2 robustness run but the delay sweep (and its k = 0 run), compensation on and off: the same
    commanded torques and trajectories bit for bit; the delay sweep's delayed runs change."""
    stage, params, cfg = _deployment("acrobot")
    assert cfg["delay_compensation"] is not None  # the shipped acrobot deployment uses it
    runs = run_definitions(stage, params, 0)
    plain = [r for r in runs if r.criterion != "delay"][::12] + [r for r in runs if r.criterion == "delay"][:1]
    delayed = [r for r in runs if r.criterion == "delay"][5:8]
    out = []
    for dc in (cfg["delay_compensation"], None):
        ctrl = deploy.build("acrobot", params, {**cfg, "delay_compensation": dc})
        sel = plain + delayed
        out.append(simulate_batch(ctrl, [r.params for r in sel], [r.disturbances for r in sel], noise_rngs(sel, 0),
                                  config=SimConfig.from_stage(stage)))
    on, off = out
    n = len(plain)
    assert {r.criterion for r in plain} == {"model", "measurement_noise", "u_noise", "u_responsiveness", "delay",
                                            "perturbation"}
    assert np.array_equal(on.U_con[:n], off.U_con[:n]) and np.array_equal(on.X[:n], off.X[:n])
    assert not np.array_equal(on.U_con[n:], off.U_con[n:])


class Echo(BatchController):
    """Returns a fixed torque and records its inputs (for the row-memory tests)."""

    supports_active = True

    def __init__(self, u):
        self.u, self.seen = np.asarray(u, dtype=float), []

    def reset_batch(self, n):
        self.seen = []

    def get_control_batch(self, t, X, active=None):
        self.seen.append(np.array(X))
        return np.tile(self.u, (len(X), 1))


def _stale(n_calls: int, k: int, x0: np.ndarray, moved: np.ndarray) -> list[np.ndarray]:
    """Measurements of a plant that moves (to ``moved``) after the first torque, seen k calls late."""
    return [x0 if i <= k else moved for i in range(n_calls)]


def test_paused_rows_and_gaps_restart_the_torque_history():
    stage = load_stage("v2")
    params = stage.robot_parameters("acrobot")
    echo = Echo([0.0, 0.5])
    ctrl = DelayCompensation(echo, params, 10)
    ctrl.reset_batch(2)
    x0, moved = np.zeros(4), np.array([1e-5, -2e-5, 0.01, -0.02])
    h = stage.dt
    for i, x in enumerate(_stale(6, 3, x0, moved)):
        ctrl.get_control_batch(i * h, np.stack([x, x]))
    assert ctrl.delays.tolist() == [3, 3]
    assert not np.array_equal(echo.seen[-1][0], moved)  # predicted over 3 steps
    # row 1 paused for a call: its history restarts, its next calls pass the measurement on until 3 new torques
    ctrl.get_control_batch(6 * h, np.stack([moved, moved]), active=np.array([True, False]))
    for i in range(7, 11):
        ctrl.get_control_batch(i * h, np.stack([moved, moved]))
        assert np.array_equal(echo.seen[-1][1], moved) == (i < 10)
    assert not np.array_equal(echo.seen[-1][0], moved)
    # a gap in the calls (a caller that paused the controller): every row restarts
    ctrl.get_control_batch(20 * h, np.stack([moved, moved]))
    assert np.array_equal(echo.seen[-1], np.stack([moved, moved]))


def test_no_motion_within_the_bound_means_no_delay():
    stage = load_stage("v2")
    params = stage.robot_parameters("acrobot")
    ctrl = DelayCompensation(Echo([0.0, 0.5]), params, 4)
    ctrl.reset_batch(1)
    for i in range(7):
        ctrl.get_control_batch(i * stage.dt, np.zeros((1, 4)))
    assert ctrl.delays.tolist() == [0]
    still = DelayCompensation(Echo([0.0, 0.0]), params, 4)  # no torque at all: nothing to identify yet
    still.reset_batch(1)
    for i in range(20):
        still.get_control_batch(i * stage.dt, np.zeros((1, 4)))
    assert still.delays.tolist() == [-1]


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, 10_000])
def test_bad_bound_is_a_one_line_error(bad):
    _stage, params, cfg = _deployment("acrobot")
    with pytest.raises(HarnessError, match="delay_compensation"):
        deploy.build("acrobot", params, {**cfg, "delay_compensation": bad})


def test_cli_bad_bound_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "scoring.run", "--controller", "mcpilco", "--robot", "acrobot",
                        "--set", "delay_compensation=0", "--criteria", "performance", "--no-plots", "--out",
                        str(tmp_path)], check=False, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "delay_compensation" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    from controllers.mcpilco.learning import validate

    assert validate.main(["--robot", "acrobot", "--delay-compensations", "0"]) == 2
