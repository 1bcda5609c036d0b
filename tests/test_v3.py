"""Stage v3: the batched reset wrapper against an independent slow implementation written from stages.md V3.2
(a plain per-step loop driving the same plant step), batch invariance, seeding, and the uptime score."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.registry import make_controller
from scoring.v3 import (
    evaluate_v3,
    recovery,
    recovery_summary,
    recovery_text,
    score_v3,
    simulate_v3,
    swingup_count,
    uptime,
)
from simulator import plant
from simulator.controller import BatchController, pause_kind
from simulator.integrators import rk4_step
from simulator.stage import load_stage

STAGE = load_stage("v3")
STAGE_FILE = Path(__file__).resolve().parents[1] / "simulator" / "stages" / "v3.yml"


def slow_v3(controller, robot: str, seed: int, repetition: int = 0):
    """Stage v3, one run, step by step (stages.md V3.1-V3.2 and benchmark.md B.2), independent of scoring.v3_resets."""
    robot_params = STAGE.robot_parameters(robot)
    sim_params = robot_params.replace(tl1=6.0, tl2=6.0)
    c = plant.constants(sim_params)
    passive = 1 if robot == "pendubot" else 0
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(repetition,)))
    targets = rng.uniform(0.0, 2 * np.pi, (10 * 15 + 1, 4)) - np.pi
    targets[:, 2:] = targets[:, 2:] * 0.0
    reset_times = np.linspace(60 / 16, 60 - 60 / 16, 15) + 2 * (rng.random(15) - 0.5)
    reset_times = np.append(reset_times, np.inf)
    kp, ki, kd, dt_pid = 10.0, 0.1, 1.0, 0.001

    def f(x, u):
        a1, a2 = plant.accelerations(x[0], x[1], x[2], x[3], u[0], u[1], c)
        return np.array([x[2], x[3], a1, a2])

    def gravity(q1, q2):
        # the plant's own G (like the plant step, shared): the written-out A.2 formula rounds differently (checked
        # against it below), and over 60 s the motion amplifies a 2e-16 difference in one reset to 2e-8
        return plant.gravity_vector(np.array([q1, q2, 0.0, 0.0]), sim_params)

    controller.reset()
    resetting, timer, counter, last_t = False, 0.0, 0, 0.0
    goal = np.zeros(4)
    errors1, errors2 = [], []
    intervals = []
    x = np.zeros(4)
    t = 0.0
    X = [x]
    u_last = np.zeros(2)
    while t < 60.0:
        if t >= reset_times[counter] and not resetting:
            resetting, goal, timer = True, targets[counter], 0.0
            intervals.append([t, np.inf, counter])
            counter += 1
        if timer > 0.2 and resetting:
            resetting = False
            intervals[-1][1] = t
        if resetting:
            e1, e2 = goal[0] - x[0], goal[1] - x[1]
            errors1.append(e1)
            errors2.append(e2)
            u = []
            for e, errs in ((e1, errors1), (e2, errors2)):
                d = kd * (errs[-1] - errs[-2]) / dt_pid if len(errs) > 2 else 0.0
                u.append(np.clip(kp * e + ki * np.sum(np.asarray(errs)) * dt_pid + d, -6.0, 6.0))
            u = np.array(u) - gravity(x[0], x[1])
            timer += t - last_t
        else:
            u = np.array(controller.get_control(t, x.copy()), dtype=float)
            u[passive] = 0.0  # the stage's controller_passive_limit
        last_t = t
        nu = np.clip(u_last + 1.0 * (u - u_last), -6.0, 6.0)  # B.2: responsiveness 1, no noise, clip to [6, 6]
        x = rk4_step(f, x, nu, 0.002)
        X.append(x)
        u_last = nu
        t += 0.002
    return np.array(X), reset_times, targets, [tuple(iv) for iv in intervals]


@pytest.mark.parametrize("name,robot,seed", [("tvlqr", "pendubot", 3), ("mcpilco", "pendubot", 0),
                                             ("mcpilco", "acrobot", 1)])
def test_batched_wrapper_equals_an_independent_slow_implementation(name, robot, seed):
    run = simulate_v3(name, robot, seeds=(seed,), repetitions=1)
    X_slow, times, targets, intervals = slow_v3(make_controller(name, robot, stage="v3"), robot, seed)
    np.testing.assert_array_equal(run.schedules[0].times, times)
    np.testing.assert_array_equal(run.schedules[0].targets, targets)
    assert run.intervals[0] == intervals and len(intervals) == 15
    assert run.result.X.shape[1] == len(X_slow) == 30001
    err = np.max(np.abs(run.result.X[0] - X_slow))
    assert err <= 1e-9, err


def test_the_compensated_gravity_is_that_of_a2():
    p = STAGE.robot_parameters("pendubot").replace(tl2=6.0)
    for q1, q2 in np.random.default_rng(0).uniform(-7, 7, (50, 2)):
        g = [-p.m1 * p.g * p.r1 * np.sin(q1) - p.m2 * p.g * (p.l1 * np.sin(q1) + p.r2 * np.sin(q1 + q2)),
             -p.m2 * p.g * p.r2 * np.sin(q1 + q2)]
        np.testing.assert_allclose(plant.gravity_vector(np.array([q1, q2, 0.0, 0.0]), p), g, rtol=0, atol=1e-14)


def test_a_run_in_a_batch_equals_the_run_alone_and_seeds_multiply():
    alone = simulate_v3("mcpilco", "pendubot", seeds=(5,), repetitions=1)
    batch = simulate_v3("mcpilco", "pendubot", seeds=(4, 5), repetitions=2)
    assert batch.seeds == [4, 4, 5, 5] and batch.repetitions == [0, 1, 0, 1]
    np.testing.assert_array_equal(batch.result.X[2], alone.result.X[0])
    assert batch.intervals[2] == alone.intervals[0]
    assert not np.array_equal(batch.result.X[0], batch.result.X[1])  # other repetitions, other resets


class CountingPlain:
    """A stateful plain controller: a torque that depends on how often it was called (tests the per-run path)."""

    def reset(self):
        self.calls = 0

    def get_control(self, t, x):
        self.calls += 1
        return np.array([0.5 * np.sin(0.01 * self.calls) - 0.3 * x[2], 0.0])


def test_a_plain_stateful_controller_is_paused_per_run_while_resetting():
    alone = simulate_v3(CountingPlain(), "pendubot", seeds=(2,), repetitions=1)
    batch = simulate_v3(CountingPlain(), "pendubot", seeds=(1, 2), repetitions=1)
    np.testing.assert_array_equal(batch.result.X[1], alone.result.X[0])
    steps = alone.result.X.shape[1] - 1
    assert alone.in_reset[0].sum() == sum(round((b - a) / 0.002) for a, b, _ in alone.intervals[0])
    # the controller was called exactly on the steps outside the resets
    ctrl = CountingPlain()
    X_slow, *_ = slow_v3(ctrl, "pendubot", 2)
    assert ctrl.calls == steps - alone.in_reset[0].sum()
    assert np.max(np.abs(X_slow - alone.result.X[0])) <= 1e-9


class MaskedCounter(BatchController):
    """A stateful batch controller that declares it honours ``active`` (pause kind ``masked``): its torque depends
    on how often each run's row was used."""

    supports_active = True
    pause_kind = "masked"

    def reset_batch(self, n):
        self.calls = np.zeros(n, dtype=int)

    def get_control_batch(self, t, X, active=None):
        use = np.ones(len(X), dtype=bool) if active is None else active
        self.calls[use] += 1
        u = np.zeros((len(X), 2))
        u[:, 0] = 0.5 * np.sin(0.01 * self.calls) - 0.3 * X[:, 2]
        return u


def test_the_reset_wrapper_asks_the_controller_how_its_runs_pause():
    """scoring.v3_resets knows no controller class: a controller of pause kind ``masked`` is stepped as one batch
    (its rows counted only outside their resets), one without a kind gets a copy per run; the runs are the same."""
    masked = MaskedCounter()
    batch = simulate_v3(masked, "pendubot", seeds=(1, 2), repetitions=1)
    steps = batch.result.X.shape[1] - 1
    np.testing.assert_array_equal(masked.calls, steps - batch.in_reset.sum(axis=1))
    undeclared = MaskedCounter()
    undeclared.pause_kind = None
    per_run = simulate_v3(undeclared, "pendubot", seeds=(1, 2), repetitions=1)
    assert not hasattr(undeclared, "calls")  # never stepped itself: its copies were
    np.testing.assert_array_equal(per_run.result.X, batch.result.X)
    assert per_run.intervals == batch.intervals
    assert pause_kind(make_controller("tvlqr", "pendubot", stage="v3")) == "switch"
    assert pause_kind(make_controller("ilqr_mpc", "pendubot", stage="v3")) is None


def test_reset_schedule_follows_the_stage_file():
    run = simulate_v3("lqr", "pendubot", seeds=(0,), repetitions=1)
    times = run.schedules[0].times
    assert len(times) == 16 and np.isinf(times[-1])
    base = np.linspace(60 / 16, 60 - 60 / 16, 15)
    assert np.all(np.abs(times[:-1] - base) <= 1.0)
    assert run.schedules[0].targets.shape == (151, 4) and not run.schedules[0].targets[:, 2:].any()
    for (a, b, k), t in zip(run.intervals[0], times):
        assert a >= t and a - t < 0.002 and 0.2 < b - a <= 0.2 + 0.0041


def test_uptime_and_swingup_count():
    T = np.arange(0, 10, 0.5)  # 20 samples
    up = np.zeros(20, dtype=bool)
    up[[2, 3, 4]] = True  # rising at 1.0
    up[6] = True  # rising at 3.0 (2 s later: counts)
    up[8] = True  # rising at 4.0 (1 s later: counts, deadtime 1 s is inclusive)
    up[9] = False
    up[10] = True  # rising at 5.0
    up[11] = False
    up[12] = True  # rising at 6.0
    assert uptime(T, up) == pytest.approx(0.5 * up.sum())
    assert swingup_count(T, up, 1.0) == 5
    assert swingup_count(T, up, 1.5) == 3  # 1.0, 3.0, 5.0
    assert swingup_count(T, np.zeros(20, dtype=bool), 1.0) == 0


def test_recovery_segments_on_a_hand_made_run():
    T = 0.5 * np.arange(21)  # 0 .. 10 s
    up = np.zeros(21, dtype=bool)
    up[[2, 3, 4]] = True  # segment [0, 3): up at 1.0 s, then up, up, down -> hold 3 / 5
    up[7] = True  # 3.5 s, inside the reset [3, 4): not in any segment
    up[[12, 13, 15]] = True  # segment [4, 7): first up at 6.0 -> recovery 2.0, hold 2 / 2; 7.5 is in a reset
    # segment [8, 10]: never up
    intervals = [(3.0, 4.0, 0), (7.0, 8.0, 1)]
    rows = recovery(T, up, intervals)
    assert [(r["start"], r["end"]) for r in rows] == [(0.0, 3.0), (4.0, 7.0), (8.0, 10.0)]
    assert rows[0]["recovery"] == 1.0 and rows[0]["hold"] == pytest.approx(3 / 4)  # samples 1.0 .. 2.5
    assert rows[1]["recovery"] == 2.0 and rows[1]["hold"] == 1.0
    assert rows[2]["recovery"] is None and rows[2]["hold"] is None
    s = recovery_summary(rows)
    assert s == {"recovery_median": 1.5, "never_up_fraction": pytest.approx(1 / 3), "hold_mean": pytest.approx(7 / 8)}
    assert recovery_text(s) == "up after 1.50 s (median), 33 % of segments never up, 88 % up once up"
    none = recovery_summary(recovery(T, np.zeros(21, dtype=bool), intervals))
    assert none == {"recovery_median": None, "never_up_fraction": 1.0, "hold_mean": None}
    assert recovery_text({}) == "–"


def test_evaluate_v3_scores_and_writes_its_plots(tmp_path):
    s = evaluate_v3("tvlqr", "acrobot", seeds=(0,), repetitions=2, out=tmp_path)
    assert s["stage"] == "v3" and s["stage_sha256"] == STAGE.sha256 and s["controller_passive_limit"] == 0.0
    assert len(s["runs"]) == 2 and 0.0 <= s["score_mean"] <= 1.0
    assert s["score_mean"] == pytest.approx(np.mean([r["score"] for r in s["runs"]]))
    assert all(r["score"] == pytest.approx(r["uptime"] / 60.0) for r in s["runs"])
    assert 0.0 < s["recovery_median"] < 4.0 and 0.0 <= s["never_up_fraction"] < 1.0 and 0.0 < s["hold_mean"] <= 1.0
    for name in ("v3_runs.csv", "trajectory.csv", "v3_timeseries.png", "v3_uptime.png", "swingup.gif"):
        assert (tmp_path / name).stat().st_size > 0, name


class PassiveAsking(CountingPlain):
    """Asks for 1 Nm on the passive joint of the pendubot."""

    def get_control(self, t, x):
        return np.array([super().get_control(t, x)[0], 1.0])


def test_the_controllers_passive_limit_and_the_schedule_come_from_the_stage_file(tmp_path):
    import yaml

    raw = yaml.safe_load(STAGE_FILE.read_text())
    raw.update(name="short", t_final=10.0)
    raw["v3"].update(n_resets=2, repetitions=1)
    runs = {}
    for limit in (0.0, 6.0):
        raw["v3"]["controller_passive_limit"] = limit
        path = tmp_path / f"short_{limit:g}.yml"
        path.write_text(yaml.safe_dump(raw))
        runs[limit] = simulate_v3(PassiveAsking(), "pendubot", stage=str(path))
    for limit, run in runs.items():
        assert len(run.intervals[0]) == 2 and run.result.X.shape[1] == 5001
        outside = ~run.in_reset[0]
        np.testing.assert_allclose(run.result.U[0, outside, 1], min(limit, 1.0), rtol=0, atol=1e-12)  # 0 or 1 Nm
    np.testing.assert_array_equal(runs[0.0].schedules[0].times, runs[6.0].schedules[0].times)
    s = score_v3(runs[0.0])
    assert s["stage"] == "short" and s["controller_passive_limit"] == 0.0 and s["repetitions"] == 1


class FailsInRunOne:
    """A plain controller whose copy in the second run raises after 1 s (its copies count their calls)."""

    made = 0

    def __init__(self):
        self.index = None

    def __deepcopy__(self, memo):
        twin = FailsInRunOne()
        twin.index = FailsInRunOne.made
        FailsInRunOne.made += 1
        return twin

    def get_control(self, t, x):
        if self.index == 1 and t > 1.0:
            raise RuntimeError("boom")
        return np.zeros(2)


def test_a_fault_in_one_runs_controller_fails_only_that_run():
    FailsInRunOne.made = 0
    run = simulate_v3(FailsInRunOne(), "pendubot", seeds=(0,), repetitions=3)
    assert run.result.failure[0] is None and run.result.failure[2] is None
    assert "RuntimeError: boom" in run.result.failure[1] and run.result.failure[1].startswith("t=1.0")
    s = score_v3(run)
    assert s["n_failed"] == 1 and s["runs"][1]["score"] == 0.0 and s["runs"][1]["failure"]
