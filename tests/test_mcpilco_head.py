"""The MC-PILCO policy's optional balance head (controllers/mcpilco/policy/sum_of_gaussians.py): the same function in numpy and torch,
its file keys, what the optimiser moves with ``freeze_rbf``, that the form can hold the top where the plain sum of
Gaussians could not, and the training command's --balance-head option."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from controllers.lqr import LQRController
from controllers.mcpilco import train
from controllers.mcpilco.deployment.hold import PolicyController
from controllers.mcpilco.learning.head import DEFAULT_HEAD, load_head_config, model_lqr_gain
from controllers.mcpilco.learning.settings import base_model, base_opt, recipe
from controllers.mcpilco.policy.files import PolicyFileError, load_policy, save_policy
from controllers.mcpilco.policy.sum_of_gaussians import GAIN_SCALE, NumpyPolicy, TorchPolicy, head_error_numpy
from controllers.registry import controller_config
from simulator import plant
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage
from tests.mcpilco_helpers import optimise, particles_file
from tests.test_mcpilco_selfbalance import _config_of, _Stop

SIGMA = np.array([0.5, 0.5, 3.0, 3.0])


def _arrays(nb=12, seed=0, gain=(30.0, 30.0, 7.0, 5.0)):
    rng = np.random.default_rng(seed)
    return {"log_lengthscales": rng.normal(0, 0.2, 6), "centers": rng.normal(0, 1, (nb, 6)),
            "linear_weights": rng.normal(0, 1.5, nb), "balance_gain": np.array(gain, dtype=float),
            "balance_log_width": np.log(SIGMA)}


def _states(n=64, seed=1):
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 1, (n, 4)) * [3.0, 3.0, 5.0, 5.0]
    X[: n // 2] = [np.pi, 0.0, 0.0, 0.0] + rng.normal(0, 1, (n // 2, 4)) * [0.2, 0.2, 1.0, 1.0]
    X[0] = [np.pi, 0.0, 0.0, 0.0]
    X[1] = [np.pi + 2 * np.pi, 2 * np.pi, 0.0, 0.0]  # full turns: the same upright state
    return X


def test_head_error_wraps_to_the_upright():
    e = head_error_numpy(np.array([[np.pi, 0, 1, 2], [3 * np.pi + 0.1, -2 * np.pi - 0.2, 0, 0], [0.0, np.pi - 1e-9, 0, 0]]))
    np.testing.assert_allclose(e[0], [0, 0, 1, 2], atol=1e-15)
    np.testing.assert_allclose(e[1, :2], [0.1, -0.2], atol=1e-12)
    assert abs(abs(e[2, 0]) - np.pi) < 1e-12 and abs(e[2, 1] - (np.pi - 1e-9)) < 1e-12


def test_numpy_paths_equal_and_match_torch():
    arrays = _arrays()
    X = _states()
    pol = NumpyPolicy.from_arrays(arrays, 1.5)
    u = pol(X)
    assert np.array_equal(u, pol.call_numpy(X))  # compiled and array forms bit for bit
    assert np.array_equal(pol(X[:5]), u[:5])  # row-independent
    with torch.no_grad():
        ut = TorchPolicy.from_arrays(arrays, 1.5)(torch.as_tensor(X)).numpy()
    np.testing.assert_allclose(ut, u, rtol=0, atol=1e-12)
    # at the top the head alone acts: u = u_M tanh(k.e / u_M), here 0; and full turns are the same state
    assert abs(u[0]) < 1e-12 and abs(u[1]) < 1e-12
    # far from the top the gate is closed: the plain policy's output
    plain = NumpyPolicy.from_arrays({k: arrays[k] for k in ("log_lengthscales", "centers", "linear_weights")}, 1.5)
    far = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0, -3.0]])
    np.testing.assert_allclose(pol(far), plain(far), rtol=0, atol=1e-6)  # g < 3e-9 there
    assert not np.allclose(pol(X[2:10]), plain(X[2:10]))


def test_head_arrays_round_trip_through_the_file(tmp_path):
    arrays = _arrays()
    tp = TorchPolicy.from_arrays(arrays, 1.5)
    assert float(tp.head[0][0].detach()) == arrays["balance_gain"][0] / GAIN_SCALE
    out = tp.arrays()
    for k in arrays:
        np.testing.assert_allclose(out[k], arrays[k], rtol=1e-15, atol=0)
    save_policy(tmp_path / "p.npz", out, {"u_max": 1.5})
    back, meta = load_policy(tmp_path / "p.npz")
    assert set(back) == set(arrays) and meta["policy_form"].endswith("+balance_head")
    X = _states()
    assert np.array_equal(NumpyPolicy.from_arrays(back, 1.5)(X), NumpyPolicy.from_arrays(out, 1.5)(X))


@pytest.mark.parametrize("change, msg", [
    (lambda a: a.pop("balance_log_width"), "balance head incomplete"),
    (lambda a: a.update(balance_gain=np.zeros(3)), "balance_gain has shape (3,)"),
    (lambda a: a.update(balance_log_width=np.array([0.0, np.nan, 0.0, 0.0])), "balance_log_width has non-finite"),
    (lambda a: a.update(balance_gain=np.array(["a", "b", "c", "d"])), "balance_gain is not real numeric"),
])
def test_bad_head_arrays_give_one_line_errors(tmp_path, change, msg):
    arrays = _arrays()
    change(arrays)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(PolicyFileError) as err:
        load_policy(tmp_path / "bad.npz")
    assert msg in str(err.value) and "\n" not in str(err.value)


def test_freeze_rbf_moves_only_the_head():
    """One optimisation on a prior-mean model: the sum of Gaussians stays bit for bit, the head's gain moves."""
    from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel

    params = load_stage("v2").robot_parameters("pendubot")
    model = SpeedIntegrationModel(params, base_model())
    arrays = _arrays(gain=(0.0, 0.0, 0.0, 0.0))
    pol = TorchPolicy.from_arrays(arrays, 1.5, freeze_rbf=True)
    assert [p.requires_grad for p in pol.parameters()] == [False, False, False, True, True]
    x0 = np.array([np.pi - 0.05, 0.02, 0.0, 0.0])  # near the top: the head's gradient is not zero
    cfg = base_opt(n_particles=8, horizon=10, max_steps=3, min_step=3, compile=False)
    optimise(model, pol, cfg, torch.Generator().manual_seed(0), x0=x0)
    out = pol.arrays()
    for k in ("log_lengthscales", "centers", "linear_weights"):
        assert np.array_equal(out[k], arrays[k])
    assert np.abs(out["balance_gain"]).max() > 0.1  # ~ 3 Adam steps x lr x GAIN_SCALE
    pol = TorchPolicy.from_arrays(arrays, 1.5, freeze_rbf=True, freeze_widths=True)
    assert pol.trainable() == [pol.head[0]]
    optimise(model, pol, cfg, torch.Generator().manual_seed(0), x0=x0)
    assert np.array_equal(pol.arrays()["balance_log_width"], arrays["balance_log_width"])
    assert np.abs(pol.arrays()["balance_gain"]).max() > 0.1
    with pytest.raises(ValueError, match="freeze_rbf needs a balance head"):
        TorchPolicy(*(torch.as_tensor(arrays[k]) for k in ("log_lengthscales", "centers", "linear_weights")), 1.5,
                    freeze_rbf=True)


def test_freeze_gain_keeps_the_head_while_the_swing_up_part_moves():
    """freeze_gain with freeze_widths (a head on the main policy, trained with it): the sum of Gaussians moves, the
    head's gain and widths stay bit for bit; all three frozen is refused."""
    from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel

    params = load_stage("v2").robot_parameters("pendubot")
    model = SpeedIntegrationModel(params, base_model())
    arrays = _arrays()
    pol = TorchPolicy.from_arrays(arrays, 1.5, freeze_widths=True, freeze_gain=True)
    assert [p.requires_grad for p in pol.parameters()] == [True, True, True, False, False]
    assert pol.trainable() == [pol.log_lengthscales, pol.centers, pol.linear_weights]
    x0 = np.array([np.pi - 0.05, 0.02, 0.0, 0.0])
    cfg = base_opt(n_particles=8, horizon=10, max_steps=3, min_step=3, compile=False)
    optimise(model, pol, cfg, torch.Generator().manual_seed(0), x0=x0)
    out = pol.arrays()
    assert not np.array_equal(out["linear_weights"], arrays["linear_weights"])
    for k in ("balance_gain", "balance_log_width"):
        assert np.array_equal(out[k], arrays[k])
    with pytest.raises(ValueError, match="leave nothing to train"):
        TorchPolicy.from_arrays(arrays, 1.5, freeze_rbf=True, freeze_widths=True, freeze_gain=True)


def test_head_can_hold_the_top_where_the_plain_policy_falls():
    """The form can represent balancing at 1.5 Nm and 50 Hz: a head with LQR gains on a policy whose sum of
    Gaussians pushes away holds 5 of 5 starts near the top (policy alone); the same policy without the head falls."""
    params = load_stage("v2").robot_parameters("pendubot")
    lcfg = controller_config("lqr", "pendubot")
    K = np.asarray(LQRController(params, Q=lcfg["Q"], R=[1.1, 1.1], goal=(np.pi, 0, 0, 0)).K)[0]
    arrays = _arrays(gain=tuple(-K))
    arrays["linear_weights"] = np.full_like(arrays["linear_weights"], 0.25)  # a 3 Nm push at the top
    arrays["centers"][:, :2] = 0.0
    arrays["centers"][:, 2:] = [-1.0, 1.0, 0.0, 0.0]  # centred on the upright
    rng = np.random.default_rng(3)
    for with_head in (True, False):
        a = arrays if with_head else {k: arrays[k] for k in ("log_lengthscales", "centers", "linear_weights")}
        held = 0
        for _ in range(5):
            x0 = np.array([np.pi, 0, 0, 0]) + rng.normal(0, 1, 4) * [0.03, 0.03, 0.1, 0.1]
            tr = simulate(PolicyController(NumpyPolicy.from_arrays(a, 1.5), 0, 10, "zoh"), params,
                          config=SimConfig(t_final=4.0, x0=tuple(x0)))
            held += bool((plant.end_effector_height(tr.X[-1000:], params) > 0.45).all())
        assert held == (5 if with_head else 0), (with_head, held)


def test_balance_head_option_configures_the_run(monkeypatch, tmp_path, torch_globals):
    cfg = _config_of(["--robot", "pendubot", "--balance-head"], monkeypatch, tmp_path)
    head = load_head_config(DEFAULT_HEAD)
    assert cfg.balance_head == head and cfg.to_dict()["balance_head"]["sigma"] == head["sigma"]
    assert cfg.n_trials == head["n_trials"] and cfg.steps == (head["steps"],)


@pytest.mark.parametrize("text, msg", [("sigma: [1, 2, 3]\n", "sigma must be a list of 4"),
                                       ("sigma: [1, 2, 3, -1]\n", "sigma must be a list of 4"),
                                       ("sigma: [1, 1, 1, 1]\nfreeze_rbf: 2\n", "freeze_rbf must be"),
                                       ("sigma: [1, 1, 1, 1]\nfreeze_gain: 1\n", "freeze_gain must be"),
                                       ("sigma: [1, 1, 1, 1]\nfreeze_rbf: true\nfreeze_widths: true\nfreeze_gain: true\n",
                                        "leave nothing to train"),
                                       ("sigma: [1, 1, 1, 1]\nsteps: 0\n", "steps must be"),
                                       ("sigma: [1, 1, 1, 1]\nwidth: 1\n", "unknown key 'width'"),
                                       ("- 1\n", "expected a mapping"), ("a: [\n", "")])
def test_bad_head_file_exits_2_with_one_line(tmp_path, capsys, text, msg):
    path = tmp_path / "head.yml"
    path.write_text(text)
    with pytest.raises(SystemExit) as err:
        train.main(["--robot", "pendubot", "--balance-head", str(path), "--out", str(tmp_path / "o")])
    assert err.value.code == 2
    line = capsys.readouterr().err.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("error: --balance-head:") and msg in line[0]


@pytest.mark.parametrize("extra", [["--variant", "report"], ["--stage", "v3"]])
def test_balance_head_only_for_the_robust_v2_run(extra, capsys):
    with pytest.raises(SystemExit) as err:
        train.main(["--robot", "pendubot", "--balance-head", *extra])
    assert err.value.code == 2 and "--balance-head" in capsys.readouterr().err.strip().splitlines()[-1]


def test_v3_training_refuses_a_head_policy(tmp_path, capsys):
    save_policy(tmp_path / "h.npz", _arrays(), {"u_max": 1.5})
    with pytest.raises(SystemExit) as err:
        train.main(["--robot", "pendubot", "--stage", "v3", "--init", str(tmp_path / "h.npz")])
    assert err.value.code == 2
    assert "balance head" in capsys.readouterr().err.strip().splitlines()[-1]


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_model_lqr_gain_stabilises_the_models_linearisation(robot):
    """The head's initial gain (init_lqr) is the discrete LQR of the model's 20 ms step at the top: the closed
    loop of that linearisation is stable, and the gain is the LQR's (a smaller R gives a larger gain)."""
    from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel

    model = SpeedIntegrationModel(load_stage("v2").robot_parameters(robot), base_model())
    Q = [0.97, 0.93, 0.39, 0.26]
    k = model_lqr_gain(model, Q, 1.1)
    xs = torch.tensor([np.pi, 0.0, 0.0, 0.0], dtype=torch.float64)
    A, B = torch.autograd.functional.jacobian(lambda x, u: model.step(x[None], u, None)[0], (xs, torch.zeros(1)))
    A, B = A.numpy(), B.numpy().reshape(4, 1)
    assert np.abs(np.linalg.eigvals(A)).max() > 1.0  # the upright is unstable open loop
    assert np.abs(np.linalg.eigvals(A + B @ k[None, :])).max() < 1.0
    assert np.abs(model_lqr_gain(model, Q, 0.11)).sum() > np.abs(k).sum()


def test_init_lqr_in_the_head_file_is_validated(tmp_path, capsys):
    ok = tmp_path / "ok.yml"
    ok.write_text("sigma: [1, 1, 1, 1]\ninit_lqr: {Q: [1, 1, 0.5, 0], R: 2}\n")
    assert load_head_config(ok)["init_lqr"] == {"Q": [1.0, 1.0, 0.5, 0.0], "R": 2.0}
    assert "freeze_gain" not in load_head_config(ok)  # absent when false: earlier runs' configs unchanged
    ok.write_text("sigma: [1, 1, 1, 1]\nfreeze_gain: true\ninit_lqr: {Q: [1, 1, 0.5, 0], R: 2, model: prior}\n")
    head = load_head_config(ok)
    assert head["init_lqr"]["model"] == "prior" and head["freeze_gain"] is True
    for bad in ("init_lqr: {Q: [1, 1, 1], R: 1}", "init_lqr: {Q: [1, 1, 1, 1], R: 0}", "init_lqr: 3",
                "init_lqr: {Q: [1, 1, 1, 1], R: 1, S: 2}", "init_lqr: {Q: [1, 1, 1, 1], R: 1, model: gp}"):
        path = tmp_path / "bad.yml"
        path.write_text("sigma: [1, 1, 1, 1]\n" + bad + "\n")
        with pytest.raises(SystemExit) as err:
            train.main(["--robot", "pendubot", "--balance-head", str(path), "--out", str(tmp_path / "o")])
        assert err.value.code == 2
        line = capsys.readouterr().err.strip().splitlines()
        assert len(line) == 1 and "init_lqr must be a mapping" in line[0]


def _first_optimisation(monkeypatch, robot: str, balance_head: dict) -> dict:
    """What a tiny learning run hands its first policy optimisation (stopped there): the policy's head gain, the
    model whose LQR gain the loop computed and that gain, and which parameters train."""
    from controllers.mcpilco.learning import loop

    seen = {}

    def fake_optimise(policy, rollout, cfg, gen, progress=None):
        seen["gain"] = policy.arrays()["balance_gain"]
        seen["frozen"] = [p.requires_grad for p in policy.parameters()]
        raise _Stop

    def recorded_gain(model, Q, R):
        seen["model"], seen["k"] = model, model_lqr_gain(model, Q, R)
        return seen["k"]

    monkeypatch.setattr(loop, "optimise_policy", fake_optimise)
    monkeypatch.setattr(loop, "model_lqr_gain", recorded_gain)
    dtype = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        cfg = recipe("report", robot, {"n_basis": 8, "explore_seconds": 0.4, "trial_seconds": 0.4, "n_trials": 1,
                                       "n_starts": 1, "balance_head": balance_head,
                                       "model": {"n_inducing": 10, "hyper_max_points": 20, "hyper_steps": 2},
                                       "opt": {"n_particles": 4, "horizon": 5, "compile": False}})
        with pytest.raises(_Stop):
            loop.learn(cfg, 0, log=lambda s: None)
    finally:
        torch.set_default_dtype(dtype)
    return seen


def test_learn_starts_the_head_from_the_learnt_models_lqr(monkeypatch):
    """With init_lqr the first optimisation starts from the LQR gain (lqr.yml's Q, R 3.0) of the model fitted to
    the first data (the RBF part frozen), not from 0."""
    seen = _first_optimisation(monkeypatch, "pendubot", {"sigma": [0.5, 0.5, 3.0, 3.0], "freeze_rbf": True,
                                                         "init_lqr": {"Q": [0.97, 0.93, 0.39, 0.26], "R": 3.0}})
    np.testing.assert_allclose(seen["gain"], seen["k"], rtol=1e-12)
    assert seen["model"].gp is not None  # learnt from the first data
    assert np.abs(seen["gain"]).max() > 1.0 and seen["frozen"] == [False, False, False, True, True]


def test_learn_starts_the_head_from_the_prior_mean_models_lqr(monkeypatch):
    """init_lqr model: prior: the first optimisation starts from the gain of the prior-mean model (no GP), the same
    whatever the data, with the RBF part trained and the head frozen (freeze_gain, freeze_widths)."""
    from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel

    seen = _first_optimisation(monkeypatch, "acrobot", {
        "sigma": [0.3, 0.3, 2.0, 2.0], "freeze_widths": True, "freeze_gain": True,
        "init_lqr": {"Q": [0.97, 0.93, 0.39, 0.26], "R": 1.1, "model": "prior"}})
    prior = model_lqr_gain(SpeedIntegrationModel(load_stage("v2").robot_parameters("acrobot"), base_model()),
                           [0.97, 0.93, 0.39, 0.26], 1.1)
    np.testing.assert_allclose(seen["gain"], prior, rtol=1e-12)
    assert seen["model"].gp is None and seen["frozen"] == [True, True, True, False, False]


def test_the_heads_initial_policy_is_a_candidate_of_the_in_model_check(tmp_path):
    """A whole (tiny) run with init_lqr: the in-model check rolls out trial 0 (the head's initial policy, LQR
    gain of the learnt model) beside the trials, and the history records it; the chosen arrays are one of them."""
    from controllers.mcpilco.learning import loop
    from controllers.mcpilco.learning.randomise import all_off, default_config

    dtype = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        save_policy(tmp_path / "init.npz", {k: v for k, v in _arrays(nb=8).items() if not k.startswith("balance")},
                    {"u_max": 1.5})
        cfg = recipe("robust", "pendubot", {
            "n_basis": 8, "explore_seconds": 0.4, "init_seconds": 0.4, "trial_seconds": 0.4, "n_trials": 1,
            "steps": [2], "check_particles": 4, "randomise": particles_file(tmp_path, all_off(default_config())),
            "model": {"n_inducing": 10, "hyper_max_points": 20, "hyper_steps": 2},
            "opt": {"n_particles": 4, "horizon": 5, "compile": False},
            "balance_head": {"sigma": [0.5, 0.5, 3.0, 3.0], "freeze_rbf": True, "freeze_widths": True,
                             "init_lqr": {"Q": [0.97, 0.93, 0.39, 0.26], "R": 3.0}}})
        logs = []
        out = loop.learn(cfg, 0, loop.load_init(tmp_path / "init.npz"), log=logs.append)
    finally:
        torch.set_default_dtype(dtype)
    first = out["history"][0]
    assert first["trial"] == 0 and first["initial"] and np.isfinite(first["model_check_cost"])
    assert any(line.startswith("in-model check, trial 0:") for line in logs)
    assert out["chosen_trial"] in (0, 1)
    assert not np.array_equal(out["initial_arrays"]["balance_gain"], out["trial_arrays"][0]["balance_gain"])
