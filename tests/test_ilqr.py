"""iLQR: compiled dynamics vs the plant, exact RK4 derivatives, solver behaviour, the stored swing-ups.

The full 6000-knot pendubot optimisation (~4 s) and two 10 s swing-up simulations (~1 s each) are the slowest
tests here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from controllers.ilqr import dynamics, trajopt
from controllers.ilqr.__main__ import CHECK_EPS, main
from controllers.ilqr.trajectory_data import load_trajectory
from simulator import plant
from simulator.errors import HarnessError
from simulator.integrators import rk4_step
from simulator.parameters import identified_parameters
from simulator.simulate import simulate
from simulator.stage import load_stage

STAGE = load_stage("v2")
GOAL = np.array([np.pi, 0.0, 0.0, 0.0])
FULL = identified_parameters()  # with friction and motor inertia
PLANTS = {
    "pendubot_friction": FULL.replace(tl1=6.0, tl2=0.0),
    "acrobot_friction": FULL.replace(tl1=0.0, tl2=6.0),
    "pendubot": STAGE.robot_parameters("pendubot"),
    "acrobot": STAGE.robot_parameters("acrobot"),
}


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, (n, 2)), rng.uniform(-8, 8, (n, 2))])


def full_torque(u, active):
    out = np.zeros(2)
    out[active] = u
    return out


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_rhs_and_rk4_step_match_plant(name):
    p = PLANTS[name]
    c = dynamics.pack(p)
    a = dynamics.active_joint(p)
    out = np.empty(4)
    for x, u in zip(random_states(40), np.random.default_rng(1).uniform(-5.9, 5.9, 40), strict=True):
        dynamics.rhs(x, u, c, out)
        np.testing.assert_allclose(out, plant.rhs(x, full_torque(u, a), p), rtol=1e-12, atol=1e-12)
        dynamics.rk4_step(x, u, c, 0.002, out)
        want = rk4_step(lambda xx, uu: plant.rhs(xx, uu, p), x, full_torque(u, a), 0.002)
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)


def test_rk4_step_clips_torque():
    p = PLANTS["acrobot_friction"]
    c = dynamics.pack(p, torque_limit=2.5)
    x = np.array([0.3, -0.2, 1.0, 2.0])
    hi, lim = np.empty(4), np.empty(4)
    dynamics.rk4_step(x, 9.0, c, 0.01, hi)
    dynamics.rk4_step(x, 2.5, c, 0.01, lim)
    np.testing.assert_array_equal(hi, lim)
    dynamics.rk4_step(x, -9.0, c, 0.01, hi)
    dynamics.rk4_step(x, -2.5, c, 0.01, lim)
    np.testing.assert_array_equal(hi, lim)


@pytest.mark.parametrize("name", ["pendubot_friction", "acrobot_friction", "acrobot"])
def test_rk4_derivatives_match_finite_differences(name):
    p = PLANTS[name]
    c = dynamics.pack(p)
    dt, eps = 0.01, 1e-6
    Fx, Fu, W, xn = np.empty((4, 4)), np.empty(4), np.empty((14, 4)), np.empty(4)
    a, b = np.empty(4), np.empty(4)
    for x, u in zip(random_states(10, seed=3), np.random.default_rng(4).uniform(-5, 5, 10), strict=True):
        dynamics.rk4_step_derivatives(x, u, c, dt, xn, Fx, Fu, W)
        dynamics.rk4_step(x, u, c, dt, a)
        np.testing.assert_array_equal(xn, a)  # the same step, bit for bit
        num = np.empty((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = eps
            dynamics.rk4_step(x + e, u, c, dt, a)
            dynamics.rk4_step(x - e, u, c, dt, b)
            num[:, j] = (a - b) / (2 * eps)
        dynamics.rk4_step(x, u + eps, c, dt, a)
        dynamics.rk4_step(x, u - eps, c, dt, b)
        np.testing.assert_allclose(Fx, num, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(Fu, (a - b) / (2 * eps), rtol=1e-6, atol=1e-9)
        assert np.abs(Fx - np.eye(4)).max() > 1e-3  # not trivially the identity
    # saturated torque: no effect of u
    dynamics.rk4_step_derivatives(random_states(1)[0], 7.0, c, dt, xn, Fx, Fu, W)
    np.testing.assert_array_equal(Fu, 0.0)


def short_settings(robot, **changes):
    s = trajopt.default_settings(robot)
    s.update(N=1500, dt=0.002, max_iter=400)
    s.update(changes)
    return s


def test_short_trajopt_converges_monotone_within_limits():
    p = STAGE.robot_parameters("pendubot")
    res = trajopt.optimize(p, short_settings("pendubot"))
    print(
        f"\nshort pendubot trajopt (N=1500, dt=2 ms): {res.iterations} iterations, {res.wall_time:.2f} s, "
        f"cost {res.cost:.5f}"
    )
    assert res.status == "converged"
    assert np.all(np.diff(res.history) <= 0.0)
    assert res.history[-1] < 0.02 * res.history[0]
    assert np.abs(res.U).max() <= 5.0
    assert np.all(np.abs(res.X[-1] - GOAL) < CHECK_EPS["pendubot"])
    # the stored states are the rollout of the stored torques
    np.testing.assert_allclose(
        dynamics.rollout(res.X[0], res.U, dynamics.pack(p, 5.0), 0.002), res.X, atol=1e-12
    )
    # first-order optimality along the closed loop u = U + d e_i + K (x - X) (the open-loop cost is too
    # ill-conditioned to difference: the upright hold amplifies torque errors by ~e^(9 t))
    c = dynamics.pack(p, 5.0)
    w = trajopt.weights(res.settings, 1500)

    def cost(i, d):
        e = np.zeros(1499)
        e[i] = d
        return trajopt.closed_loop(np.zeros(4), res.X, res.U, res.K, c, 0.002, k=e, w=w)[0]

    assert cost(0, 0.0) == pytest.approx(res.cost, rel=1e-12)
    for i in (0, 300, 700, 1200):
        grad = (cost(i, 1e-3) - cost(i, -1e-3)) / 2e-3
        curvature = (cost(i, 1e-3) + cost(i, -1e-3) - 2 * res.cost) / 1e-6
        assert abs(grad) < 1e-5 and curvature > 1e-3


def test_torque_limit_is_respected_when_active():
    p = STAGE.robot_parameters("acrobot")
    res = trajopt.optimize(p, short_settings("acrobot", torque_limit=1.2, max_iter=60))
    assert np.abs(res.U).max() <= 1.2
    assert np.isclose(np.abs(res.U).max(), 1.2)  # the limit binds
    assert np.all(np.diff(res.history) <= 0.0)
    assert np.abs(res.U + res.k).max() <= 1.2 + 1e-12  # the box-QP step stays inside the limits


def test_seeded_initial_guess_is_deterministic():
    p = STAGE.robot_parameters("pendubot")
    s = short_settings("pendubot", max_iter=5)
    a, b = trajopt.optimize(p, s), trajopt.optimize(p, s)
    np.testing.assert_array_equal(a.U, b.U)
    c = trajopt.optimize(p, {**s, "seed": 1})
    assert not np.array_equal(a.U, c.U)


def test_wrapped_angle_error():
    assert trajopt._err(3.5, 0.0, 0, True) == pytest.approx(3.5 - 2 * np.pi)
    assert trajopt._err(-3.5, 0.0, 1, True) == pytest.approx(2 * np.pi - 3.5)
    assert trajopt._err(-3.5, 0.0, 2, True) == -3.5  # velocities never wrap
    assert trajopt._err(3.5, 0.0, 0, False) == 3.5


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_stored_trajectory(robot):
    tab = load_trajectory(robot)
    a = 0 if robot == "pendubot" else 1
    n = len(tab["T"])
    assert n == 5999 and tab["X"].shape == (n, 4) and tab["U"].shape == (n, 2)
    assert tab["K"].shape == (n, 2, 4) and tab["k"].shape == (n, 2)
    np.testing.assert_allclose(np.diff(tab["T"]), 0.001, atol=1e-12)
    assert np.abs(tab["U"][:, a]).max() <= 5.0
    np.testing.assert_array_equal(tab["U"][:, 1 - a], 0.0)
    np.testing.assert_array_equal(tab["K"][:, 1 - a], 0.0)
    assert np.abs(tab["K"][:, a]).max() > 1.0
    assert np.all(np.abs(tab["x_final"] - GOAL) < CHECK_EPS[robot])
    # the states are the RK4 rollout of the torques on the stage-v2 plant: open loop over the first second
    # (the upright hold amplifies rounding by ~e^(9 t)), with the stored feedback gains over the whole horizon
    p = STAGE.robot_parameters(robot)
    c = dynamics.pack(p, 5.0)
    X = dynamics.rollout(np.zeros(4), tab["U"][:1000, a], c, 0.001)
    np.testing.assert_allclose(X, tab["X"][:1001], atol=1e-9)
    Xs = np.vstack([tab["X"], tab["x_final"]])
    _, Xn, _ = trajopt.closed_loop(np.zeros(4), Xs, tab["U"][:, a], tab["K"][:, a], c, 0.001)
    np.testing.assert_allclose(Xn, Xs, atol=1e-9)
    meta = tab["meta"]
    assert meta["robot"] == robot and meta["seed"] == 0 and meta["status"] == "converged"
    assert meta["wall_time_s"] < 60.0
    assert meta["command"].startswith("python -m controllers.ilqr")


def test_missing_trajectory_is_a_harness_error(tmp_path):
    with pytest.raises(HarnessError, match=r"python -m controllers\.ilqr --robot acrobot"):
        load_trajectory("acrobot", folder=tmp_path)


class RiccatiTracking:
    """The D.5 law: u = U[n] + K[n] (x - X[n]), n = round(min(t, T_end) / 1 ms), then LQR in the epsilon
    box."""

    def __init__(self, tab, params, eps):
        self.tab, self.a, self.eps = tab, dynamics.active_joint(params), np.asarray(eps)
        A, B = plant.linear_matrices(GOAL, np.zeros(2), params)
        Bc = B[:, self.a : self.a + 1]
        S = solve_continuous_are(A, Bc, np.diag([0.97, 0.93, 0.39, 0.26]), np.array([[0.11]]))
        self.K_lqr = (Bc.T @ S)[0] / 0.11
        self.switch = None

    def reset(self):
        self.switch = None

    def get_control(self, t, x):
        y = x.copy()
        y[0] = np.mod(x[0], 2 * np.pi)
        y[1] = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
        if self.switch is None and np.all(np.abs(y - GOAL) <= self.eps):
            self.switch = t
        u = np.zeros(2)
        if self.switch is not None:
            u[self.a] = -self.K_lqr @ (y - GOAL)
        else:
            n = round(min(t, self.tab["T"][-1]) / 0.001)
            u[self.a] = self.tab["U"][n, self.a] + self.tab["K"][n, self.a] @ (x - self.tab["X"][n])
        return np.clip(u, -6.0, 6.0)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_stored_trajectory_swings_up_in_simulator(robot):
    p = STAGE.robot_parameters(robot)
    ctrl = RiccatiTracking(load_trajectory(robot), p, [0.05, 0.05, 0.1, 0.1])
    traj = simulate(ctrl, p)
    xf = traj.X[-1]
    assert abs(np.mod(xf[0], 2 * np.pi) - np.pi) < 0.35
    assert abs(np.mod(xf[1] + np.pi, 2 * np.pi) - np.pi) < 0.35
    assert np.all(np.abs(xf[2:]) < 1.0)
    up = plant.end_effector_height(traj.X[:-1], p) > 0.45
    t_up = traj.T[len(up) - np.argmin(up[::-1])]
    print(f"\n{robot}: Riccati tracking switches to LQR at {ctrl.switch:.3f} s, up from {t_up:.3f} s")
    assert ctrl.switch < 5.0 and t_up < 5.0


def test_cli_reproduces_stored_pendubot(tmp_path):
    """The full 6000-knot optimisation (~4 s): the CLI regenerates the stored file."""
    assert main(["--robot", "pendubot", "--out", str(tmp_path)]) == 0
    new, old = load_trajectory("pendubot", folder=tmp_path), load_trajectory("pendubot")
    for key in ("X", "U", "K", "k"):
        np.testing.assert_allclose(new[key], old[key], rtol=1e-6, atol=1e-8)
    meta = json.loads((tmp_path / "pendubot_trajectory.json").read_text())
    print(f"\nfull pendubot trajopt: {meta['iterations']} iterations, {meta['wall_time_s']} s")
    assert meta["wall_time_s"] < 60.0 and abs(meta["iterations"] - old["meta"]["iterations"]) <= 30
