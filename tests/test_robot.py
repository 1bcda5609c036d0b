"""The robot as a black box with a clock (simulator/robot.py): exact clock, budget stop, the stage's sensing with
its statistics, batched = single trials, what the learner may know, and the seal on the true plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness
from simulator.robot import ROBOT_ENTROPY, Robot, RobotBudgetError, RobotError, TruePlantAccess, sealed_plant
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage

HW = load_stage("hw")


def zero(t: float, X: np.ndarray) -> np.ndarray:
    return np.zeros((len(X), 2))


def chirp(t: float, X: np.ndarray) -> np.ndarray:
    """An open-loop torque on both joints (the passive one is clipped by the robot)."""
    u = np.zeros((len(X), 2))
    u[:, 0] = 2.0 * np.sin(6.0 * t + np.arange(len(X)))
    u[:, 1] = 2.0 * np.cos(5.0 * t)
    return u


def feedback(t: float, X: np.ndarray) -> np.ndarray:
    """A state feedback, so that the measured (noisy, delayed) states matter."""
    u = np.zeros((len(X), 2))
    u[:, 0] = 1.5 * np.tanh(2.0 * X[:, 2] + 0.5) + 0.3 * np.sin(3.0 * t)
    return u


def test_the_clock_counts_every_trial_exactly():
    robot = Robot("hw", "pendubot", seed=1)
    assert robot.used_steps == 0 and robot.used_s == 0.0 and robot.remaining_s == math.inf
    robot.run(zero, 0.5)
    robot.run(chirp, 2.5, n=3)
    robot.run(zero, 0.02)
    assert robot.used_steps == 250 + 3 * 1250 + 10  # simulator steps of 2 ms
    assert robot.used_s == robot.used_steps * HW.dt
    assert robot.n_trials == 5
    assert [(e["first_trial"], e["n"]) for e in robot.log] == [(0, 1), (1, 3), (4, 1)]


def test_a_trial_has_the_control_instants_and_the_clipped_held_commands():
    robot = Robot("hw", "pendubot", control_dt=0.02)
    trials = robot.run(chirp, 1.0, n=2)
    assert trials.t.shape == (51,) and trials.t[-1] == pytest.approx(1.0) and trials.seconds == pytest.approx(1.0)
    assert trials.x.shape == (2, 51, 4) and trials.u.shape == (2, 50, 2)
    assert robot.torque_limit == (6.0, 0.5)  # the passive joint's command is the stage's controller_passive_limit
    expected = chirp(0.0, np.zeros((2, 4)))
    assert np.array_equal(trials.u[:, 0], np.clip(expected, [-6.0, -0.5], [6.0, 0.5]))
    assert np.abs(trials.u[:, :, 1]).max() == 0.5  # the passive motor's 2 Nm commands are clipped to 0.5 Nm
    X, U, Xn = trials.transitions()
    assert X.shape == (100, 4) and U.shape == (100, 2) and np.array_equal(Xn[:50], trials.x[0, 1:])
    assert np.array_equal(trials.x[:, 0, :2], np.zeros((2, 2)))  # a trial starts at rest (positions not noisy)


def test_the_budget_stops_at_n_seconds():
    robot = Robot("hw", "acrobot", budget_s=3.0, seed=2)
    robot.run(zero, 1.0, n=2)
    with pytest.raises(RobotBudgetError, match=r"need 2 s, 1 s of 3 s are left"):
        robot.run(zero, 1.0, n=2)
    assert robot.used_s == pytest.approx(2.0) and robot.n_trials == 2  # the refused run did not run
    robot.run(zero, 1.0)
    assert robot.used_s == pytest.approx(3.0) and robot.remaining_s == 0.0
    with pytest.raises(RobotBudgetError):
        robot.run(zero, 0.02)
    assert robot.used_steps == 1500


def test_the_measurement_has_the_stages_delay_and_noise_statistics():
    """Measured = the true state 2 steps (4 ms) back + N(0, 0.05^2) on the velocities only, independent per
    component and step: against the true trajectory simulated here with the same streams (a test may build it)."""
    robot = Robot("hw", "pendubot", seed=3)
    trials = robot.run(chirp, 10.0)
    cfg = HW.hw
    assert (cfg["measurement_noise"], cfg["delay"]) == ({"mode": "vel", "sigma": 0.05},
                                                        {"mode": "posvel", "seconds": 0.004})
    true = HW.robot_parameters("pendubot")
    plant = true.replace(tl2=6.0)  # the stage's motor on the passive joint (pulses on both joints)
    sensing = Disturbances(measurement_noise=MeasurementNoise(0.05, "vel"), responsiveness=Responsiveness(1.0),
                           delay=Delay(0.004, "posvel"))
    quiet = Disturbances(responsiveness=Responsiveness(1.0))
    rng = np.random.default_rng(np.random.SeedSequence([ROBOT_ENTROPY, 3], spawn_key=(0, 1)))
    u = np.repeat(trials.u[0], 10, axis=0)

    class Replay:
        def reset(self):
            self.k = 0

        def get_control(self, t, x):
            self.k += 1
            return u[min(self.k - 1, len(u) - 1)]

    cfg = SimConfig(t_final=10.001)
    res = simulate_batch(Replay(), plant, [quiet], [None], config=cfg)
    X = res.X[0]
    k = np.arange(0, 5001, 10)
    delayed = X[np.maximum(k - 2, 0)]
    err = trials.x[0] - delayed
    assert np.array_equal(err[:, :2], np.zeros((501, 2)))  # positions: delayed exactly, no noise
    z = err[:, 2:] / 0.05
    assert abs(z.mean()) < 4.0 / math.sqrt(z.size)  # mean 0 (4 sigma)
    assert abs(z.std() - 1.0) < 4.0 / math.sqrt(2 * z.size)  # sigma 0.05 rad/s
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 4.0 / math.sqrt(len(z))  # independent components
    assert abs(np.corrcoef(z[1:, 0], z[:-1, 0])[0, 1]) < 4.0 / math.sqrt(len(z))  # and steps
    # and the noise is the stage's stream of this robot's trial 0: the whole trial again, as the robot runs it
    again = simulate_batch(Replay(), plant, [sensing], [rng], config=cfg)
    assert np.array_equal(again.X_meas[0][::10], trials.x[0])


def test_a_batched_trial_equals_single_trials():
    batched = Robot("hw", "pendubot", seed=4).run(feedback, 1.5, n=3, pulses=True)
    single = Robot("hw", "pendubot", seed=4)
    runs = [single.run(feedback, 1.5, pulses=True) for _ in range(3)]
    assert [r.first for r in runs] == [0, 1, 2]
    for i, r in enumerate(runs):
        assert np.array_equal(r.x[0], batched.x[i]) and np.array_equal(r.u[0], batched.u[i])
    assert not np.array_equal(batched.x[0], batched.x[1])  # each trial its own noise and pulses


def test_pulses_act_only_when_asked_and_seeds_repeat():
    a = Robot("hw", "pendubot", seed=5).run(zero, 10.0)
    b = Robot("hw", "pendubot", seed=5).run(zero, 10.0)
    c = Robot("hw", "pendubot", seed=5).run(zero, 10.0, pulses=True)
    assert np.array_equal(a.x, b.x)
    assert np.abs(a.x[0, :, :2]).max() == 0.0  # at rest, no one pushing: it stays down (friction)
    assert np.abs(c.x[0, :, :2]).max() > 0.01  # the stage's pulses (0.2-0.5 Nm) move it
    with pytest.raises(RobotError, match="has no torque pulses"):
        Robot("v2", "pendubot").run(zero, 1.0, pulses=True)


def test_the_robot_exposes_only_what_a_user_knows():
    robot = Robot("hw", "acrobot")
    assert robot.design == HW.controller_parameters("acrobot")
    assert (robot.design.Ir, robot.design.cf1, robot.design.cf2, robot.design.b1) == (0.0, 0.0, 0.0, 0.0)
    assert robot.design != HW.robot_parameters("acrobot")
    assert robot.torque_limit == (0.5, 6.0) and robot.control_dt == pytest.approx(0.02)
    assert robot.x0 == (0.0, 0.0, 0.0, 0.0) and robot.task_seconds == 10.0
    public = {k for k in vars(robot) if not k.startswith("_")}
    assert public == {"robot", "stage_name", "stage_sha256", "design", "control_dt", "x0", "goal", "task_seconds",
                      "seed", "budget_s", "log", "torque_limit"}


def test_the_seal_lets_only_the_robot_build_the_true_plant():
    with sealed_plant():
        robot = Robot("hw", "pendubot", budget_s=1.0)
        robot.run(zero, 0.5)
        assert HW.controller_parameters("pendubot") == robot.design  # the design model is known
        assert load_stage("v2").robot_parameters("pendubot").cf1 == 0.0  # nothing hidden on v2
        with pytest.raises(TruePlantAccess, match="true pendubot plant of stage 'hw' was built outside the robot"):
            HW.robot_parameters("pendubot")
        from scoring.hw import evaluate_hw

        with pytest.raises(TruePlantAccess):
            evaluate_hw("lqr", "pendubot", n_experiments=1)  # an uncounted evaluation on the true plant
    assert HW.robot_parameters("pendubot").cf2 == 0.12  # unsealed again


@pytest.mark.parametrize("kwargs, message", [
    ({"budget_s": 0.0}, "budget must be a positive number"),
    ({"budget_s": -5}, "budget must be a positive number"),
    ({"control_dt": 0.003}, "multiple of the stage's step"),
    ({"robot": "cartpole"}, "has no robot 'cartpole'"),
    ({"stage": "v3"}, "a robot needs a stage of kind v2 or hw"),
])
def test_bad_robots_are_one_line_errors(kwargs, message):
    args = {"stage": "hw", "robot": "pendubot", **kwargs}
    with pytest.raises(RobotError, match=message) as err:
        Robot(args.pop("stage"), args.pop("robot"), **args)
    assert "\n" not in str(err.value)


def test_bad_trials_and_failing_policies():
    robot = Robot("hw", "pendubot", budget_s=5.0)
    with pytest.raises(RobotError, match="multiple of the control period"):
        robot.run(zero, 0.03)
    with pytest.raises(RobotError, match="positive integer"):
        robot.run(zero, 1.0, n=0)
    assert robot.used_s == 0.0
    with pytest.raises(RobotError, match=r"trial 0 failed \(its 1 s are counted\).*shape \(1, 4\)"):
        robot.run(lambda t, X: np.zeros((1, 4)), 1.0)
    with pytest.raises(RobotError, match="non-finite torque at t = 0.100 s"):
        robot.run(lambda t, X: np.full((len(X), 2), np.nan if t > 0.09 else 0.0), 1.0)
    assert robot.used_s == pytest.approx(2.0) and robot.n_trials == 2


@pytest.mark.parametrize("robot, passive", [("pendubot", 1), ("acrobot", 0)])
def test_the_hw_robot_lends_the_controllers_its_passive_motor(robot, passive):
    """[fact] (benchmark.md E.6, mcpilco.md section 3): on the real robot the passive joint's motor may apply 0.5 Nm
    (the IROS-2024 MC-PILCO policies commanded it up to 0.50 Nm); the stage gives the controllers the same. With it
    even the design model's LQR (two inputs, the passive one clipped) holds the top against the stage's pulses,
    which the same LQR on the active joint alone does not (measured 10/10 and 0/10 on both robots;
    docs/notebook/2026-12-24-hw-passive-motor.md)."""
    from controllers.lqr import LQRController
    from scoring.hw import experiment_disturbances

    assert HW.hw["controller_passive_limit"] == 0.5
    assert Robot("hw", robot).torque_limit[passive] == 0.5
    design, true = HW.controller_parameters(robot), HW.robot_parameters(robot)
    key = f"tl{passive + 1}"
    plant = true.replace(**{key: 6.0})  # both motors, as the stage's experiments
    dists, rngs = experiment_disturbances(HW, 0, 10)
    cfg = SimConfig(x0=(math.pi, 0.0, 0.0, 0.0))
    held = {}
    for limit in (0.0, 0.5):
        ctrl = LQRController(design.replace(**{key: limit}), [0.97, 0.93, 0.39, 0.26], [0.11, 0.11])
        X = simulate_batch(ctrl, plant, dists, rngs, config=cfg).X
        height = -true.l1 * np.cos(X[:, -2, 0]) - true.l2 * np.cos(X[:, -2, 0] + X[:, -2, 1])
        held[limit] = int((height > 0.9 * (true.l1 + true.l2)).sum())
    assert held[0.5] >= 9 and held[0.0] <= 2, held


def test_the_plant_families_are_stored_as_drawn_and_in_the_range_of_real_builds():
    """benchmarks/plants.py: the stored stage files are the seed's draws, valid hw-kind stages, two disjoint
    families of at least 6 builds in the issue's ranges with I >= m r^2; the held-out files carry the rule."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("plants", Path(__file__).resolve().parents[1] / "benchmarks" / "plants.py")
    plants = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plants)

    assert plants.main(["--check"]) == 0
    builds = plants.families()
    assert {k: len(v) for k, v in builds.items()} == {"validation": 6, "heldout": 6}
    seen = set()
    for fam, paths in ((f, plants.stored_paths(f)) for f in plants.FAMILIES):
        assert len(paths) == 6
        for path in paths:
            stage = load_stage(path)
            assert stage.kind == "hw" and stage.hw == HW.hw  # the hw stage's experiments, sensing and rules
            for robot in ("pendubot", "acrobot"):
                true, design = stage.robot_parameters(robot), stage.controller_parameters(robot)
                assert (design.cf1, design.cf2, design.b1, design.b2, design.Ir) == (0.0,) * 5
                assert (design.m1, design.l1, design.I2) == (true.m1, true.l1, true.I2)
            p = stage.robot_parameters("pendubot")
            for i in (1, 2):
                m, length, r, inertia = (getattr(p, f"{k}{i}") for k in ("m", "l", "r", "I"))
                assert 0.3 <= m <= 0.9 and 0.2 <= length <= 0.4 and 0.7 * length <= r <= length + 1e-9
                assert inertia >= m * r * r and 0.0 <= getattr(p, f"cf{i}") <= 0.2 and 0.0 <= getattr(p, f"b{i}") <= 0.05
            assert 3e-5 <= p.Ir <= 1e-4 and p.gr == 6.0
            key = (p.m1, p.m2, p.l1, p.l2)
            assert key not in seen
            seen.add(key)
            header = path.read_text().splitlines()[0]
            assert ("HELD-OUT" in header) == (fam == "heldout")
    assert "No setting of any controller or learner may" in plants.stored_paths("heldout")[0].read_text()
