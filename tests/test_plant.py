import numpy as np
import pytest
import torch

from simulator import plant
from simulator.integrators import euler_step, rk4_step
from simulator.parameters import identified_parameters
from simulator.stage import load_stage

FULL = identified_parameters()
V2 = load_stage("v2").robot_parameters("pendubot")


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-8, 8, (n, 2))])


def reference_rhs(x, u, p):
    """Straight matrix form M^-1 (G + B u - C q' - F) with numpy.linalg, as an independent check."""
    q1, q2, qd1, qd2 = x
    h = p.m2 * p.l1 * p.r2
    M = np.array([[p.I1 + p.I2 + p.m2 * p.l1**2 + 2 * h * np.cos(q2) + p.gr**2 * p.Ir + p.Ir, p.I2 + h * np.cos(q2) - p.gr * p.Ir],
                  [p.I2 + h * np.cos(q2) - p.gr * p.Ir, p.I2 + p.gr**2 * p.Ir]])
    C = np.array([[-2 * h * np.sin(q2) * qd2, -h * np.sin(q2) * qd2], [h * np.sin(q2) * qd1, 0.0]])
    G = np.array([-p.m1 * p.g * p.r1 * np.sin(q1) - p.m2 * p.g * (p.l1 * np.sin(q1) + p.r2 * np.sin(q1 + q2)),
                  -p.m2 * p.g * p.r2 * np.sin(q1 + q2)])
    F = np.array([p.b1 * qd1 + p.cf1 * np.arctan(100 * qd1), p.b2 * qd2 + p.cf2 * np.arctan(100 * qd2)])
    B = np.diag(p.actuation)
    acc = np.linalg.solve(M, G + B @ u - C @ np.array([qd1, qd2]) - F)
    return np.array([qd1, qd2, *acc])


@pytest.mark.parametrize("p", [FULL, V2, load_stage("v2").robot_parameters("acrobot")])
def test_rhs_matches_matrix_form(p):
    X = random_states(50)
    U = np.random.default_rng(1).uniform(-6, 6, (50, 2))
    got = plant.rhs(X, U, p)
    want = np.array([reference_rhs(x, u, p) for x, u in zip(X, U)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_matrices_and_manipulator_equation():
    X = random_states(20)
    U = np.random.default_rng(2).uniform(-6, 6, (20, 2))
    M = plant.mass_matrix(X, FULL)
    assert M.shape == (20, 2, 2)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    qdd = plant.forward_dynamics(X, U, FULL)
    C = plant.coriolis_matrix(X, FULL)
    residual = (np.einsum("nij,nj->ni", M, qdd) + np.einsum("nij,nj->ni", C, X[:, 2:]) - plant.gravity_vector(X, FULL)
                + plant.friction_vector(X, FULL) - U * np.array(FULL.actuation))
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)


def test_kinematics_and_energy_zero_levels():
    up = np.array([np.pi, 0.0, 0.0, 0.0])
    elbow, ee = plant.forward_kinematics(up, V2)
    np.testing.assert_allclose(elbow, [0.0, 0.2], atol=1e-15)
    np.testing.assert_allclose(ee, [0.0, 0.5], atol=1e-15)
    assert plant.end_effector_height(np.zeros(4), V2) == pytest.approx(-0.5)
    assert plant.potential_energy(np.zeros(4), V2) == pytest.approx(-(V2.m1 * V2.r1 + V2.m2 * (V2.l1 + V2.r2)) * V2.g)
    x = np.array([0.3, -0.2, 1.0, -2.0])
    M = plant.mass_matrix(x, FULL)
    assert plant.kinetic_energy(x, FULL) == pytest.approx(0.5 * x[2:] @ M @ x[2:], rel=1e-14)


def test_energy_conserved_without_torque_and_friction():
    x = np.array([[2.0, -1.0, 0.5, 0.0]])
    e0 = plant.total_energy(x, V2)[0]
    f = lambda xx, uu: plant.rhs(xx, uu, V2)
    u = np.zeros((1, 2))
    for _ in range(5000):  # 10 s of chaotic motion at dt = 2 ms
        x = rk4_step(f, x, u, 0.002)
    assert abs(plant.total_energy(x, V2)[0] - e0) < 1e-5 * abs(e0)


def test_rk4_fourth_order_and_euler_first_order():
    x0 = np.array([[1.0, 0.5, 0.0, 0.0]])
    smooth = FULL.replace(cf1=0.0, cf2=0.0)  # arctan(100 q') friction is too stiff for an order test at q' = 0
    f = lambda xx, uu: plant.rhs(xx, uu, smooth)
    u = np.array([[0.3, 0.2]])

    def run(step, dt, t=0.5):
        x = x0.copy()
        for _ in range(round(t / dt)):
            x = step(f, x, u, dt)
        return x

    truth = run(rk4_step, 1e-4)
    e_rk = [np.abs(run(rk4_step, dt) - truth).max() for dt in (0.01, 0.005)]
    e_eu = [np.abs(run(euler_step, dt) - truth).max() for dt in (0.002, 0.001)]
    assert 14.0 < e_rk[0] / e_rk[1] < 18.0  # 2^4
    assert 1.8 < e_eu[0] / e_eu[1] < 2.2  # 2^1


def test_linearisation_matches_finite_differences():
    X = random_states(10, seed=3)
    U = np.random.default_rng(4).uniform(-3, 3, (10, 2))
    A, B = plant.linear_matrices(X, U, FULL)
    eps = 1e-6
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        fd = (plant.rhs(X + d, U, FULL) - plant.rhs(X - d, U, FULL)) / (2 * eps)
        np.testing.assert_allclose(A[:, :, j], fd, rtol=1e-5, atol=1e-5)
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        fd = (plant.rhs(X, U + d, FULL) - plant.rhs(X, U - d, FULL)) / (2 * eps)
        np.testing.assert_allclose(B[:, :, j], fd, rtol=1e-6, atol=1e-8)


def test_per_run_parameters_broadcast():
    ps = [V2, V2.replace(m2=0.7), V2.replace(I1=0.04)]
    X = random_states(3)
    U = np.ones((3, 2))
    batched = plant.rhs(X, U, plant.constants(ps))
    for i, p in enumerate(ps):
        np.testing.assert_array_equal(batched[i], plant.rhs(X[i], U[i], p))


def test_torch_matches_numpy_and_is_differentiable():
    X = random_states(8)
    U = np.random.default_rng(5).uniform(-2, 2, (8, 2))
    xt = torch.tensor(X, requires_grad=True)
    out = plant.forward_dynamics(xt, torch.tensor(U), FULL)
    np.testing.assert_allclose(out.detach().numpy(), plant.forward_dynamics(X, U, FULL), rtol=1e-13, atol=1e-13)
    out.sum().backward()
    A, _ = plant.linear_matrices(X, U, FULL)
    np.testing.assert_allclose(xt.grad.numpy(), A[:, 2:, :].sum(axis=1), rtol=1e-9, atol=1e-9)
