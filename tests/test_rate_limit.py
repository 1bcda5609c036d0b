"""The torque rate limit (controllers/rate_limit.py) and its use in the MC-PILCO deployment."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.base import BatchController, OpenLoopController
from controllers.rate_limit import RateLimited
from controllers.registry import make_controller
from controllers.switching import SwitchingController
from scoring.v3 import simulate_v3
from simulator.controller import pause_kind
from tests.test_v3 import slow_v3


class Steps(BatchController):
    """Torque 0 until step 3, then 1.0 on joint 0 and -0.35 on joint 1 (a jump)."""

    def reset_batch(self, n):
        self.k = 0
        self.n = n

    def get_control_batch(self, t, X):
        u = np.zeros((len(X), 2)) if self.k < 3 else np.tile([1.0, -0.35], (len(X), 1))
        self.k += 1
        return u


def run(ctrl, n_steps, n=1, active=None):
    ctrl.reset_batch(n)
    X = np.zeros((n, 4))
    return np.array([ctrl.get_control_batch(0.002 * k, X, active=active) for k in range(n_steps)])


def test_a_jump_becomes_a_ramp_of_the_given_step():
    u = run(RateLimited(Steps(), 0.25), 10)[:, 0]
    np.testing.assert_allclose(u[:, 0], [0, 0, 0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(u[:, 1], [0, 0, 0, -0.25, -0.35, -0.35, -0.35, -0.35, -0.35, -0.35])
    assert np.max(np.abs(np.diff(u, axis=0))) <= 0.25 + 1e-15


def test_rows_outside_active_keep_their_last_output():
    ctrl = RateLimited(Steps(), 0.25)
    ctrl.reset_batch(2)
    X = np.zeros((2, 4))
    for k in range(5):
        ctrl.get_control_batch(0.0, X, active=np.array([True, k < 4]))
    np.testing.assert_allclose(ctrl.last[:, 0], [0.5, 0.25])  # row 1 paused at its 4th step


def switch_at(k: int, second_value: float) -> SwitchingController:
    first = OpenLoopController(lambda t: np.zeros(2))
    second = OpenLoopController(lambda t: np.array([second_value, 0.0]))
    return SwitchingController(first, second, lambda t, X: np.full(len(X), t >= 0.002 * k - 1e-12))


@pytest.mark.parametrize("second_steps,expected", [
    (None, [0, 0, 1, 2, 3, 4, 5, 5]),   # limited on every step
    (0, [0, 0, 5, 5, 5, 5, 5, 5]),      # the second controller never limited
    (2, [0, 0, 1, 2, 5, 5, 5, 5]),      # its first two steps limited, then free
])
def test_the_limit_on_the_second_controller_stops_after_second_steps(second_steps, expected):
    u = run(RateLimited(switch_at(2, 5.0), 1.0, second_steps), 8)[:, 0, 0]
    np.testing.assert_allclose(u, expected)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="positive"):
        RateLimited(Steps(), 0.0)
    with pytest.raises(ValueError, match="whole number"):
        RateLimited(switch_at(1, 1.0), 0.1, -1)
    with pytest.raises(TypeError, match="switching"):
        RateLimited(Steps(), 0.1, 3)


def test_the_deployment_without_a_limit_is_the_plain_switching_controller():
    from controllers.mcpilco.deployment import deploy
    from controllers.mcpilco.deployment.fused import FusedDeployment
    from controllers.registry import controller_config
    from controllers.velocity_estimate import VelocityFromPositions
    from simulator.stage import load_stage

    RAW = {"velocity_from_positions": None}  # the measured velocities: the controller inside the estimate's wrapper
    shipped = make_controller("mcpilco", "pendubot")
    assert type(shipped) is VelocityFromPositions and type(shipped.inner) is FusedDeployment
    plain = make_controller("mcpilco", "pendubot", overrides={"rate_limit": None, **RAW})
    assert type(plain) is FusedDeployment and plain.rate_step is None
    limited = make_controller("mcpilco", "pendubot", overrides={"rate_limit": 0.1, "rate_limit_lqr_steps": 5, **RAW})
    assert type(limited) is FusedDeployment and limited.rate_step == 0.1 and limited.rate_second_steps == 5
    assert limited.rho == plain.rho and limited.switch_times.shape == (1,)
    alone = make_controller("mcpilco", "pendubot", overrides={"rate_limit": 0.1, "rate_limit_lqr_steps": 5,
                                                               "use_lqr": False, **RAW})
    assert type(alone) is FusedDeployment and alone.second is None and alone.rate_second_steps is None
    # the composed form (deploy.build_composed, the fused step's reference) is built of the general parts
    params, cfg = load_stage("v2").robot_parameters("pendubot"), {**controller_config("mcpilco", "pendubot"), **RAW}
    assert type(deploy.build_composed("pendubot", params, {**cfg, "rate_limit": None})) is SwitchingController
    composed = deploy.build_composed("pendubot", params, {**cfg, "rate_limit": 0.1, "rate_limit_lqr_steps": 5})
    assert type(composed) is RateLimited and composed.second_steps == 5 and composed.rho == plain.rho
    composed = deploy.build_composed("pendubot", params, {**cfg, "rate_limit": 0.1, "rate_limit_lqr_steps": 5,
                                                          "use_lqr": False})
    assert type(composed) is RateLimited and composed.second_steps is None


def test_a_rate_limited_deployment_is_batched_on_v3_and_equals_the_slow_loop():
    overrides = {"rate_limit": 0.1, "rate_limit_lqr_steps": 5}
    ctrl = make_controller("mcpilco", "acrobot", stage="v3", overrides=overrides)
    assert pause_kind(ctrl) == "masked"  # not the per-run fallback
    run_ = simulate_v3(ctrl, "acrobot", seeds=(1,), repetitions=1)
    X_slow, *_ = slow_v3(make_controller("mcpilco", "acrobot", stage="v3", overrides=overrides), "acrobot", 1)
    assert np.max(np.abs(run_.result.X[0] - X_slow)) <= 1e-9


def test_null_turns_a_per_robot_limit_off_but_not_a_non_nullable_option():
    from controllers.registry import ControllerSpecError, check_overrides

    assert check_overrides("mcpilco", ["rate_limit=null"]) == {"rate_limit": None}  # acrobot's 0.2 -> off
    assert make_controller("mcpilco", "acrobot", overrides=["rate_limit=null"]).rate_step is None
    with pytest.raises(ControllerSpecError, match="rho_factor: expected float"):
        check_overrides("mcpilco", ["rho_factor=null"])
