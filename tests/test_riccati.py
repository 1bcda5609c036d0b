"""iLQR Riccati gains + LQR (baselines.md D.5), built from the reference trajectory (conformance data, in
place)."""


import numpy as np
import pytest

from controllers.ilqr.trajectory_data import read_gain_table
from controllers.lqr import GOAL, LQRController
from controllers.registry import make_controller
from controllers.riccati import RiccatiController
from controllers.switching import SwitchingController, epsilon_box
from simulator.errors import TrajectoryError
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage
from tests.conformance import conformance_path

STAGE = load_stage("v2")
PENDUBOT = STAGE.robot_parameters("pendubot")


def in_success_box(x):
    y0 = np.mod(x[0], 2 * np.pi)
    y1 = np.mod(x[1] + np.pi, 2 * np.pi) - np.pi
    return abs(y0 - np.pi) < 0.35 and abs(y1) < 0.35 and abs(x[2]) < 1.0 and abs(x[3]) < 1.0


@pytest.fixture
def table():
    return read_gain_table(conformance_path("pendubot_ilqr_1_trajectory.csv"))


def riccati_lqr(table):
    lqr = LQRController(PENDUBOT, np.diag([0.97, 0.93, 0.39, 0.26]), np.diag([0.11, 0.11]))
    return SwitchingController(
        RiccatiController.from_table(table, PENDUBOT), lqr, epsilon_box(GOAL, [0.05] * 2 + [0.1] * 2)
    )


def test_table_layout(table):
    """baselines.md F: 5999 rows, dt 0.001, tau2 = 0, gains only in K11..K14, the last row's state."""
    assert table["T"].shape == (5999,) and table["K"].shape == (5999, 2, 4) and table["k"].shape == (5999, 2)
    assert table["T"][1] - table["T"][0] == 0.001 and table["T"][-1] == 5.998
    assert np.all(table["U"][:, 1] == 0) and np.all(table["K"][:, 1] == 0) and np.all(table["k"][:, 1] == 0)
    assert table["U"][:, 0].min() == pytest.approx(-0.7288, abs=1e-4)
    assert table["U"][:, 0].max() == pytest.approx(1.5641, abs=1e-4)
    np.testing.assert_allclose(table["X"][-1], [3.14061, 0.00100027, -0.00115895, 0.00103502])
    np.testing.assert_allclose(table["K"][0, 0], [0.0256088, -0.0250572, -0.0174963, -0.00674273])


def test_knots_and_control_law(table):
    c = RiccatiController.from_table(table, PENDUBOT)
    assert [c.knot(0.002 * k) for k in (0, 1, 1000, 2389)] == [0, 2, 2000, 4778]
    assert c.knot(9.998) == 5998 and c.knot(5.9985) == 5998
    rng = np.random.default_rng(1)
    X = table["X"][2000] + 0.05 * rng.standard_normal((5, 4))
    u = c.get_control_batch(2.0, X)
    n = 2000
    expect = table["U"][n] + (X - table["X"][n]) @ table["K"][n].T  # u = u_ref + K (x - x_ref); k ignored
    np.testing.assert_allclose(u, np.clip(expect, [-6, 0], [6, 0]), rtol=1e-13, atol=1e-13)
    assert np.all(u[:, 1] == 0.0)
    # no angle wrapping: a 2 pi shift changes the torque
    shifted = X.copy()
    shifted[:, 0] += 2 * np.pi
    assert not np.allclose(c.get_control_batch(2.0, shifted), u)
    masked = c.get_control_batch(2.0, X, active=np.array([1, 0, 1, 0, 0], bool))
    np.testing.assert_array_equal(masked[[0, 2]], u[[0, 2]])
    assert np.all(masked[[1, 3, 4]] == 0.0)


def test_reproduces_the_published_run(table):
    """Nominal pendubot: switch at 4.778 s (D.5), final state in the success box, and the published
    ilqr_riccati_lqr sim_swingup.csv reproduced to 1e-9 (raw table, no fitting)."""
    path = conformance_path("published_trajectories", "pendubot", "ilqr_riccati_lqr", "sim_swingup.csv")
    c = riccati_lqr(table)
    traj = simulate(c, PENDUBOT, config=SimConfig.from_stage(STAGE))
    assert c.switch_times[0] == pytest.approx(4.778, abs=1e-9)
    assert in_success_box(traj.X[-1])
    ee = -0.2 * np.cos(traj.X[:, 0]) - 0.3 * np.cos(traj.X[:, 0] + traj.X[:, 1])
    assert traj.T[np.argmax(ee > 0.45)] == pytest.approx(4.13, abs=0.006)  # D.5 swing-up time
    ref = np.loadtxt(path, delimiter=",", skiprows=1)
    assert np.abs(ref[:, 1:5] - traj.X[:5000]).max() < 1e-9
    assert np.abs(ref[:, 5:7] - traj.U).max() < 1e-9


def test_batch_equals_single_bitwise(table):
    config = SimConfig(t_final=5.2)
    plants = [PENDUBOT, PENDUBOT.replace(I1=1.02 * PENDUBOT.I1), PENDUBOT.replace(cf1=0.05)]
    c = riccati_lqr(table)
    batch = simulate_batch(c, plants, config=config)
    times = c.switch_times.copy()
    for i, p in enumerate(plants):
        single = simulate(c, p, config=config)
        np.testing.assert_array_equal(single.X, batch.X[i])
        np.testing.assert_array_equal(single.U_con, batch.U_con[i])
        assert np.array_equal(c.switch_times, times[i : i + 1], equal_nan=True)


def test_bad_tables(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,pos1,pos2\n0,0,0\n0.001,0,0\n")
    with pytest.raises(TrajectoryError, match="missing column 'vel1'"):
        read_gain_table(bad)
    with pytest.raises(TrajectoryError, match="cannot read"):
        read_gain_table(tmp_path / "absent.csv")
    with pytest.raises(TrajectoryError, match="gains K"):
        RiccatiController(np.arange(3.0), np.zeros((3, 4)), np.zeros((3, 2)), np.zeros((2, 2, 4)), PENDUBOT)


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_registry_build_swings_up_with_the_projects_trajectory(robot):
    """make_controller('ilqr_riccati', robot): the project's own iLQR gains, then LQR (nominal 10 s)."""
    controller = make_controller("ilqr_riccati", robot)
    assert isinstance(controller, SwitchingController) and isinstance(controller.first, RiccatiController)
    traj = simulate(controller, STAGE.robot_parameters(robot), config=SimConfig.from_stage(STAGE))
    assert np.isfinite(controller.switch_times[0]) and in_success_box(traj.X[-1])
