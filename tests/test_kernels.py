"""The compiled paths agree bit for bit with the numpy array forms: the simulator's numba engine against its numpy
engine (every disturbance, per-run plants with and without Coulomb friction, both robots, any batch size), the LQR
kernel and the switching conditions against their array expressions."""

import numpy as np
import pytest

from controllers.base import LinearFeedback
from controllers.lqr import LQRController, gain_times, quadratic_form, wrap_to_goal
from controllers.registry import make_controller
from controllers.switching import epsilon_box, in_region, wrap_top
from simulator.disturbances import Disturbances, MeasurementNoise, TorqueNoise, TorquePulses
from simulator.kernels import _clip
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage
from tests.test_simulator import disturbed_runs

STAGE = load_stage("v2")
SHORT = SimConfig(t_final=1.0)


def assert_bits(a, b):
    for f in ("X", "U", "X_meas", "U_con"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes(), f
    assert a.failure == b.failure


def both_engines(ctrl, params, ds, seeds, config=SHORT):
    out = []
    for engine in ("numpy", "numba"):
        rngs = [np.random.default_rng(s) for s in seeds]
        out.append(simulate_batch(ctrl, params, ds, rngs, config=config, engine=engine))
    return out


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
@pytest.mark.parametrize("coulomb", [False, True])
def test_numba_engine_equals_numpy_engine(robot, coulomb):
    p = STAGE.robot_parameters(robot)
    params, ds = disturbed_runs(p)
    if coulomb:  # Coulomb friction and damping of both signs: the stage-by-stage RK4 with numpy's arctan
        params = params[:3] + [p.replace(cf1=0.16, b1=-0.05), p.replace(cf2=-0.12), p.replace(cf1=0.02, cf2=0.2)]
    ds = ds + [Disturbances(measurement_noise=MeasurementNoise(0.5), torque_noise=TorqueNoise(1.1))]
    params = params + [p.replace(Ir=1e-4)]
    K = np.zeros((2, 4))
    K[0 if robot == "pendubot" else 1] = [-40.0, -30.0, -8.0, -5.0]
    ctrl = LinearFeedback(K, np.array(STAGE.goal))
    seeds = np.random.SeedSequence(5).spawn(len(ds))
    a, b = both_engines(ctrl, params, ds, seeds)
    assert_bits(a, b)
    # batch == single under the numba engine, also when the batch mixes runs with and without friction
    for i in range(len(ds)):
        one = simulate_batch(ctrl, [params[i]], [ds[i]], [np.random.default_rng(seeds[i])], config=SHORT)
        assert one.X[0].tobytes() == b.X[i].tobytes()
        assert one.U[0].tobytes() == b.U[i].tobytes()


def test_numba_engine_with_registered_controller_and_pulses():
    p = STAGE.robot_parameters("pendubot")
    ctrl = make_controller("mcpilco", "pendubot")
    prof = np.zeros((2, 300))
    prof[0, 100:140] = 3.0
    prof[1, 50:60] = -2.0
    ds = [Disturbances(), Disturbances(pulses=TorquePulses(prof)), Disturbances(measurement_noise=MeasurementNoise(0.1))]
    params = [p, p.replace(cf2=0.1), p]
    a, b = both_engines(ctrl, params, ds, [0, 1, 2])
    assert_bits(a, b)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_without_measured_records_the_true_states_and_torques_are_the_same(engine):
    """simulate_batch(measured=False) (robustness chunks): X, U and the failures bit for bit those of the full
    records, X_meas and U_con empty, under both engines, with friction, noise, delay and pulses in one batch."""
    p = STAGE.robot_parameters("pendubot")
    params, ds = disturbed_runs(p)
    params = params[:2] + [p.replace(cf1=0.16, b1=-0.05)] + params[3:]
    prof = np.zeros((2, 300))
    prof[0, 100:140] = 3.0
    ds = ds[:-1] + [Disturbances(pulses=TorquePulses(prof))]
    ctrl = make_controller("mcpilco", "pendubot")
    seeds = np.random.SeedSequence(11).spawn(len(ds))
    full, lean = (simulate_batch(ctrl, params, ds, [np.random.default_rng(s) for s in seeds], config=SHORT,
                                 engine=engine, measured=m) for m in (True, False))
    assert full.X_meas.shape == (len(ds), 500, 4) and np.isfinite(full.X_meas).all()
    assert lean.X_meas.shape == (len(ds), 0, 4) and lean.U_con.shape == (len(ds), 0, 2)
    for f in ("T", "X", "U"):
        assert getattr(lean, f).tobytes() == getattr(full, f).tobytes(), f
    assert lean.failure == full.failure


def test_euler_falls_back_to_numpy():
    p = STAGE.robot_parameters("acrobot")
    ctrl = LinearFeedback(np.zeros((2, 4)), np.zeros(4))
    cfg = SimConfig(t_final=0.2, integrator="euler")
    a, b = both_engines(ctrl, [p], [Disturbances()], [0], config=cfg)
    assert_bits(a, b)
    with pytest.raises(ValueError, match="unknown engine"):
        simulate_batch(ctrl, p, config=cfg, engine="fortran")


def test_clip_matches_numpy_on_signed_zeros_and_nan():
    """numpy's clip with array bounds (as the simulator and the LQR call it; scalar bounds take another path
    that keeps -0.0)."""
    vals = np.array([0.0, -0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 6.0, -6.0, 7.0, -7.0])
    for tl in (0.0, -0.0, 6.0, np.inf):
        bound = np.full(len(vals), tl)
        ref = np.clip(vals, -bound, bound)
        got = np.array([_clip(v, -tl, tl) for v in vals])
        assert ref.tobytes() == got.tobytes()
        ref2 = np.clip(np.stack([vals, vals], 1), -np.array([tl, 6.0]), np.array([tl, 6.0]))
        assert ref2[:, 0].tobytes() == got.tobytes()


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(0.0, 4.0, (n, 4))
    X[: n // 4, :2] = np.pi + rng.normal(0.0, 0.1, (n // 4, 2))  # near the top
    X[0] = [np.pi, 0.0, 0.0, 0.0]
    X[1] = [-np.pi, -0.0, -0.0, 0.0]
    X[2] = [3 * np.pi, 2 * np.pi, 1e-300, -1e-300]
    X[3] = [np.nan, 0.0, 0.0, 0.0]
    X[4] = [1e6, -1e6, np.inf, 0.0]
    return X


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
@pytest.mark.parametrize("cut,fail", [(1000.0, 0.0), (15.0, np.nan)])
def test_lqr_kernel_equals_array_form(robot, cut, fail):
    p = STAGE.robot_parameters(robot)
    lqr = LQRController(p, [0.97, 0.93, 0.39, 0.26], [0.11, 0.11], cost_to_go_cut=cut, failure_value=fail)
    X = random_states(400)
    with np.errstate(invalid="ignore"):
        ref = lqr.get_control_batch_numpy(0.0, X)
        got = lqr.get_control_batch(0.0, X)
    assert ref.tobytes() == got.tobytes()
    # and the pieces against the array expressions they replace
    E = wrap_to_goal(X[5:], lqr.goal) - lqr.goal
    qf = np.zeros(len(E))
    for i in range(4):
        qf = qf + E[:, i] * (lqr.S[i, 0] * E[:, 0] + lqr.S[i, 1] * E[:, 1] + lqr.S[i, 2] * E[:, 2] + lqr.S[i, 3] * E[:, 3])
    assert quadratic_form(lqr.S, E).tobytes() == qf.tobytes()
    assert gain_times(lqr.K, E).shape == (len(E), 2)


def test_switching_conditions_equal_array_expressions():
    p = STAGE.robot_parameters("pendubot")
    lqr = LQRController(p, [0.97, 0.93, 0.39, 0.26], [0.11, 0.11])
    X = random_states(400, seed=1)
    g = np.array(STAGE.goal)
    eps = np.array([0.2, 0.2, 1.0, 1.0])
    with np.errstate(invalid="ignore"):
        box_ref = np.max(np.abs(wrap_top(X) - g) - eps, axis=1) <= 0.0
        E = wrap_top(X) - g
    qf = np.zeros(len(E))
    with np.errstate(invalid="ignore"):
        for i in range(4):
            qf = qf + E[:, i] * (lqr.S[i, 0] * E[:, 0] + lqr.S[i, 1] * E[:, 1] + lqr.S[i, 2] * E[:, 2] + lqr.S[i, 3] * E[:, 3])
        region_ref = qf < 0.5
    np.testing.assert_array_equal(epsilon_box(g, eps)(0.0, X), box_ref)
    np.testing.assert_array_equal(in_region(lqr.S, 0.5, g)(0.0, X), region_ref)
    assert box_ref[:10].any() and region_ref.any() and not region_ref.all()


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_policy_kernels_equal_array_form_and_are_row_independent(robot):
    from controllers.mcpilco.deployment.deploy import POLICY_DIR
    from controllers.mcpilco.policy.files import load_policy
    from controllers.mcpilco.policy.sum_of_gaussians import NumpyPolicy

    arrays, _ = load_policy(POLICY_DIR / robot / "mcpilco" / "policy.npz")
    pol = NumpyPolicy.from_arrays(arrays, 1.5)
    X = random_states(300, seed=2)[5:]
    full = pol(X)
    assert full.tobytes() == pol.call_numpy(X).tobytes()
    for m in (1, 2, 7, 8, 9, 129):
        assert pol(X[:m]).tobytes() == full[:m].tobytes()
    assert pol(X[3]).tobytes() == full[3:4].tobytes()
    # a random policy with a basis count that exercises every branch of numpy's pairwise summation
    rng = np.random.default_rng(3)
    for nb in (5, 8, 100, 129, 300):
        other = NumpyPolicy(rng.normal(0, 1, 6), rng.normal(0, 2, (nb, 6)), rng.normal(0, 1, nb), 1.5)
        assert other(X).tobytes() == other.call_numpy(X).tobytes()


def test_pairwise_sum_matches_numpy_for_long_rows():
    from controllers.mcpilco.policy.kernels import weighted_row_sums

    rng = np.random.default_rng(4)
    for nb in (1, 7, 8, 127, 128, 129, 200, 257, 1000, 5000):
        E = rng.standard_normal((3, nb)) * np.exp(rng.uniform(-20, 5, (3, nb)))
        w = rng.standard_normal(nb)
        out = np.empty(3)
        weighted_row_sums(E, w, out)
        assert out.tobytes() == np.sum(E * w, axis=1).tobytes(), nb
