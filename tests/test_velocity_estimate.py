"""Velocities from the measured positions (controllers/velocity_estimate.py) and the MC-PILCO deployment option
``velocity_from_positions`` that uses it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.base import BatchController
from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.delay import DelayCompensation
from controllers.registry import controller_config
from controllers.velocity_estimate import VelocityFromPositions
from simulator.disturbances import Disturbances, MeasurementNoise
from simulator.errors import HarnessError
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


class Recorder(BatchController):
    """Zero torque; keeps every state it is given."""

    supports_active = True

    def reset_batch(self, n):
        self.seen = []

    def get_control_batch(self, t, X, active=None):
        self.seen.append(np.array(X))
        return np.zeros((len(X), 2))


def quadratic(t, n=3):
    """Positions a t^2 + b t + c per row and joint, their velocities, and measured velocities off by noise."""
    a = np.array([[0.7, -1.3], [2.0, 0.4], [-0.5, 3.0]])[:n]
    b = np.array([[0.1, 0.2], [-1.0, 0.5], [0.0, -2.0]])[:n]
    q = a * t**2 + b * t + 0.3
    v = 2.0 * a * t + b
    noisy = v + np.sin(1000.0 * t + np.arange(2 * n).reshape(n, 2))  # any measured velocities
    return np.hstack([q, noisy]), v


def run(wrapper, times, active=None):
    wrapper.reset_batch(3)
    for k, t in enumerate(times):
        X, _ = quadratic(t)
        wrapper.get_control_batch(t, X, **({} if active is None else {"active": active[k]}))
    return wrapper.inner.seen


def test_three_point_quotient_is_exact_on_quadratics_after_two_calls():
    h = 0.002
    times = [h * k for k in range(6)]
    seen = run(VelocityFromPositions(Recorder(), 0.0), times)
    X0, _ = quadratic(times[0])
    np.testing.assert_array_equal(seen[0], X0)  # the first call: as measured
    q0, q1 = quadratic(times[0])[0][:, :2], quadratic(times[1])[0][:, :2]
    np.testing.assert_allclose(seen[1][:, 2:], (q1 - q0) / h, rtol=1e-12)  # the second: two points
    for k in range(2, 6):
        _, v = quadratic(times[k])
        np.testing.assert_allclose(seen[k][:, 2:], v, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(seen[k][:, :2], quadratic(times[k])[0][:, :2])  # positions untouched


def test_blend_weights_the_measured_velocity():
    h = 0.002
    times = [h * k for k in range(4)]
    seen = run(VelocityFromPositions(Recorder(), 0.25), times)
    X, v = quadratic(times[3])
    np.testing.assert_allclose(seen[3][:, 2:], 0.25 * X[:, 2:] + 0.75 * v, rtol=1e-9, atol=1e-9)
    seen = run(VelocityFromPositions(Recorder(), 1.0), times)
    for k, t in enumerate(times):
        np.testing.assert_array_equal(seen[k], quadratic(t)[0])


def test_a_paused_row_starts_again_from_its_measured_velocity():
    h = 0.002
    times = [h * k for k in range(7)]
    act = [np.ones(3, dtype=bool) for _ in times]
    act[3] = np.array([True, False, True])  # row 1 paused (a v3 reset) at call 3
    seen = run(VelocityFromPositions(Recorder(), 0.0), times, act)
    X4, v4 = quadratic(times[4])
    np.testing.assert_array_equal(seen[4][1], X4[1])  # call 4: as measured
    q4, q5 = X4[1, :2], quadratic(times[5])[0][1, :2]
    np.testing.assert_allclose(seen[5][1, 2:], (q5 - q4) / h, rtol=1e-12)  # call 5: two points
    np.testing.assert_allclose(seen[6][1, 2:], quadratic(times[6])[1][1], rtol=1e-9, atol=1e-9)  # three
    np.testing.assert_allclose(seen[4][0, 2:], v4[0], rtol=1e-9, atol=1e-9)  # the other rows went on


def test_bad_arguments():
    with pytest.raises(ValueError, match="blend"):
        VelocityFromPositions(Recorder(), 1.5)
    w = VelocityFromPositions(Recorder(), 0.0)
    w.reset_batch(2)
    with pytest.raises(ValueError, match="reset_batch"):
        w.get_control_batch(0.0, np.zeros((3, 4)))
    params = load_stage("v2").robot_parameters("acrobot")
    with pytest.raises(HarnessError, match="velocity_from_positions must be in"):
        deploy.build("acrobot", params, {**controller_config("mcpilco", "acrobot"), "velocity_from_positions": -0.1})


def test_in_the_simulator_the_controller_sees_no_velocity_noise():
    """Velocity noise of 0.5 rad/s on the measurement: the velocities the wrapped controller sees are the true
    ones to the quotient's truncation error (the simulator's positions are exact)."""
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    config = dataclasses.replace(SimConfig.from_stage(stage), t_final=1.0, x0=(1.2, -0.8, 0.0, 0.0))  # it swings
    inner = Recorder()
    res = simulate_batch(VelocityFromPositions(inner, 0.0), [params], [Disturbances(
        measurement_noise=MeasurementNoise(0.5, "vel"))], [np.random.default_rng(3)], config=config)
    seen = np.array([s[0] for s in inner.seen])  # (steps, 4)
    true = res.X[0, : len(seen)]
    assert np.abs(true[:, 2:]).max() > 3.0
    assert np.abs(seen[2:, 2:] - true[2:, 2:]).max() < 1e-3 * np.abs(true[:, 2:]).max()
    # without the wrapper the controller sees the noise
    inner2 = Recorder()
    simulate_batch(inner2, [params], [Disturbances(measurement_noise=MeasurementNoise(0.5, "vel"))],
                   [np.random.default_rng(3)], config=config)
    raw = np.array([s[0] for s in inner2.seen])
    assert np.std(raw[2:, 2:] - true[2:, 2:]) > 0.3


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_deployment_with_blend_one_is_the_deployment_without_it(robot):
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    cfg = controller_config("mcpilco", robot)
    dist = [Disturbances(), Disturbances(measurement_noise=MeasurementNoise(0.2, "vel"))]
    out = []
    for blend in (None, 1.0):
        ctrl = deploy.build(robot, params, {**cfg, "velocity_from_positions": blend})
        wrapped = ctrl.inner if isinstance(ctrl, DelayCompensation) else ctrl  # the acrobot's delay compensation
        assert isinstance(wrapped, VelocityFromPositions) == (blend is not None)
        res = simulate_batch(ctrl, [params] * 2, dist, [None, np.random.default_rng(1)],
                             config=dataclasses.replace(SimConfig.from_stage(stage), t_final=3.0))
        out.append(res)
    assert out[0].X.tobytes() == out[1].X.tobytes() and out[0].U_con.tobytes() == out[1].U_con.tobytes()


def test_a_gap_in_the_calls_starts_every_row_again():
    """A per-run loop that pauses the controller (a v3 reset without ``active``) calls it after a gap: the first
    call after it passes the measured velocities, the next uses two points, then three (as a paused row does)."""
    h = 0.002
    times = [0.0, h, 2 * h, 2 * h + 0.2, 3 * h + 0.2, 4 * h + 0.2]
    seen = run(VelocityFromPositions(Recorder(), 0.0), times)
    np.testing.assert_allclose(seen[2][:, 2:], quadratic(times[2])[1], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(seen[3], quadratic(times[3])[0])
    q3, q4 = quadratic(times[3])[0][:, :2], quadratic(times[4])[0][:, :2]
    np.testing.assert_allclose(seen[4][:, 2:], (q4 - q3) / h, rtol=1e-9)
    np.testing.assert_allclose(seen[5][:, 2:], quadratic(times[5])[1], rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("blend", [0.0, 0.3])
def test_the_unmasked_fast_path_gives_the_bits_of_the_general_path(blend):
    h = 0.002
    times = [h * k for k in range(8)]
    fast = run(VelocityFromPositions(Recorder(), blend), times)
    general = run(VelocityFromPositions(Recorder(), blend), times, [np.ones(3, dtype=bool)] * len(times))
    assert all(a.tobytes() == b.tobytes() for a, b in zip(fast, general))
