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
