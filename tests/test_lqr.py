"""LQR stabiliser (baselines.md D.2) and its region of attraction (controllers/roa.py)."""

import time
from pathlib import Path

import control
import numpy as np
import pytest

from controllers import roa
from controllers.lqr import GOAL, LQRController, lqr_gains, wrap_to_goal
from controllers.registry import controller_config, make_controller
from simulator import plant
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage

STAGE = load_stage("v2")
Q = np.diag([0.97, 0.93, 0.39, 0.26])
R = np.diag([0.11, 0.11])
VERIFIED = {  # baselines.md D.2: the non-zero K row and diag S
    "pendubot": (0, [-74.0625, -71.5888, -17.2395, -12.7928], [68.096, 52.477, 3.8778, 1.5196]),
    "acrobot": (1, [-332.6368, -138.8714, -70.4657, -32.0809], [1298.48, 240.737, 57.398, 13.279]),
}
ROBOTS = ["pendubot", "acrobot"]


def in_success_box(x):
    """C.3: wrap_top, |q1 - pi| < 0.35, |q2| < 0.35, |q1'| < 1, |q2'| < 1 (strict)."""
    y0 = np.mod(x[0], 2 * np.pi)
    y1 = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
    return abs(y0 - np.pi) < 0.35 and abs(y1) < 0.35 and abs(x[2]) < 1.0 and abs(x[3]) < 1.0


@pytest.mark.parametrize("robot", ROBOTS)
def test_gains_match_python_control_and_care(robot):
    p = STAGE.robot_parameters(robot)
    K, S, E = lqr_gains(p, Q, R)
    A, B = plant.linear_matrices(np.array(GOAL), np.zeros(2), p)
    Kc, Sc, Ec = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(S, Sc, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(Ec), rtol=1e-9)
    residual = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T @ S) + Q
    assert np.abs(residual).max() < 1e-9 * np.abs(S).max()
    np.testing.assert_allclose(S, S.T, atol=0)
    assert np.all(np.linalg.eigvalsh(S) > 0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_verified_values_and_passive_row(robot):
    row, k_row, s_diag = VERIFIED[robot]
    K, S, _ = lqr_gains(STAGE.robot_parameters(robot), Q, R)
    np.testing.assert_allclose(K[row], k_row, atol=5e-5)
    assert np.all(K[1 - row] == 0.0)  # zero B column with diagonal R -> exactly zero gains
    np.testing.assert_allclose(np.diag(S), s_diag, rtol=2e-5)


@pytest.mark.parametrize("robot", ROBOTS)
def test_closed_loop_eigenvalues_stable(robot):
    p = STAGE.robot_parameters(robot)
    K, _, E = lqr_gains(p, Q, R)
    A, B = plant.linear_matrices(np.array(GOAL), np.zeros(2), p)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(np.linalg.eigvals(A - B @ K)), rtol=1e-12)
    assert np.all(E.real < -1.0)  # slowest mode about -1.9 /s for both robots
    # the open loop is unstable at the top (that is why it needs a controller)
    assert np.linalg.eigvals(A).real.max() > 1.0


def test_build_reads_yml():
    cfg = controller_config("lqr", "pendubot")
    assert (
        cfg["Q"] == [0.97, 0.93, 0.39, 0.26] and cfg["R"] == [0.11, 0.11] and cfg["cost_to_go_cut"] == 1000.0
    )
    for robot in ROBOTS:
        c = make_controller("lqr", robot)
        K, S, _ = lqr_gains(STAGE.robot_parameters(robot), Q, R)
        np.testing.assert_array_equal(c.K, K)
        np.testing.assert_array_equal(c.S, S)


def test_wrapping_cost_to_go_and_control_law():
    p = STAGE.robot_parameters("pendubot")
    c = LQRController(p, Q, R)
    x = np.array([[np.pi + 0.01, -0.02, 0.03, -0.04]])
    e = x[0] - np.array(GOAL)
    assert c.cost_to_go(x)[0] == pytest.approx(e @ c.S @ e, rel=1e-14)
    shifted = x + np.array([[2 * np.pi, -2 * np.pi, 0, 0]])
    shifted2 = x + np.array([[-4 * np.pi, 6 * np.pi, 0, 0]])
    np.testing.assert_allclose(c.cost_to_go(shifted), c.cost_to_go(x), rtol=1e-9)
    np.testing.assert_allclose(c.cost_to_go(shifted2), c.cost_to_go(x), rtol=1e-9)
    np.testing.assert_allclose(c.get_control(0.0, x[0]), -c.K @ e, rtol=1e-12)
    # wrap: q1 into [0, 2 pi) for the upright goal, q2 into [-pi, pi)
    w = wrap_to_goal(np.array([[-0.5, np.pi, 0, 0], [7.0, -3.5, 1, 2]]))
    np.testing.assert_allclose(w, [[2 * np.pi - 0.5, -np.pi, 0, 0], [7.0 - 2 * np.pi, 2 * np.pi - 3.5, 1, 2]])
    # far from the top (hanging, spinning): above the cut -> failure value; large error -> clipped, passive 0
    down = np.array([[0.0, 0.0, -10.0, -10.0]])
    assert c.cost_to_go(down)[0] > 1000.0
    np.testing.assert_array_equal(c.get_control_batch(0.0, down), [[0.0, 0.0]])
    nan_lqr = LQRController(p, Q, R, cost_to_go_cut=15.0, failure_value=np.nan)
    assert np.isnan(nan_lqr.get_control(0.0, down[0])).all()
    big = np.array([[np.pi + 0.3, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(c.get_control_batch(0.0, big), [[6.0, 0.0]])


@pytest.mark.parametrize("robot", ROBOTS)
def test_lqr_stabilises_from_small_offset(robot):
    p = STAGE.robot_parameters(robot)
    c = make_controller("lqr", robot)
    x0 = tuple(np.array(GOAL) + np.array([0.05, -0.05, 0.2, -0.2]))
    traj = simulate(c, p, config=SimConfig(x0=x0))
    assert in_success_box(traj.X[-1])
    np.testing.assert_allclose(traj.X[-1], GOAL, atol=1e-6)  # exponential convergence at ~1.9 /s
    assert np.abs(traj.U).max() <= 6.0


@pytest.mark.parametrize("robot", ROBOTS)
def test_roa_cache_is_current(robot):
    """The committed cache matches the current inputs (S, plant, weights, settings): no recomputation."""
    assert roa.cache_path(robot).is_file(), "run python -m controllers.roa --robot " + robot
    start = time.perf_counter()
    rho = roa.region_of_attraction(robot)
    assert time.perf_counter() - start < 2.0
    assert 0.2 < rho < 1.0  # ~0.43 (pendubot), ~0.40 (acrobot)


@pytest.mark.parametrize("robot", ROBOTS)
def test_roa_states_inside_converge_and_outside_do_not(robot):
    p = STAGE.robot_parameters(robot)
    rho = roa.region_of_attraction(robot)
    lqr = LQRController(p, Q, R)
    rng = np.random.default_rng(2024)
    d = rng.standard_normal((300, 4))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    levels = rho * rng.uniform(0.0, 1.0, 300) ** 0.5  # uniform in the 4-d ellipsoid's volume
    X0 = np.concatenate([roa.shell_states(lqr.S, lqr.goal, d[i : i + 1], [levels[i]]) for i in range(300)])
    np.testing.assert_allclose(lqr.cost_to_go(X0), levels, rtol=1e-9)
    assert roa.converges(lqr, p, X0, t_sim=5.0, dt=0.002, converge_tol=1e-3).all()
    # three times larger: a sizeable fraction of the boundary fails (the estimate is not needlessly small)
    far = roa.shell_states(lqr.S, lqr.goal, d, [3.0 * rho])
    assert roa.converges(lqr, p, far, t_sim=5.0, dt=0.002, converge_tol=1e-3).mean() < 0.9


def test_care_solutions_are_kept_and_read_back_bit_for_bit(tmp_path, monkeypatch):
    """lqr_gains keeps scipy's CARE solution in the cache folder; a later process with the same inputs reads it
    back (the same bits as scipy's, no scipy import); a file with other inputs or a broken one is solved anew."""
    import os
    import subprocess
    import sys

    from controllers import lqr

    monkeypatch.setenv("DPBENCH_CACHE_DIR", str(tmp_path))
    p = STAGE.robot_parameters("pendubot")
    Q, R = np.diag([10.0, 10.0, 0.1, 0.1]), np.diag([0.11, 0.11])
    K, S, E = lqr_gains(p, Q, R)
    files = list(tmp_path.glob("care_*.npz"))
    assert len(files) == 1
    code = ("import sys, numpy as np\nfrom controllers.lqr import lqr_gains\nfrom simulator.stage import load_stage\n"
            "K, S, E = lqr_gains(load_stage('v2').robot_parameters('pendubot'), np.diag([10.0, 10.0, 0.1, 0.1]), "
            "np.diag([0.11, 0.11]))\nsys.stdout.buffer.write(K.tobytes() + S.tobytes() + E.tobytes())\n"
            "sys.stderr.write(str('scipy' in sys.modules))")
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, cwd=root, timeout=300,
                          env=dict(os.environ, PYTHONPATH=str(root), DPBENCH_CACHE_DIR=str(tmp_path)))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout == K.tobytes() + S.tobytes() + E.tobytes()
    assert proc.stderr.decode().strip().endswith("False")  # read from the cache: no scipy
    from scipy.linalg import solve, solve_continuous_are

    A, B = plant.linear_matrices(np.asarray(lqr.GOAL), np.zeros(2), p)
    S0 = solve_continuous_are(A, B, Q, R)
    S0 = 0.5 * (S0 + S0.T)
    assert np.array_equal(S, S0) and np.array_equal(K, solve(R, B.T @ S0, assume_a="sym"))
    # the same file name holding other inputs, then a broken file: ignored, solved and written anew
    with np.load(files[0]) as z:
        other = {k: z[k] for k in z.files}
    other["A"] = other["A"] + 1.0
    other["K"] = other["K"] * 0.0
    np.savez(files[0], **other)
    K2, S2, _ = lqr_gains(p, Q, R)
    assert np.array_equal(K2, K) and np.array_equal(S2, S)
    files[0].write_bytes(b"not an npz")
    K3, _, _ = lqr_gains(p, Q, R)
    assert np.array_equal(K3, K)
    with np.load(files[0]) as z:
        assert np.array_equal(z["K"], K)
    monkeypatch.setenv("DPBENCH_CACHE_DIR", "off")
    files[0].unlink()
    lqr_gains(p, Q, R)
    assert not list(tmp_path.glob("care_*.npz"))
