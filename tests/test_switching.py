"""SwitchingController semantics (reference CombinedController, baselines.md D.1) and its conditions."""

import numpy as np
import pytest

from controllers.base import BatchController, LinearFeedback
from controllers.lqr import GOAL, LQRController
from controllers.switching import SwitchingController, epsilon_box, in_region, wrap_top
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage


class Const(BatchController):
    """Constant torque; records what it was called with."""

    def __init__(self, value, supports_active=False):
        self.value = np.asarray(value, dtype=float)
        self.supports_active = supports_active
        self.calls = []

    def reset_batch(self, n):
        self.calls = []

    def get_control_batch(self, t, X, active=None):
        self.calls.append((t, len(X), None if active is None else np.array(active)))
        return np.broadcast_to(self.value, (len(X), 2)).copy()


class Counter:
    """A plain (non-batch) stateful controller: outputs its call count."""

    def __init__(self):
        self.k = 0

    def reset(self):
        self.k = 0

    def get_control(self, t, x):
        self.k += 1
        return np.array([float(self.k), 0.0])


def above(level):
    return lambda t, X: X[:, 0] > level


def below(level):
    return lambda t, X: X[:, 0] < level


def test_flips_on_inactive_condition_before_computing():
    c = SwitchingController(Const([1, 0]), Const([2, 0]), above(1.0))
    c.reset_batch(1)
    out = [
        c.get_control_batch(0.1 * k, np.array([[q, 0, 0, 0]]))[0, 0] for k, q in enumerate([0, 0.5, 1.5, 0.2])
    ]
    # the step where the condition first holds already uses the second controller; never back (to_first=None)
    assert out == [1.0, 1.0, 2.0, 2.0]
    assert c.switch_times[0] == pytest.approx(0.2)


def test_switches_back_with_to_first_and_keeps_first_switch_time():
    c = SwitchingController(Const([1, 0]), Const([2, 0]), above(1.0), to_first=below(-1.0))
    c.reset_batch(1)
    qs = [1.5, 0.0, -1.5, 0.0, 1.2, -2.0]
    out = [c.get_control_batch(float(k), np.array([[q, 0, 0, 0]]))[0, 0] for k, q in enumerate(qs)]
    assert out == [2.0, 2.0, 1.0, 1.0, 2.0, 1.0]
    assert c.switch_times[0] == 0.0


def test_only_the_inactive_condition_is_checked():
    """A run on `second` ignores `to_second`; a run on `first` ignores `to_first` (both true here)."""

    def always(t, X):
        return np.ones(len(X), dtype=bool)

    c = SwitchingController(Const([1, 0]), Const([2, 0]), always, to_first=always)
    c.reset_batch(1)
    out = [c.get_control_batch(float(k), np.zeros((1, 4)))[0, 0] for k in range(4)]
    assert out == [2.0, 1.0, 2.0, 1.0]


def test_per_run_flags_masks_and_reset():
    first, second = Const([1, 0], supports_active=True), Const([2, 0])
    c = SwitchingController(first, second, above(1.0))
    c.reset_batch(3)
    X = np.zeros((3, 4))
    X[1, 0] = 2.0
    u = c.get_control_batch(0.0, X)
    np.testing.assert_array_equal(u[:, 0], [1, 2, 1])
    X[2, 0] = 3.0
    X[1, 0] = 0.0
    u = c.get_control_batch(0.002, X)
    np.testing.assert_array_equal(u[:, 0], [1, 2, 2])
    np.testing.assert_array_equal(c.switch_times, [np.nan, 0.0, 0.002])
    # first supports the mask: it is told which runs use it; second is called on the whole batch
    np.testing.assert_array_equal(first.calls[0][2], [True, False, True])
    np.testing.assert_array_equal(first.calls[1][2], [True, False, False])
    assert [call[2] for call in second.calls] == [None, None] and second.calls[0][1] == 3
    c.reset_batch(2)
    assert not c.active_second.any() and np.isnan(c.switch_times).all() and first.calls == []
    np.testing.assert_array_equal(c.get_control_batch(0.0, np.zeros((2, 4)))[:, 0], [1, 1])


def test_plain_sub_controllers_are_wrapped_and_keep_ticking():
    c = SwitchingController(Counter(), Const([-1, 0]), lambda t, X: np.array([t >= 2.0, False]))
    c.reset_batch(2)
    u = [c.get_control_batch(float(k), np.zeros((2, 4)))[:, 0] for k in range(4)]
    np.testing.assert_array_equal(np.array(u), [[1, 1], [2, 2], [-1, 3], [-1, 4]])
    c.reset_batch(2)
    np.testing.assert_array_equal(c.get_control_batch(0.0, np.zeros((2, 4)))[:, 0], [1, 1])
    single = SwitchingController(Counter(), Const([-1, 0]), lambda t, X: np.zeros(len(X), bool))
    single.reset()
    assert [single.get_control(0.0, np.zeros(4))[0] for _ in range(3)] == [1.0, 2.0, 3.0]


def test_epsilon_box_and_in_region_conditions():
    box = epsilon_box(GOAL, [0.05, 0.05, 0.1, 0.1])
    X = np.array(
        [
            [np.pi + 0.04, -0.04, 0.09, -0.09],  # inside
            [np.pi + 0.04 + 2 * np.pi, -0.04 - 2 * np.pi, 0.09, -0.09],  # inside after wrapping
            [np.pi + 0.05, 0.0, 0.0, 0.1],  # on the boundary: <= 0 holds
            [np.pi + 0.06, 0.0, 0.0, 0.0],
            [np.pi, 0.0, 0.0, 0.11],
            [-np.pi, 0.0, 0.0, 0.0],  # q1 = -pi wraps to pi
        ]
    )
    np.testing.assert_array_equal(box(0.0, X), [True, True, True, False, False, True])
    np.testing.assert_allclose(wrap_top(X[1:2]), X[0:1], atol=1e-12)
    S = np.diag([1.0, 2.0, 3.0, 4.0])
    region = in_region(S, 0.01, GOAL)
    Y = np.array(
        [[np.pi + 0.09, 0, 0, 0], [np.pi + 0.11, 0, 0, 0], [3 * np.pi, 0.07, 0, 0], [np.pi, 0, 0, 0.05]]
    )
    np.testing.assert_array_equal(region(0.0, Y), [True, False, True, False])


def test_lqr_pair_batch_equals_single_bitwise_in_simulation():
    """Switch from a weak linear feedback to the LQR when near the top: a batch of runs with different
    plants gives exactly the single runs, and the runs switch at their own times."""
    stage = load_stage("v2")
    p = stage.robot_parameters("pendubot")
    lqr = LQRController(p, np.diag([0.97, 0.93, 0.39, 0.26]), np.diag([0.11, 0.11]))
    weak = LinearFeedback(0.3 * lqr.K, np.array(GOAL))
    config = SimConfig(t_final=2.0, x0=(np.pi - 0.1, 0.1, 0.0, 0.0))
    plants = [p, p.replace(m2=0.9 * p.m2), p.replace(I1=1.1 * p.I1)]
    c = SwitchingController(weak, lqr, epsilon_box(GOAL, [0.05, 0.05, 0.1, 0.1]))
    batch = simulate_batch(c, plants, config=config)
    times = c.switch_times.copy()
    assert np.isfinite(times).all() and len(set(times.tolist())) > 1
    for i, pi in enumerate(plants):
        single = simulate(c, pi, config=config)
        np.testing.assert_array_equal(single.X, batch.X[i])
        np.testing.assert_array_equal(single.U, batch.U[i])
        assert c.switch_times[0] == times[i]
