"""TVLQR + LQR (baselines.md D.4): piecewise-cubic fits, Riccati recursion, and the pendubot swing-up built
from the reference trajectory (conformance data, read in place)."""


import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from controllers.ilqr.trajectory_data import read_gain_table
from controllers.lqr import GOAL, LQRController
from controllers.registry import make_controller
from controllers.switching import SwitchingController, epsilon_box
from controllers.tvlqr import PiecewiseCubic, TVLQRController, tvlqr_gains, wrap_error
from simulator import plant
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage
from tests.conformance import conformance_path

STAGE = load_stage("v2")
PENDUBOT = STAGE.robot_parameters("pendubot")
LQR_Q, LQR_R = np.diag([0.97, 0.93, 0.39, 0.26]), np.diag([0.11, 0.11])
TV_Q, TV_R = [0.64, 0.56, 0.13, 0.037], [0.82, 0.82]


def in_success_box(x):
    y0 = np.mod(x[0], 2 * np.pi)
    y1 = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
    return abs(y0 - np.pi) < 0.35 and abs(y1) < 0.35 and abs(x[2]) < 1.0 and abs(x[3]) < 1.0


def test_piecewise_cubic_chunks_and_least_squares():
    T = np.arange(5999) * 0.001
    rng = np.random.default_rng(0)
    Y = np.column_stack([np.sin(3 * T) + 0.01 * rng.standard_normal(len(T)), np.zeros(len(T)), T**3 - 2 * T])
    fit = PiecewiseCubic(T, Y, 40)
    chunks = np.array_split(np.arange(5999), 40)
    assert [len(c) for c in chunks].count(150) == 39 and len(chunks[-1]) == 149
    np.testing.assert_array_equal(fit.ends, T[[c[-1] for c in chunks]])
    for j in (0, 17, 39):  # each chunk: the least-squares cubic in absolute time (independent polyfit)
        idx = chunks[j]
        for tau in (T[idx[0]], T[idx[70]], T[idx[-1]]):
            expect = np.polyval(np.polyfit(T[idx], Y[idx, 0], 3), tau)
            assert fit(tau)[0] == pytest.approx(expect, abs=1e-9)
    values = np.array([fit(t) for t in T[::37]])
    assert np.all(values[:, 1] == 0.0)  # an all-zero column fits to exactly zero
    np.testing.assert_allclose(values[:, 2], T[::37] ** 3 - 2 * T[::37], atol=1e-10)  # cubics are reproduced
    # piece selection: the first piece whose last sample time >= tau (no continuity across pieces)
    t_end = fit.ends[3]
    a3 = fit.coefs[3]
    s = (t_end - fit.centres[3]) / fit.scales[3]
    assert fit(t_end)[0] == pytest.approx(
        ((a3[0, 0] * s + a3[1, 0]) * s + a3[2, 0]) * s + a3[3, 0], abs=1e-14
    )
    assert fit(t_end + 1e-6)[0] != pytest.approx(fit(t_end)[0], abs=1e-12)


def test_riccati_recursion_at_the_top_converges_to_discrete_lqr():
    """On a trajectory resting at the goal, K_0 of a long backward recursion is the infinite-horizon discrete
    LQR gain of (I + dt A, dt B); K_{N-1} = 0; the passive row is zero."""
    N, dt = 4000, 0.001
    T = np.arange(N) * dt
    X = np.tile(GOAL, (N, 1))
    U = np.zeros((N, 2))
    Q, R = np.diag(TV_Q), np.diag(TV_R)
    K = tvlqr_gains(T, X, U, PENDUBOT, Q, R, Qf=np.eye(4))
    Ad, Bd = plant.linear_matrices_discrete(np.array(GOAL), np.zeros(2), PENDUBOT, dt)
    P = solve_discrete_are(Ad, Bd, Q, R)
    K_inf = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-6, atol=1e-9)
    assert np.all(K[-1] == 0.0) and np.all(K[:, 1] == 0.0)


def test_wrap_error():
    E = np.array([[2 * np.pi + 0.1, -2 * np.pi - 0.1, 7.0, -7.0], [np.pi, -np.pi, 0, 0], [4.0, -4.0, 0, 0]])
    np.testing.assert_allclose(
        wrap_error(E),
        [[0.1, -0.1, 7, -7], [np.pi, np.pi, 0, 0], [4 - 2 * np.pi, 2 * np.pi - 4, 0, 0]],
        atol=1e-12,
    )


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_registry_build_swings_up_with_the_projects_trajectory(robot):
    """make_controller('tvlqr', robot): TVLQR along the project's iLQR trajectory, then LQR (nominal run)."""
    controller = make_controller("tvlqr", robot)
    assert isinstance(controller, SwitchingController) and isinstance(controller.first, TVLQRController)
    p = STAGE.robot_parameters(robot)
    expected_qf = controller.second.S if robot == "pendubot" else np.diag([64.0, 56.0, 13.0, 3.7])
    np.testing.assert_array_equal(controller.first.K[-1], 0.0)
    traj = simulate(controller, p, config=SimConfig.from_stage(STAGE))
    assert np.isfinite(controller.switch_times[0]) and in_success_box(traj.X[-1])
    # the terminal weight of the recursion: K_{N-2} is the one-step gain for P = Qf
    T, X, U = controller.first.T, controller.first.X, controller.first.U
    K2 = tvlqr_gains(T[-2:], X[-2:], U[-2:], p, TV_Q, TV_R, expected_qf)
    np.testing.assert_allclose(controller.first.K[-2], K2[0], rtol=1e-12)


@pytest.fixture
def reference_table():
    return read_gain_table(conformance_path("pendubot_ilqr_1_trajectory.csv"))


def tvlqr_lqr(table, params=PENDUBOT):
    lqr = LQRController(params, LQR_Q, LQR_R)
    tracker = TVLQRController.from_table(table, params, Q=TV_Q, R=TV_R, Qf=lqr.S)
    return SwitchingController(tracker, lqr, epsilon_box(GOAL, [0.05, 0.05, 0.1, 0.1]))


def test_reference_swingup_switch_time_and_published_trajectory(reference_table):
    """Re-simulated nominal pendubot: swings up, switches at 4.792 s (D.4), ends in the success box, and
    follows the published ilqr_tvlqr_lqr run (to ~1e-4: the reference uses curve_fit and an unsymmetrised
    recursion)."""
    path = conformance_path("published_trajectories", "pendubot", "ilqr_tvlqr_lqr", "sim_swingup.csv")
    c = tvlqr_lqr(reference_table)
    traj = simulate(c, PENDUBOT, config=SimConfig.from_stage(STAGE))
    assert c.switch_times[0] == pytest.approx(4.792, abs=1e-9)
    assert in_success_box(traj.X[-1])
    np.testing.assert_allclose(traj.X[-1], GOAL, atol=1e-5)
    ref = np.loadtxt(path, delimiter=",", skiprows=1)
    assert np.abs(ref[:, 1:5] - traj.X[:5000]).max() < 2e-4
    assert np.abs(ref[:, 5:7] - traj.U).max() < 5e-3


def test_batch_equals_single_bitwise(reference_table):
    config = SimConfig(t_final=5.2)
    plants = [PENDUBOT, PENDUBOT.replace(m2=1.05 * PENDUBOT.m2), PENDUBOT.replace(b2=0.05)]
    c = tvlqr_lqr(reference_table)
    batch = simulate_batch(c, plants, config=config)
    times = c.switch_times.copy()
    for i, p in enumerate(plants):
        single = simulate(c, p, config=config)
        np.testing.assert_array_equal(single.X, batch.X[i])
        np.testing.assert_array_equal(single.U_con, batch.U_con[i])
        assert np.array_equal(c.switch_times, times[i : i + 1], equal_nan=True)
    # the active mask only selects rows: computed rows equal the full computation, the others are zero
    X = batch.X[:, 1000]
    full = c.first.get_control_batch(2.0, X)
    masked = c.first.get_control_batch(2.0, X, active=np.array([True, False, True]))
    np.testing.assert_array_equal(masked[[0, 2]], full[[0, 2]])
    assert np.all(masked[1] == 0.0)
