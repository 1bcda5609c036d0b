"""iLQR MPC (+ LQR): reference resampling, weights, batch == single bitwise, phases, nominal swing-ups, speed.

The two nominal 10 s swing-ups take ~1 s each; the per-call times are printed (run with -s), not asserted.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from controllers.ilqr.mpc import ILQRMPC, resample_reference
from controllers.ilqr.trajectory_data import load_trajectory
from controllers.registry import controller_config, make_controller
from simulator import plant
from simulator.disturbances import NOMINAL, Disturbances, MeasurementNoise, TorqueNoise
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage

STAGE = load_stage("v2")
GOAL = np.array([np.pi, 0.0, 0.0, 0.0])
SHORT = dataclasses.replace(SimConfig.from_stage(STAGE), t_final=0.3)


def mpc_for(robot):
    return ILQRMPC.for_robot(robot, STAGE.robot_parameters(robot), controller_config("ilqr_mpc", robot))


def test_reference_is_every_other_knot():
    tab = load_trajectory("acrobot")
    x_ref, u_ref = resample_reference(tab, 1, 0.002)
    assert x_ref.shape == (3000, 4) and u_ref.shape == (3000,)
    np.testing.assert_array_equal(x_ref[7], tab["X"][14])
    np.testing.assert_array_equal(u_ref[7], tab["U"][14, 1])
    with pytest.raises(ValueError):
        resample_reference(tab, 1, 0.0015)


def test_weights_as_written_divided_by_horizon():
    m = mpc_for("pendubot")
    np.testing.assert_allclose(m.w_track, [0.1 / 99, 0.1 / 99, 0.01 / 99, 0.1 / 99, 0.1 / 99, 100, 10, 10, 1])
    np.testing.assert_allclose(m.w_final, [0.1 / 99, 0.1 / 99, 0.01 / 99, 0.01 / 99, 0.1 / 99, 10, 10, 1, 1])
    assert m.c[-1] == 6.0 and m.N == 100 and m.max_iter == 10 and m.max_iter_final == 1


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_batch_equals_single_bitwise(robot):
    p = STAGE.robot_parameters(robot)
    ctrl = make_controller("ilqr_mpc", robot)
    dist = [
        NOMINAL,
        Disturbances(measurement_noise=MeasurementNoise(0.3)),
        Disturbances(torque_noise=TorqueNoise(0.5)),
    ]
    rngs = [np.random.default_rng(i) for i in range(3)]
    params = [p, p.replace(m2=0.8 * p.m2), p]
    batch = simulate_batch(ctrl, params, dist, rngs, config=SHORT)
    for i in range(3):
        one = simulate_batch(ctrl, [params[i]], [dist[i]], [np.random.default_rng(i)], config=SHORT)
        np.testing.assert_array_equal(one.X[0], batch.X[i])
        np.testing.assert_array_equal(one.U_con[0], batch.U_con[i])
    assert np.abs(batch.U_con).max() <= 6.0
    assert np.abs(batch.X[1] - batch.X[0]).max() > 1e-3  # the disturbances matter


def test_inactive_rows_are_not_computed():
    m = mpc_for("pendubot")
    m.reset_batch(3)
    X = np.zeros((3, 4))
    u = m.get_control_batch(0.0, X, active=np.array([True, False, True]))
    np.testing.assert_array_equal(m.counters, [1, 0, 1])
    assert u[1].tolist() == [0.0, 0.0] and u[0, 1] == 0.0 and u[0, 0] != 0.0
    np.testing.assert_array_equal(u[0], u[2])
    m.reset_batch(2)
    np.testing.assert_array_equal(m.counters, [0, 0])


def test_final_phase_holds_goal():
    m = mpc_for("acrobot")
    m.reset_batch(1)
    m.counters[:] = len(m.x_ref)  # beyond the reference: final phase
    m.Uw[:] = 0.0
    np.testing.assert_array_equal(m.get_control(0.0, GOAL), [0.0, 0.0])
    u = m.get_control(0.0, GOAL + np.array([0.05, 0.0, 0.0, 0.0]))
    assert u[1] != 0.0 and abs(u[1]) <= 6.0


def test_final_phase_iteration_cap():
    """max_iter_final caps the iterations after the reference (mpc.yml: 1); the tracking phase keeps max_iter."""
    cfg = controller_config("ilqr_mpc", "acrobot")
    assert cfg["max_iter"] == 10 and cfg["max_iter_final"] == 1
    m = mpc_for("acrobot")
    x = GOAL + np.array([0.3, -0.2, 1.0, 0.5])
    m.reset_batch(1)
    m.counters[:] = len(m.x_ref)  # final phase
    for _ in range(5):
        m.get_control(0.0, x)
    assert 1 <= m.iterations[0] <= 5
    m.reset_batch(1)
    m.get_control(0.0, np.array([0.2, 0.1, 0.0, 0.0]))  # tracking phase, far from the reference: more than 1
    assert m.iterations[0] > 1
    same = ILQRMPC.for_robot("acrobot", STAGE.robot_parameters("acrobot"), dict(cfg, max_iter_final=None))
    assert same.max_iter_final == same.max_iter == 10


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_nominal_swingup_and_call_time(robot):
    p = STAGE.robot_parameters(robot)
    ctrl = make_controller("ilqr_mpc", robot)
    simulate(ctrl, p, config=SHORT)  # compile / load the numba cache
    mpc = ctrl.first
    calls = {"n": 0, "s": 0.0}
    inner = mpc.get_control_batch

    def timed(t, X, active=None):
        t0 = time.perf_counter()
        out = inner(t, X, active)
        if active is None or active.any():
            calls["n"] += 1
            calls["s"] += time.perf_counter() - t0
        return out

    mpc.get_control_batch = timed
    traj = simulate(ctrl, p)
    xf = traj.X[-1]
    assert abs(np.mod(xf[0], 2 * np.pi) - np.pi) < 0.35
    assert abs(np.mod(xf[1] + np.pi, 2 * np.pi) - np.pi) < 0.35
    assert np.all(np.abs(xf[2:]) < 1.0)
    switch = float(ctrl.switch_times[0])
    assert 0.5 < switch < 5.0
    up = plant.end_effector_height(traj.X[:-1], p) > 0.45
    t_up = traj.T[len(up) - np.argmin(up[::-1])]
    print(
        f"\n{robot} iLQR MPC + LQR: switch {switch:.3f} s, up from {t_up:.3f} s, {calls['n']} MPC calls, "
        f"mean {1e3 * calls['s'] / calls['n']:.3f} ms/call, "
        f"{mpc.iterations[0] / mpc.counters[0]:.2f} iterations/call"
    )


def test_noisy_batch_call_time():
    """Per-run cost of a batched step under measurement noise (printed): the robustness benchmark's hard
    case."""
    p = STAGE.robot_parameters("pendubot")
    ctrl = mpc_for("pendubot")
    n = 8
    dist = [Disturbances(measurement_noise=MeasurementNoise(0.05 * (i + 1))) for i in range(n)]
    cfg = dataclasses.replace(SHORT, t_final=0.5)
    t0 = time.perf_counter()
    res = simulate_batch(ctrl, p, dist, [np.random.default_rng(i) for i in range(n)], config=cfg)
    dt = time.perf_counter() - t0
    steps = res.U.shape[1]
    print(
        f"\nnoisy batch of {n}: {1e3 * dt / (n * steps):.3f} ms per run-step, "
        f"{ctrl.iterations.sum() / ctrl.counters.sum():.2f} iterations/call"
    )
    assert np.all(ctrl.counters == steps)
