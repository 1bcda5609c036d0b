"""MC-PILCO deployment: numpy policy = torch policy, hold controller, policy files, per-run reset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from controllers.mcpilco.deployment.deploy import build
from controllers.mcpilco.deployment.hold import PolicyController
from controllers.mcpilco.policy.files import PolicyFileError, load_policy, save_policy
from controllers.mcpilco.policy.sum_of_gaussians import NumpyPolicy, TorchPolicy
from controllers.registry import controller_config
from simulator import plant
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import load_stage
from tests.conformance import conformance_dir, missing

CONF_POLICY = conformance_dir() / "pendubot_mcpilco_policy_1_5NM.npz"


def _random_policy(seed: int = 3) -> TorchPolicy:
    return TorchPolicy.random(50, 1.5, torch.Generator().manual_seed(seed))


def _states(n: int = 64, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-7, 7, (n, 2)), rng.uniform(-8, 8, (n, 2))], 1)


def test_numpy_policy_matches_torch_policy():
    pol = _random_policy()
    X = _states()
    u_t = pol(torch.as_tensor(X)).detach().numpy()
    u_n = NumpyPolicy.from_arrays(pol.arrays(), 1.5)(X)
    np.testing.assert_allclose(u_n, u_t, rtol=1e-12, atol=1e-12)
    assert np.abs(u_n).max() <= 1.5


def test_numpy_policy_follows_published_formula_on_conformance_file():
    if not CONF_POLICY.is_file():
        missing(CONF_POLICY)
    arrays, _ = load_policy(CONF_POLICY)
    X = _states(8)
    ls = np.exp(arrays["log_lengthscales"])
    ref = []
    for x in X:
        s = np.array([x[2], x[3], np.cos(x[0]), np.cos(x[1]), np.sin(x[0]), np.sin(x[1])]) / ls
        a = sum(w * np.exp(-np.sum((c / ls - s) ** 2)) for w, c in zip(arrays["linear_weights"], arrays["centers"]))
        ref.append(1.5 * np.tanh(a / 1.5))
    np.testing.assert_allclose(NumpyPolicy.from_arrays(arrays, 1.5)(X), ref, rtol=1e-10, atol=1e-12)
    # the published policy lifts the pendubot's end effector above 0.45 m at about 1.14 s (mcpilco.md 4.3)
    params = load_stage("v2").robot_parameters("pendubot")
    ctrl = PolicyController(NumpyPolicy.from_arrays(arrays, 1.5), active=0)
    tr = simulate(ctrl, params, config=SimConfig(t_final=1.5))
    h = plant.end_effector_height(tr.X, params)
    assert tr.T[np.argmax(h > 0.45)] == pytest.approx(1.14, abs=0.03)


def test_hold_controller_updates_every_10_steps_and_matches_policy():
    pol = NumpyPolicy.from_arrays(_random_policy().arrays(), 1.5)
    params = load_stage("v2").robot_parameters("acrobot")
    tr = simulate(PolicyController(pol, active=1), params, config=SimConfig(t_final=0.4))
    u = tr.U[:, 1]
    assert np.all(tr.U[:, 0] == 0.0)
    for k in range(0, 200, 10):
        assert np.all(u[k : k + 10] == u[k])
        assert u[k] == pytest.approx(pol(tr.X[k][None])[0], abs=1e-14)


def _save(tmp_path: Path, arrays: dict, name: str = "p.npz") -> Path:
    path = tmp_path / name
    save_policy(path, arrays, {"u_max": 1.5})
    return path


def test_policy_file_round_trip_and_deterministic_bytes(tmp_path):
    arrays = _random_policy().arrays()
    a, b = _save(tmp_path, arrays, "a.npz"), _save(tmp_path, arrays, "b.npz")
    assert a.read_bytes() == b.read_bytes()
    loaded, meta = load_policy(a)
    for k in arrays:
        np.testing.assert_array_equal(loaded[k], arrays[k])
    assert meta["u_max"] == 1.5 and meta["n_basis"] == 50
    assert json.loads(a.with_suffix(".json").read_text())["features"][2] == "cos q1"


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("centers"), "missing key"),
        (lambda d: d.update(log_lengthscales=np.zeros(5)), "log_lengthscales has shape"),
        (lambda d: d.update(centers=np.zeros((50, 4))), "centers has shape"),
        (lambda d: d.update(linear_weights=np.zeros(49)), "linear_weights has shape"),
        (lambda d: d.update(linear_weights=np.full(50, np.nan)), "non-finite"),
    ],
)
def test_policy_file_validation_errors(tmp_path, change, message):
    arrays = _random_policy().arrays()
    change(arrays)
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(PolicyFileError, match=message) as err:
        load_policy(path)
    assert "\n" not in str(err.value)
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy(tmp_path / "missing.npz")


def test_deployed_controller_agrees_with_policy_and_resets_between_runs(tmp_path):
    arrays = _random_policy(5).arrays()
    path = _save(tmp_path, arrays)
    params = load_stage("v2").robot_parameters("pendubot")
    cfg = dict(controller_config("mcpilco", "pendubot"), policy=str(path), rho=0.1, hold_mode="zoh")
    ctrl = build("pendubot", params, cfg)
    X = _states(4)
    ctrl.reset_batch(4)
    u = ctrl.get_control_batch(0.0, X)
    far = ~np.asarray(ctrl.active_second)
    ref = NumpyPolicy.from_arrays(arrays, 1.5)(X)
    np.testing.assert_array_equal(u[far, 0], ref[far])
    config = SimConfig(t_final=0.6)
    one = simulate(ctrl, params, config=config)
    again = simulate(ctrl, params, config=config)
    both = simulate_batch(ctrl, [params, params], config=config)
    np.testing.assert_array_equal(one.X, again.X)
    # a batch of two equals the single run to the last bit
    np.testing.assert_array_equal(both.X[0], one.X)
    np.testing.assert_array_equal(both.X[1], one.X)


def test_recovery_policy_takes_over_new_actions_from_recovery_after():
    first = lambda X: np.full(len(X), 0.5)
    later = lambda X: np.full(len(X), -1.0)
    ctrl = PolicyController(first, active=0, hold=10, later=later, later_from=0.1)
    ctrl.reset_batch(2)
    X = np.zeros((2, 4))
    u = [ctrl.get_control_batch(0.002 * k, X)[0, 0] for k in range(100)]
    # steps 0..49 (t < 0.1 s) hold the first policy; the first new action at or after 0.1 s is at step 50
    assert u[:50] == [0.5] * 50 and u[50:] == [-1.0] * 50
    plain = PolicyController(first, active=0, hold=10)
    plain.reset_batch(1)
    assert all(plain.get_control_batch(0.002 * k, X[:1])[0, 0] == 0.5 for k in range(100))


def test_recovery_policy_option_builds_and_fingerprints_its_file(tmp_path):
    from controllers.mcpilco.deployment import deploy

    main = _save(tmp_path, _random_policy(1).arrays(), "main.npz")
    rec = _save(tmp_path, _random_policy(2).arrays(), "rec.npz")
    params = load_stage("v2").robot_parameters("pendubot")
    cfg = {**controller_config("mcpilco", "pendubot"), "policy": str(main), "recovery_policy": str(rec),
           "recovery_after": 0.5, "recovery_brake_energy": 0.1}
    assert set(deploy.data_files("pendubot", cfg)) == {main, main.with_suffix(".json"), rec, rec.with_suffix(".json")}
    with_rec = build("pendubot", params, cfg)
    without = build("pendubot", params, {**cfg, "recovery_policy": None})
    a = simulate(with_rec, params, config=SimConfig(t_final=1.0))
    b = simulate(without, params, config=SimConfig(t_final=1.0))
    n = round(0.5 / 0.002)
    np.testing.assert_array_equal(a.U[:n], b.U[:n])  # the same until recovery_after
    assert not np.array_equal(a.U[n:], b.U[n:])
    with pytest.raises(PolicyFileError):
        build("pendubot", params, {**cfg, "recovery_policy": str(tmp_path / "missing.npz")})


def test_own_stabiliser_option_uses_its_q_r_and_its_own_roa_cache(tmp_path):
    from controllers import roa
    from controllers.lqr import LQRController

    params = load_stage("v2").robot_parameters("pendubot")
    cfg = {**controller_config("mcpilco", "pendubot"), "recovery_policy": None, "rate_limit": None,
           "lqr_R": [1.1, 1.1], "rho": 0.5, "rho_factor": 2.0}
    ctrl = build("pendubot", params, cfg)
    ref = LQRController(params, controller_config("lqr", "pendubot")["Q"], [1.1, 1.1])
    np.testing.assert_array_equal(ctrl.second.K, ref.K)
    assert ctrl.rho == 1.0
    default = build("pendubot", params, {**cfg, "lqr_R": None})
    assert not np.array_equal(default.second.K, ref.K)
    # another design has its own cache file; the default design keeps roa_<robot>.json
    assert roa.cache_path("pendubot") == roa.DATA_DIR / "roa_pendubot.json"
    assert roa.cache_path("pendubot", "abc") == roa.DATA_DIR / "roa_pendubot_abc.json"


def test_roa_cli_bad_weights_exit_2():
    import subprocess
    import sys

    for args in (["--R", "x"], ["--R", "1,2,3"], ["--Q", "1,1,1"]):
        r = subprocess.run([sys.executable, "-m", "controllers.roa", "--robot", "pendubot", *args], check=False,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and r.stderr.startswith("error: --Q") and "Traceback" not in r.stderr, r.stderr


def _sequence_controller(cmds: np.ndarray, mode: str) -> PolicyController:
    """A hold controller whose 'policy' returns the next value of ``cmds`` at every control instant (per row)."""
    state = {"k": 0}

    def fn(X):
        v = cmds[min(state["k"], len(cmds) - 1)]
        state["k"] += 1
        return np.full(len(X), v)

    ctrl = PolicyController(fn, active=0, hold=10, mode=mode)
    ctrl.state = state
    return ctrl


def test_ramp_hold_goes_linearly_from_the_previous_command_and_zoh_is_unchanged():
    cmds = np.array([1.0, -0.5, -0.5, 0.3])
    X = np.zeros((1, 4))
    out = {}
    for mode in ("zoh", "ramp"):
        ctrl = _sequence_controller(cmds, mode)
        ctrl.reset_batch(1)
        out[mode] = np.array([ctrl.get_control_batch(0.0, X)[0] for _ in range(40)])
        assert np.all(out[mode][:, 1] == 0.0)
    np.testing.assert_array_equal(out["zoh"][:, 0], np.repeat(cmds, 10))
    prev = np.concatenate([[0.0], cmds[:-1]])
    j = np.tile(np.arange(1, 11) / 10.0, 4)
    ref = (1.0 - j) * np.repeat(prev, 10) + j * np.repeat(cmds, 10)
    np.testing.assert_array_equal(out["ramp"][:, 0], ref)
    # by hand: 0.1, 0.2, .., 1.0 towards the first command, then from 1.0 down to -0.5 in steps of 0.15
    np.testing.assert_allclose(out["ramp"][:10, 0], np.arange(1, 11) / 10.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["ramp"][10:20, 0], 1.0 - 0.15 * np.arange(1, 11), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out["ramp"][20:30, 0], -0.5)
    assert out["ramp"][9, 0] == 1.0 and out["ramp"][39, 0] == 0.3  # each period ends on its command
    # a new run starts from 0 again (reset_batch clears the previous command)
    ctrl = _sequence_controller(np.array([2.0]), "ramp")
    ctrl.reset_batch(1)
    for _ in range(25):
        ctrl.get_control_batch(0.0, X)
    ctrl.reset_batch(1)
    assert ctrl.get_control_batch(0.0, X)[0, 0] == pytest.approx(0.2, abs=1e-15)
    with pytest.raises(ValueError, match="hold mode"):
        PolicyController(lambda X: X[:, 0], active=0, mode="foh")


def test_ramp_hold_frozen_where_inactive_and_batched_equals_per_run(tmp_path):
    arrays = _random_policy(5).arrays()
    path = _save(tmp_path, arrays)
    params = load_stage("v2").robot_parameters("pendubot")
    config = SimConfig(t_final=0.6)
    cfg = dict(controller_config("mcpilco", "pendubot"), policy=str(path), rho=0.1, hold_mode="zoh")
    zoh = simulate(build("pendubot", params, cfg), params, config=config)
    ctrl = build("pendubot", params, {**cfg, "hold_mode": "ramp"})
    assert ctrl.first.mode == "ramp"
    one = simulate(ctrl, params, config=config)
    again = simulate(ctrl, params, config=config)
    p2 = params.replace(m2=params.m2 * 1.05)
    two = simulate(ctrl, p2, config=config)
    both = simulate_batch(ctrl, [params, p2, params], config=config)
    np.testing.assert_array_equal(one.X, again.X)
    np.testing.assert_array_equal(both.X[0], one.X)
    np.testing.assert_array_equal(both.X[1], two.X)
    np.testing.assert_array_equal(both.X[2], one.X)
    assert not np.array_equal(one.U, zoh.U)
    # "active" rows only: a row off the policy keeps its counter and previous command
    pc = PolicyController(lambda X: X[:, 0].copy(), active=1, hold=10, mode="ramp")
    pc.reset_batch(2)
    X = np.array([[1.0, 0, 0, 0], [2.0, 0, 0, 0]])
    u0 = pc.get_control_batch(0.0, X, active=np.array([True, False]))
    assert u0[0, 1] == pytest.approx(0.1) and u0[1, 1] == 0.0 and list(pc.count) == [1, 0]
    u1 = pc.get_control_batch(0.0, X, active=np.array([True, True]))
    assert u1[0, 1] == pytest.approx(0.2) and u1[1, 1] == pytest.approx(0.2)


def test_hold_mode_from_policy_json_when_the_yml_says_null(tmp_path):
    arrays = _random_policy(5).arrays()
    path = tmp_path / "r.npz"
    save_policy(path, arrays, {"u_max": 1.5, "hold_mode": "ramp"})
    params = load_stage("v2").robot_parameters("pendubot")
    cfg = dict(controller_config("mcpilco", "pendubot"), policy=str(path), rho=0.1, hold_mode=None)
    assert build("pendubot", params, cfg).first.mode == "ramp"
    assert build("pendubot", params, {**cfg, "hold_mode": "zoh"}).first.mode == "zoh"
    assert build("pendubot", params, dict(cfg, policy=str(_save(tmp_path, arrays)))).first.mode == "zoh"
    from simulator.errors import HarnessError

    with pytest.raises(HarnessError, match="hold_mode"):
        build("pendubot", params, {**cfg, "hold_mode": "foh"})
