"""Randomised particles and the score-following cost of the robust MC-PILCO variant (controllers/mcpilco/learning/randomise.py,
particles.py): randomised rollouts vary, all families off reproduce the report's rollout bit for bit, each 2 ms
disturbance's 20 ms form against the 500 Hz simulator, the cost terms' values and gradients, and policy
optimisation never runs the benchmark simulator."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from controllers.mcpilco.deployment.hold import PolicyController
from controllers.mcpilco.learning import randomise
from controllers.mcpilco.learning.costs import score_cost
from controllers.mcpilco.learning.rollout import torque_channel
from controllers.mcpilco.learning.settings import base_model, base_opt
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy
from simulator.disturbances import Delay, Disturbances, Responsiveness, TorqueNoise, TorquePulses
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage
from tests.mcpilco_helpers import optimise, rollout, run_trial

PARAMS = load_stage("v2").robot_parameters("pendubot")


@pytest.fixture(autouse=True)
def _f64():
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def _setup(n=40, H=40, x0_var=1e-4):
    model = SpeedIntegrationModel(PARAMS, base_model())
    pol = TorchPolicy.random(50, 3.0, torch.Generator().manual_seed(3))
    return model, pol, base_opt(n_particles=n, horizon=H, x0_var=x0_var, compile=False)


def _only(family: str) -> dict:
    cfg = randomise.all_off(randomise.default_config())
    cfg[family] = {**cfg[family], "enabled": True, "probability": 1.0}
    return cfg


def test_all_families_off_equals_report_rollout_bit_for_bit():
    model, pol, cfg = _setup()
    off = randomise.all_off(randomise.default_config())
    J0, S0 = rollout(model, pol, cfg, torch.Generator().manual_seed(7), 0.25, return_states=True)
    g0 = torch.autograd.grad(J0, pol.parameters())
    J1, S1 = rollout(model, pol, cfg, torch.Generator().manual_seed(7), 0.25, return_states=True, rand=off)
    g1 = torch.autograd.grad(J1, pol.parameters())
    assert torch.equal(S0, S1) and torch.equal(J0, J1)
    assert all(torch.equal(a, b) for a, b in zip(g0, g1))
    # the default configuration does change it
    _, S2 = rollout(model, pol, cfg, torch.Generator().manual_seed(7), 0.25, return_states=True,
                          rand=randomise.default_config(), along=torch.zeros(5, 4))
    assert not torch.equal(S0, S2)


@pytest.mark.parametrize("family", randomise.FAMILIES)
def test_each_family_makes_particles_diverge(family):
    # x0_var = 0 and no GP: nominal particles are identical; with the family on, their own draws separate them
    model, pol, cfg = _setup(x0_var=0.0)
    _, S0 = rollout(model, pol, cfg, torch.Generator().manual_seed(1), 0.0, return_states=True)
    assert float(S0[-1].detach().std(0).max()) == 0.0
    _, S1 = rollout(model, pol, cfg, torch.Generator().manual_seed(1), 0.0, return_states=True,
                         rand=_only(family))
    assert float(S1[-1].detach().std(0).max()) > 1e-5  # nominal: exactly 0


def test_particle_plant_constants_match_the_simulator_plant():
    from scoring.robustness import changed_plant
    from simulator import plant

    cfg = _only("params")
    d = randomise.draw(cfg, PARAMS, 5, 3, 0.02, torch.Generator().manual_seed(0))
    assert d.constants is not None
    # one benchmark-style change rebuilt by hand: m2r2 x 1.2 (r2 changes), the rest nominal
    f = {"m2r2": torch.tensor([1.2])}
    c = randomise.particle_constants(PARAMS, f, {})
    ref = plant.constants(changed_plant(PARAMS, "m2r2", 1.2 * PARAMS.m2 * PARAMS.r2))
    for a, b in zip(c, ref):
        assert float(torch.as_tensor(a).reshape(-1)[0]) == pytest.approx(float(b), rel=1e-12, abs=1e-15)


def test_torque_channel_equals_simulator_torque_path():
    """Commanded torques held for 20 ms, responsiveness 0.3, torque noise 0.7 Nm and a pulse: the particles' 2 ms
    torque channel gives exactly the simulator's applied torques (their 20 ms means)."""
    steps = 200
    cmds = np.random.default_rng(0).uniform(-3, 3, steps // 10)
    calls = iter(cmds)
    ctrl = PolicyController(lambda X: np.full(len(X), next(calls)), active=0, hold=10)
    t = np.arange(0, 0.4, 0.002)
    profile = np.zeros((2, len(t)))
    profile[0] = 4.0 * np.exp(-((t - 0.2) ** 2) / (2 * 0.05**2))
    dist = Disturbances(responsiveness=Responsiveness(0.3), torque_noise=TorqueNoise(0.7), pulses=TorquePulses(profile))
    res = simulate_batch(ctrl, [PARAMS], [dist], [np.random.default_rng(5)], config=SimConfig(t_final=0.4))
    applied = res.U[0, :, 0]
    z = np.random.default_rng(5).standard_normal((steps, 2))[:, 0]  # the simulator's torque-noise draws
    ul = torch.zeros(1)
    for k in range(steps // 10):
        sl = slice(10 * k, 10 * k + 10)
        mean, ul = torque_channel(torch.tensor([cmds[k]]), ul, torch.tensor([0.3]), torch.tensor([0.7]),
                                  torch.tensor(z[sl])[:, None], torch.tensor(profile[0, sl])[:, None], 6.0)
        assert float(mean[0]) == pytest.approx(applied[sl].mean(), abs=1e-12)
        assert float(ul[0]) == pytest.approx(applied[sl][-1], abs=1e-12)


def test_delay_interpolation_against_simulator_delay():
    """The policy input of a delayed particle (states interpolated between 20 ms steps) against the simulator's
    delayed measurement at the control instants (same swing, open loop)."""
    cmds = np.tile([2.0] * 15 + [-2.0] * 15, 2)
    calls = iter(cmds)
    ctrl = PolicyController(lambda X: np.full(len(X), next(calls)), active=0, hold=10)
    delay = 0.026
    res = simulate_batch(ctrl, [PARAMS], [Disturbances(delay=Delay(delay))], [None], config=SimConfig(t_final=1.2))
    X50 = res.X[0, ::10]  # true states at the control instants
    meas = res.X_meas[0, ::10]  # what the controller saw
    cfg = _only("delay")
    cfg["delay"]["seconds"] = (delay, delay)
    w = randomise.draw(cfg, PARAMS, 1, 3, 0.02, torch.Generator().manual_seed(0)).delay_w[0].numpy()
    assert w == pytest.approx([0.0, 0.7, 0.3])
    errs, steps = [], []
    for k in range(2, len(meas)):
        interp = w[0] * X50[k] + w[1] * X50[k - 1] + w[2] * X50[k - 2]
        errs.append(np.abs(interp - meas[k]))
        steps.append(np.abs(X50[k] - X50[k - 1]))
    errs, steps = np.array(errs), np.array(steps)
    # the interpolation error is a small fraction of the state change over one particle step
    assert (errs.max(0) < 0.1 * steps.max(0)).all()


def test_score_cost_terms_value_and_gradient():
    w = {"velocity": 0.5, "torque": 2.0, "torque_change": 3.0, "energy": 1.5}
    Ts = 0.02
    x = torch.tensor([[0.1, -0.2, 1.0, 2.0]], requires_grad=True)
    xn = torch.tensor([[0.15, -0.1, 3.0, -4.0]], requires_grad=True)
    u = torch.tensor([1.2], requires_grad=True)
    up = torch.tensor([0.2], requires_grad=True)
    ua = torch.tensor([-0.8], requires_grad=True)
    c = score_cost(x, xn, u, up, ua, w, Ts, active=0)
    expected = 0.5 * Ts * (9.0 + 16.0) + 2.0 * Ts * 0.64 + 3.0 * 1.0 + 1.5 * abs(0.05 * -0.8)
    assert float(c.detach()) == pytest.approx(expected, rel=1e-12)
    c.sum().backward()
    assert xn.grad[0].tolist() == pytest.approx([1.5 * 0.8, 0.0, 0.5 * Ts * 6.0, 0.5 * Ts * -8.0])
    assert x.grad[0].tolist() == pytest.approx([-1.5 * 0.8, 0.0, 0.0, 0.0])
    assert float(u.grad) == pytest.approx(3.0 * 2.0 * 1.0)
    assert float(up.grad) == pytest.approx(-3.0 * 2.0 * 1.0)
    assert float(ua.grad) == pytest.approx(2.0 * Ts * 2 * -0.8 + 1.5 * 0.05 * -1.0)
    # each term alone
    for k, wk in w.items():
        ck = score_cost(x, xn, u, up, ua, {k: wk}, Ts, active=0)
        assert float(ck.detach()) > 0
    assert float(score_cost(x, xn, u, up, ua, {}, Ts, active=0).detach()) == 0.0


def test_top_velocity_term_value_and_gradient():
    """top_velocity k: added to the saturated cost it is the saturated cost of the state with k |q'|^2 in the
    distance; value and gradient against the closed form on a hand-made state near the top."""
    import math

    from controllers.mcpilco.learning.costs import saturated_cost

    k, lc, Ts = 0.02, 3.0, 0.02
    x = torch.zeros(1, 4, dtype=torch.float64)
    xn = torch.tensor([[3.0, 0.2, 4.0, -3.0]], dtype=torch.float64, requires_grad=True)
    z = torch.zeros(1, dtype=torch.float64)
    c = score_cost(x, xn, z, z, z, {"top_velocity": k}, Ts, active=0, lc=lc)
    d2 = (3.0 - math.pi) ** 2 + 0.04
    v2 = 16.0 + 9.0
    assert float(c.detach()) == pytest.approx(math.exp(-d2 / lc) - math.exp(-(d2 + k * v2) / lc), rel=1e-12)
    total = (saturated_cost(xn, lc) + c).sum()
    assert float(total.detach()) == pytest.approx(1.0 - math.exp(-(d2 + k * v2) / lc), rel=1e-12)
    total.backward()
    e = math.exp(-(d2 + k * v2) / lc) / lc  # d/dy of 1 - exp(-y / lc)
    assert xn.grad[0].tolist() == pytest.approx([e * 2 * (3.0 - math.pi), e * 2 * 0.2, e * k * 8.0, e * k * -6.0],
                                                rel=1e-10)
    # far from the top the term vanishes: speed costs only near the upright
    far = torch.tensor([[0.0, 0.0, 4.0, -3.0]], dtype=torch.float64)
    assert float(score_cost(x, far, z, z, z, {"top_velocity": k}, Ts, active=0, lc=lc)) < 0.03


def test_policy_optimisation_never_runs_the_simulator(monkeypatch):
    import simulator.simulate as sim

    def boom(*a, **k):
        raise AssertionError("simulate_batch called during policy optimisation")

    monkeypatch.setattr(sim, "simulate_batch", boom)
    with pytest.raises(AssertionError, match="simulate_batch called"):  # the patch is effective
        run_trial(lambda X: np.zeros(len(X)), "pendubot", 0.1)
    model, pol, cfg = _setup(n=20, H=20)
    cfg = dataclasses.replace(cfg, max_steps=2)
    before = copy.deepcopy(pol.state())
    trace = optimise(model, pol, cfg, torch.Generator().manual_seed(0), rand=randomise.default_config(),
                     along=np.zeros((3, 4)))
    assert len(trace["J"]) == 2
    assert not all(torch.equal(a, b) for a, b in zip(before, pol.state()))


def test_bad_config_is_one_line_error():
    cfg = copy.deepcopy(randomise.default_config())
    with pytest.raises(randomise.RandomiseConfigError, match="'bogus' is not a key"):
        randomise.validate_config({**cfg, "bogus": 1})
    bad = copy.deepcopy(cfg)
    bad["delay"]["seconds"] = [0.0, 0.5]
    with pytest.raises(randomise.RandomiseConfigError, match="delay.seconds"):
        randomise.validate_config(bad)
    bad = copy.deepcopy(cfg)
    bad["cost"]["torque"] = -1
    with pytest.raises(randomise.RandomiseConfigError, match="cost.torque"):
        randomise.validate_config(bad)


@pytest.mark.parametrize("disturbed", [False, True])
def test_ramp_torque_channel_equals_simulator_applied_torques(disturbed):
    """First-order hold: commands ramped from the previous one over the 10 sub-steps (deploy hold_mode ramp); the
    particles' channel (u_from = previous command) gives the simulator's applied torques, with and without
    responsiveness, torque noise and a pulse, and the run_trial sample is their 20 ms mean."""
    from controllers.mcpilco.learning.data import Sequence

    steps = 200
    cmds = np.random.default_rng(1).uniform(-1.5, 1.5, steps // 10)
    cmds[3] = cmds[2]  # a repeated command: the ramp is flat there
    calls = iter(cmds)
    ctrl = PolicyController(lambda X: np.full(len(X), next(calls)), active=0, hold=10, mode="ramp")
    t = np.arange(0, 0.4, 0.002)
    profile = np.zeros((2, len(t)))
    dist, k, sig, pulse = Disturbances(), None, None, None
    if disturbed:
        profile[0] = 4.0 * np.exp(-((t - 0.2) ** 2) / (2 * 0.05**2))
        dist = Disturbances(responsiveness=Responsiveness(0.3), torque_noise=TorqueNoise(0.7),
                            pulses=TorquePulses(profile))
        k, sig = torch.tensor([0.3]), torch.tensor([0.7])
    res = simulate_batch(ctrl, [PARAMS], [dist], [np.random.default_rng(5)], config=SimConfig(t_final=0.4))
    applied = res.U[0, :, 0]
    z = np.random.default_rng(5).standard_normal((steps, 2))[:, 0]
    ul, prev = torch.zeros(1), torch.zeros(1)
    for kk in range(steps // 10):
        sl = slice(10 * kk, 10 * kk + 10)
        if disturbed:
            pulse = torch.tensor(profile[0, sl])[:, None]
        zz = torch.tensor(z[sl])[:, None] if disturbed else None
        cmd = torch.tensor([cmds[kk]])
        if not disturbed:  # by hand: 0.1 .. 1.0 of the way from the previous command
            ref = (1 - np.arange(1, 11) / 10) * float(prev[0]) + np.arange(1, 11) / 10 * cmds[kk]
            np.testing.assert_allclose(applied[sl], ref, rtol=0, atol=1e-12)
        mean, ul = torque_channel(cmd, ul, k, sig, zz, pulse, 6.0, u_from=prev)
        assert float(mean[0]) == pytest.approx(applied[sl].mean(), abs=1e-12)
        assert float(ul[0]) == pytest.approx(applied[sl][-1], abs=1e-12)
        if not disturbed:
            assert float(mean[0]) == pytest.approx(0.45 * float(prev[0]) + 0.55 * cmds[kk], abs=1e-12)
        prev = cmd
    # the real trial's 50 Hz torque sample: the 20 ms mean of the ramp (zoh: the held command)
    tr = run_trial(Sequence(cmds), "pendubot", 0.4, "ramp")
    np.testing.assert_allclose(tr.U, 0.45 * np.concatenate([[0.0], cmds[:-1]]) + 0.55 * cmds, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run_trial(Sequence(cmds), "pendubot", 0.4).U, cmds, rtol=0, atol=1e-12)


def test_ramp_rollout_carries_the_previous_command_and_zoh_is_today():
    """hold_mode ramp in the particles: the model gets 0.45 u_prev + 0.55 u (no torque family on); zoh: the default
    config gives the same rollout as before (hold_mode not given)."""
    model, pol, cfg = _setup()
    off = randomise.all_off(randomise.default_config())
    x0 = torch.zeros(4, dtype=torch.float64)
    J0, S0 = rollout(model, pol, cfg, torch.Generator().manual_seed(7), 0.25, return_states=True, rand=off)
    Jz, Sz = rollout(model, pol, dataclasses.replace(cfg, hold_mode="zoh"), torch.Generator().manual_seed(7),
                          0.25, return_states=True, rand=off)
    assert torch.equal(S0, Sz) and torch.equal(J0, Jz)
    rcfg = dataclasses.replace(cfg, hold_mode="ramp")
    J1, S1 = rollout(model, pol, rcfg, torch.Generator().manual_seed(7), 0.25, return_states=True, rand=off)
    assert not torch.equal(S0, S1)
    grads = torch.autograd.grad(J1, pol.parameters())  # the gradient flows through the ramp
    assert all(bool(torch.isfinite(g).all()) for g in grads) and any(float(g.abs().max()) > 0 for g in grads)
    # rebuild the ramp rollout by hand with the model step and the same random numbers (dropout 0)
    _, S2 = rollout(model, pol, rcfg, torch.Generator().manual_seed(8), 0.0, return_states=True, rand=off)
    gen = torch.Generator().manual_seed(8)
    x = randomise.start_states(off, x0, cfg.x0_var, cfg.n_particles, gen, None)
    from controllers.mcpilco.learning.rollout import _model_noise_and_masks

    eps, _ = _model_noise_and_masks(cfg.n_particles, cfg.horizon, pol.linear_weights.shape[0], 0.0, gen, x.dtype)
    prev = torch.zeros(cfg.n_particles)
    with torch.no_grad():
        for t in range(cfg.horizon - 1):
            u = pol(x)
            x = model.step(x, 0.45 * prev + 0.55 * u, eps[t], None, None)
            prev = u
            torch.testing.assert_close(x, S2[t + 1].detach(), rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="ramp"):
        rollout(model, pol, rcfg, torch.Generator().manual_seed(7), 0.25)
