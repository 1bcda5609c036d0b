"""The RL side: every registered env id passes gymnasium's check_env, ``gymnasium.make`` with the module-prefixed
id needs no import, the id's version is gymnasium's (``-v0``), v3 / hw are refused by the env with the way to score
on them, the final step's info carries the episode's score (the same number the harness gives the same policy's
nominal run), and ``scoring.from_policy`` scores a real stable-baselines3 model on every stage."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import scoring
from tests.cli import ROOT, env


def test_make_without_import_and_no_version_warning():
    code = ("import warnings, gymnasium; warnings.simplefilter('error'); "
            "e = gymnasium.make('scoring.gym_env:dpbench/Pendubot-v0', stage='v2'); print(e.spec.version)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env(), capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0 and proc.stdout.strip() == "0", proc.stderr[-2000:]


@pytest.mark.parametrize("env_id", ["dpbench/Pendubot-v0", "dpbench/Acrobot-v0"])
def test_check_env_on_every_id(env_id):
    from gymnasium.utils.env_checker import check_env

    from scoring.gym_env import ENV_IDS

    assert env_id in ENV_IDS
    check_env(gym.make(env_id, render_mode="rgb_array").unwrapped)


@pytest.mark.parametrize("stage", ["v3", "hw"])
def test_stages_without_an_env_say_how_to_score_on_them(stage):
    with pytest.raises(ValueError, match=rf"kind {stage}.*from_policy"):
        gym.make("scoring.gym_env:dpbench/Pendubot-v0", stage=stage)


def _episode(policy, robot="pendubot"):
    e = gym.make(f"scoring.gym_env:dpbench/{robot.capitalize()}-v0")
    obs, _ = e.reset(seed=0)
    infos = []
    while True:
        t = e.unwrapped.times[e.unwrapped.k]  # the time grid of the harness's runs
        obs, _, term, trunc, info = e.step(policy(obs, t))
        infos.append(info)
        if term or trunc:
            return infos


def test_final_info_score_is_the_harness_score_of_the_same_policy():
    from controllers.registry import make_controller

    ctl = make_controller("tvlqr", "pendubot")
    infos = _episode(lambda obs, t: ctl.get_control(t, obs)[:1])
    assert all("score" not in i for i in infos[:-1])
    ev = scoring.evaluate("tvlqr", "pendubot", criteria="performance", progress=False)
    assert infos[-1]["score"] == ev.performance["realai_score"] > 0.5
    assert infos[-1]["performance"]["swingup_success"] == 1


def test_from_policy_plain_function_on_every_stage():
    K = np.array([-10.0, -5.0, -1.0, -1.0])
    policy = scoring.from_policy(lambda obs: np.clip([-(obs - [np.pi, 0, 0, 0]) @ K], -6, 6), "pendubot")
    infos = _episode(lambda obs, t: policy.fn(obs))
    for stage in ("v2", "v3", "hw"):
        ev = scoring.evaluate(policy, "pendubot", stage=stage, progress=False, jobs=1,
                              **({"criteria": "performance"} if stage == "v2" else {"runs": 2}))
        assert ev.kind == stage and ev.score is not None
        if stage == "v2":
            assert ev.performance["realai_score"] == infos[-1]["score"]


@pytest.fixture
def float32_torch():
    """stable-baselines3 builds float32 networks: torch's default dtype as a fresh process has it (other tests of
    the same worker set float64), restored after."""
    torch = pytest.importorskip("torch")
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float32)
    yield
    torch.set_default_dtype(old)


def test_stable_baselines3_model_scored_with_the_full_benchmark(float32_torch, tmp_path, monkeypatch):
    sb3 = pytest.importorskip("stable_baselines3")
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))  # its logger's folder, else one per run under /tmp
    model = sb3.PPO("MlpPolicy", gym.make("scoring.gym_env:dpbench/Pendubot-v0"), seed=0, n_steps=64,
                    batch_size=64, device="cpu")
    model.learn(total_timesteps=64)  # a real (barely) trained policy: scoring it, not its quality, is tested
    controller = scoring.from_policy(lambda obs: model.predict(obs, deterministic=True), "pendubot", batch=True)
    infos = _episode(lambda obs, t: model.predict(obs, deterministic=True)[0])
    nominal = scoring.evaluate(controller, "pendubot", criteria="performance", progress=False)
    assert nominal.performance["realai_score"] == infos[-1]["score"]
    full = scoring.evaluate(controller, "pendubot", progress=False, jobs=1)
    assert len(full.runs) == 722 and 0.0 <= full.robustness["overall"] <= 1.0
    hw = scoring.evaluate(controller, "pendubot", stage="hw", progress=False)
    assert hw.hw["n_experiments"] == 10 and len(hw.runs) == 10
