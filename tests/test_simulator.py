import numpy as np
import pytest

from controllers.base import BatchController, LinearFeedback, OpenLoopController, ZeroController
from simulator.disturbances import (
    Delay,
    Disturbances,
    MeasurementNoise,
    Responsiveness,
    TorqueNoise,
    TorquePulses,
    gaussian_pulses,
)
from simulator.parameters import identified_parameters
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage
from simulator.trajectory import Trajectory, read_trajectory_csv

STAGE = load_stage("v2")
CFG = SimConfig.from_stage(STAGE)
SHORT = SimConfig(t_final=1.0)


def sine(robot_params):
    act = np.array(robot_params.actuation)
    return OpenLoopController(lambda t: act * 1.5 * np.sin(2 * np.pi * 0.7 * t))


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_open_loop_sine_matches_reference(conformance, robot):
    p = STAGE.robot_parameters(robot)
    traj = simulate(sine(p), p, config=CFG)
    assert len(traj.T) == 5001 and traj.T[-1] == 10.000000000000009 and traj.U.shape == (5000, 2)
    ref = np.loadtxt(conformance / "plant" / f"{robot}_stage_v2_sine.csv", delimiter=",", skiprows=1)
    for row in ref:
        k = int(np.flatnonzero(traj.T == row[0])[0])
        err = np.abs(traj.X[k] - row[1:]).max()
        if row[0] <= 2.0 + 1e-9:  # measured 4.4e-14 (pendubot) and 3.2e-14 (acrobot): README "agree to 1e-13"
            assert err <= 1e-13, (robot, row[0], err)
        else:  # chaotic: the reference's own two plants differ by ~1e-8 at 5 s and ~1e-6 at 10 s
            assert err <= 1e-5, (robot, row[0], err)


def test_full_identified_plant_runs_and_matches_matrix_form():
    """With friction, damping and motor inertia, one step agrees with an independent matrix-form RK4."""
    from tests.test_plant import reference_rhs

    p = identified_parameters().replace(tl2=0.0)
    traj = simulate(sine(p), p, config=SimConfig(t_final=2.0))
    x = np.zeros(4)
    dt = 0.002
    for k in range(len(traj.U)):
        u = traj.U[k]
        k1 = reference_rhs(x, u, p)
        k2 = reference_rhs(x + dt / 2 * k1, u, p)
        k3 = reference_rhs(x + dt / 2 * k2, u, p)
        k4 = reference_rhs(x + dt * k3, u, p)
        x = x + dt * (k1 + 2 * (k2 + k3) + k4) / 6
    assert np.abs(x - traj.X[-1]).max() < 1e-9


def test_records_and_passive_joint():
    p = STAGE.robot_parameters("pendubot")
    ctrl = OpenLoopController(lambda t: np.array([10.0, 3.0]))
    traj = simulate(ctrl, p, config=SHORT)
    assert np.all(traj.U[:, 0] == 6.0) and np.all(traj.U[:, 1] == 0.0)  # clipped to tl, passive joint zero
    assert np.all(traj.U_con == [10.0, 3.0])
    np.testing.assert_array_equal(traj.X_meas, traj.X[:-1])  # no noise, no delay: measured = true


def disturbed_runs(p, n=6, seed=7):
    rng = np.random.default_rng(seed)
    ds = [
        Disturbances(),
        Disturbances(measurement_noise=MeasurementNoise(0.2)),
        Disturbances(torque_noise=TorqueNoise(0.5)),
        Disturbances(responsiveness=Responsiveness(0.4), delay=Delay(0.01)),
        Disturbances(delay=Delay(0.02, mode="vel"), measurement_noise=MeasurementNoise(0.1, "posvel")),
        Disturbances(pulses=gaussian_pulses(rng, t_max=1.0, n_per_joint=1, min_t_dist=0.2)),
    ][:n]
    params = [p, p.replace(m2=0.7), p, p.replace(I1=0.03), p, p]
    return params, ds


def test_batch_equals_single_bitwise():
    p = STAGE.robot_parameters("pendubot")
    ctrl = LinearFeedback(np.array([[-20.0, -10.0, -3.0, -1.0], [0, 0, 0, 0]]), np.zeros(4))
    params, ds = disturbed_runs(p)
    seeds = np.random.SeedSequence(3).spawn(len(ds))
    batch = simulate_batch(ctrl, params, ds, [np.random.default_rng(s) for s in seeds], config=SHORT)
    for i in range(len(ds)):
        one = simulate(ctrl, params[i], ds[i], np.random.default_rng(seeds[i]), config=SHORT)
        np.testing.assert_array_equal(batch.X[i], one.X)
        np.testing.assert_array_equal(batch.U[i], one.U)
        np.testing.assert_array_equal(batch.X_meas[i], one.X_meas)


class Recorder:
    """Plain (unbatched) controller that records what it sees."""

    def __init__(self):
        self.seen = []

    def reset(self):
        self.seen = []

    def get_control(self, t, x):
        self.seen.append((t, x.copy()))
        return np.array([np.sin(t), 0.0])


def test_unbatched_controller_matches_batched_equivalent():
    p = STAGE.robot_parameters("pendubot")
    plain = simulate_batch(Recorder(), p, n=3, config=SHORT)
    batched = simulate_batch(OpenLoopController(lambda t: np.array([np.sin(t), 0.0])), p, n=3, config=SHORT)
    np.testing.assert_array_equal(plain.X, batched.X)


def test_delay_uses_true_states():
    p = STAGE.robot_parameters("pendubot")
    ctrl = OpenLoopController(lambda t: np.array([1.0, 0.0]))
    traj = simulate(ctrl, p, Disturbances(delay=Delay(0.02)), config=SHORT)  # 10 steps
    np.testing.assert_array_equal(traj.X_meas[:10], np.zeros((10, 4)))
    np.testing.assert_array_equal(traj.X_meas[10:], traj.X[:-11])
    traj = simulate(ctrl, p, Disturbances(delay=Delay(0.02, mode="vel")), config=SHORT)
    np.testing.assert_array_equal(traj.X_meas[10:, :2], traj.X[10:-1, :2])
    np.testing.assert_array_equal(traj.X_meas[10:, 2:], traj.X[:-11, 2:])
    assert Delay(0.04).steps(0.002) == 20 and [Delay(d).steps(0.002) for d in np.linspace(0, 0.04, 21)] == list(range(21))


def test_responsiveness_and_pulses_order():
    p = STAGE.robot_parameters("pendubot")
    ctrl = OpenLoopController(lambda t: np.array([2.0, 0.0]))
    profile = np.zeros((2, 500))
    profile[:, 3] = [1.0, 4.0]  # a pulse at step index 3 on both joints
    traj = simulate(ctrl, p, Disturbances(responsiveness=Responsiveness(0.5), pulses=TorquePulses(profile)), config=SHORT)
    # u_k = u_{k-1} + 0.5 (2 - u_{k-1}) where u_{k-1} includes the previous pulse
    assert traj.U[0, 0] == 1.0 and traj.U[1, 0] == 1.5 and traj.U[2, 0] == 1.75
    assert traj.U[3, 0] == 1.875 + 1.0 and traj.U[3, 1] == 4.0  # pulse after the clip, recorded on the passive joint
    assert traj.U[4, 0] == 2.875 + 0.5 * (2.0 - 2.875)
    # the passive-joint pulse has no physical effect (B = diag(1, 0))
    no_passive = profile.copy()
    no_passive[1] = 0.0
    other = simulate(ctrl, p, Disturbances(responsiveness=Responsiveness(0.5), pulses=TorquePulses(no_passive)), config=SHORT)
    np.testing.assert_array_equal(traj.X, other.X)


def test_noise_statistics_and_determinism():
    p = STAGE.robot_parameters("pendubot")
    d = Disturbances(measurement_noise=MeasurementNoise(0.3), torque_noise=TorqueNoise(0.5))
    a = simulate(ZeroController(), p, d, np.random.default_rng(1), config=CFG)
    b = simulate(ZeroController(), p, d, np.random.default_rng(1), config=CFG)
    np.testing.assert_array_equal(a.X, b.X)
    err = a.X_meas - a.X[:-1]
    assert np.all(err[:, :2] == 0.0) and abs(err[:, 2:].std() - 0.3) < 0.01
    assert np.all(a.U[:, 1] == 0.0) and abs(a.U[:, 0].std() - 0.5) < 0.02  # torque noise on the active joint only


def test_gaussian_pulses_distribution():
    rng = np.random.default_rng(0)
    mus = []
    for _ in range(200):
        prof = gaussian_pulses(rng).profile
        assert prof.shape == (2, 5000)
        peaks = np.abs(prof).max(axis=1)
        assert np.all(peaks >= 0.5 - 1e-9) and np.all(peaks <= 2 * 5.0)
        mus.append(np.argmax(np.abs(prof), axis=1) * 0.002)
    mus = np.array(mus)
    assert mus.min() >= 1.0 - 0.05 and mus.max() <= 9.0 + 0.05


class Faulty(BatchController):
    def reset_batch(self, n):
        self.n = n

    def get_control_batch(self, t, x):
        u = np.zeros((len(x), 2))
        if t > 0.1:
            u[1, 0] = np.nan
        return u


class Raises:
    def get_control(self, t, x):
        if t > 0.05:
            raise RuntimeError("boom")
        return np.zeros(2)


class WrongShape:
    def get_control(self, t, x):
        return np.zeros(3)


def test_faults_are_per_run_results():
    p = STAGE.robot_parameters("pendubot")
    res = simulate_batch(Faulty(), p, n=3, config=SHORT)
    assert res.failure[0] is None and res.failure[2] is None and "non-finite" in res.failure[1]
    assert np.all(np.isfinite(res.X))
    res = simulate_batch(Raises(), p, n=2, config=SHORT)
    assert all("RuntimeError: boom" in f for f in res.failure)
    res = simulate_batch(WrongShape(), p, n=1, config=SHORT)
    assert "shape (3,)" in res.failure[0]
    with pytest.raises(RuntimeError, match="controller failed"):
        simulate(WrongShape(), p, config=SHORT)


def test_trajectory_csv_round_trip(tmp_path):
    p = STAGE.robot_parameters("acrobot")
    traj = simulate(sine(p), p, config=SHORT)
    traj.save_csv(tmp_path / "t.csv")
    back = read_trajectory_csv(tmp_path / "t.csv")
    assert isinstance(back, Trajectory) and len(back.T) == 500
    T, X, U = traj.rows()
    np.testing.assert_array_equal(back.T, T)
    np.testing.assert_array_equal(back.X, X)
    np.testing.assert_array_equal(back.U, U)
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "time,pos_meas1,pos_meas2,vel_meas1,vel_meas2,tau_con1,tau_con2"


def test_reads_published_trajectory(conformance):
    traj = read_trajectory_csv(conformance / "published_trajectories" / "pendubot" / "mcpilco" / "sim_swingup.csv")
    assert traj.X.shape == (5000, 4)
    np.testing.assert_array_equal(traj.T, STAGE.time_grid()[:5000])
