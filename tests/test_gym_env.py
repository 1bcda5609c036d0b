import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from controllers.base import OpenLoopController
from scoring.gym_env import DoublePendulumEnv
from simulator.simulate import simulate
from simulator.stage import load_stage


def test_env_checker_passes_with_the_render_check():
    from gymnasium.utils.env_checker import check_env

    check_env(DoublePendulumEnv("acrobot", render_mode="rgb_array"))
    check_env(DoublePendulumEnv("pendubot"))


def test_registered_ids_and_rgb_array_rendering():
    from gymnasium.utils.env_checker import check_env

    from scoring.gym_env import ENV_IDS

    assert ENV_IDS == ["dpbench/Pendubot-v0", "dpbench/Acrobot-v0"]
    env = gym.make("dpbench/Pendubot-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (500, 500, 3) and frame.dtype == np.uint8 and frame.min() < frame.max()
    for _ in range(300):
        env.step(np.array([1.0]))
    assert not np.array_equal(env.render(), frame)  # the links moved
    acro = gym.make("scoring.gym_env:dpbench/Acrobot-v0")
    assert acro.unwrapped.joint == 1 and acro.unwrapped.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        DoublePendulumEnv("pendubot", render_mode="human")


def test_env_matches_simulator_bitwise():
    env = DoublePendulumEnv("pendubot")
    obs, _ = env.reset(seed=0)
    u = lambda t: 1.5 * np.sin(2 * np.pi * 0.7 * t)
    for k in range(500):
        obs, r, term, _trunc, _info = env.step(np.array([u(env.times[k])]))
        assert not term and np.isfinite(r)
    p = load_stage("v2").robot_parameters("pendubot")
    from simulator.simulate import SimConfig

    traj = simulate(OpenLoopController(lambda t: np.array([u(t), 0.0])), p, config=SimConfig(t_final=0.999))
    np.testing.assert_array_equal(obs, traj.X[500])


def test_truncates_after_10_s():
    env = DoublePendulumEnv("pendubot")
    env.reset(seed=1)
    steps = 0
    while True:
        _, _, _, trunc, _ = env.step(np.zeros(1))
        steps += 1
        if trunc:
            break
    assert steps == 5000


@pytest.mark.parametrize("action", [[np.nan], [np.inf], [1.0, 2.0], [], "x", [1 + 2j], None])
def test_a_bad_action_is_refused_and_the_state_stays_finite(action):
    """Issue 33: a NaN, infinite, complex, string, empty or two-element action is gymnasium's InvalidAction (the
    state is not touched: it was NaN for good before), not an IndexError or a silent first element."""
    env = gym.make("dpbench/Pendubot-v0")
    env.reset(seed=0)
    with pytest.raises(gym.error.InvalidAction, match="one finite real number"):
        env.step(action)
    obs2, *_ = env.step(np.array([0.0]))
    assert np.isfinite(obs2).all()


def test_step_after_the_last_step_needs_a_reset():
    env = DoublePendulumEnv("acrobot")
    with pytest.raises(gym.error.ResetNeeded):
        env.step([0.0])  # before reset
    env.reset(seed=0)
    n, truncated = 0, False
    while not truncated:
        *_, truncated, info = env.step([0.0])
        n += 1
    assert n == len(env.times) - 1 and "score" in info
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step([0.0])
    env.reset(seed=0)
    env.step([0.0])  # a reset starts a new episode


@pytest.mark.parametrize("x0", [[0.0, 0.0], [np.nan, 0, 0, 0], "up"])
def test_a_bad_start_state_is_a_one_line_error(x0):
    env = DoublePendulumEnv("pendubot")
    with pytest.raises(ValueError, match="x0 must be") as err:
        env.reset(seed=0, options={"x0": x0})
    assert len(str(err.value).splitlines()) == 1
