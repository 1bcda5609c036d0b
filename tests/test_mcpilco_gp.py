"""MC-PILCO GP model: exact GP against the textbook formulas, SoR convergence, prior mean + GP on transitions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from controllers.mcpilco.learning.data import Sequence, SimulatorTrials
from controllers.mcpilco.learning.settings import base_model
from controllers.mcpilco.model import gp
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel, gp_input
from simulator.stage import load_stage

torch.set_default_dtype(torch.float64)


def _data(n: int = 60, d: int = 3, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, d, generator=g, dtype=torch.float64) * 4 - 2
    Y = torch.stack([torch.sin(X[:, 0]) + 0.5 * X[:, 1] ** 2, torch.cos(X[:, 2]) * X[:, 0]])
    return X, Y + 0.01 * torch.randn(Y.shape, generator=g, dtype=torch.float64)


def _hyper(d: int = 3) -> gp.Hyper:
    return gp.Hyper(
        log_ls=torch.log(torch.tensor([[1.0, 1.5, 2.0], [0.8, 1.2, 1.0]])),
        log_lam=torch.log(torch.tensor([1.5, 0.7])),
        log_sn=torch.log(torch.tensor([0.05, 0.02])),
    )


def test_kernel_has_no_half_factor():
    hyp = _hyper()
    a, b = torch.zeros(1, 3), torch.tensor([[1.0, 0.0, 0.0]])
    k = gp.se_kernel(a, b, hyp.log_ls, hyp.log_lam)
    assert k[0, 0, 0].item() == pytest.approx(1.5 * np.exp(-1.0), rel=1e-12)


def test_exact_gp_matches_textbook_formulas():
    X, Y = _data()
    hyp = _hyper()
    model = gp.ExactGP(X, Y, hyp)
    Xs = torch.linspace(-2, 2, 7)[:, None].repeat(1, 3) * torch.tensor([1.0, -0.5, 0.3])
    mean, var = model.predict(Xs)
    x, xs = X.numpy(), Xs.numpy()
    for g in range(2):
        ls, lam, sn = np.exp(hyp.log_ls[g].numpy()), np.exp(hyp.log_lam[g].item()), hyp.sigma_n()[g].item()

        def k(a, b, lam=lam, ls=ls):
            return lam * np.exp((-((a[:, None, :] - b[None, :, :]) / ls) ** 2).sum(-1))

        K = k(x, x) + (sn**2 + gp.JITTER * lam) * np.eye(len(x))
        Ks = k(xs, x)
        m_ref = Ks @ np.linalg.solve(K, Y[g].numpy())
        v_ref = lam - np.einsum("ij,ji->i", Ks, np.linalg.solve(K, Ks.T))
        np.testing.assert_allclose(mean[g].numpy(), m_ref, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(var[g].numpy(), np.maximum(v_ref, gp.VAR_MIN), rtol=1e-6, atol=1e-10)


def test_nll_matches_direct_formula():
    X, Y = _data(n=30)
    hyp = _hyper()
    nll = gp.negative_log_likelihood(X, Y, hyp).item()
    ref = 0.0
    for g in range(2):
        model = gp.ExactGP(X, Y[g : g + 1], gp.Hyper(hyp.log_ls[g : g + 1], hyp.log_lam[g : g + 1], hyp.log_sn[g : g + 1]))
        L = model.L[0].numpy()
        y = Y[g].numpy()
        K = L @ L.T
        ref += 0.5 * (y @ np.linalg.solve(K, y) + np.linalg.slogdet(K)[1])
    assert nll == pytest.approx(ref / 30, rel=1e-10)


def test_sor_approaches_exact_gp_with_more_inducing_points():
    X, Y = _data(n=120)
    hyp = _hyper()
    exact_mean, _ = gp.ExactGP(X, Y, hyp).predict(X[:40])
    errors = []
    for m in (5, 20, 120):
        idx = gp.select_inducing(X, hyp, m)
        U = torch.stack([X[idx[g]] for g in range(2)])
        mean, var = gp.SoRGP(X, Y, hyp, U).predict(X[:40])
        assert torch.all(var >= 0)
        errors.append(float((mean - exact_mean).abs().max()))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-4  # all points as regressors: SoR mean = exact mean (up to the jitter)


def test_gp_plus_prior_beats_prior_alone_on_held_out_transitions():
    params = load_stage("v2").robot_parameters("pendubot")
    rng = np.random.default_rng(1)
    plant = SimulatorTrials("v2", "pendubot")
    train = plant.run(Sequence(rng.uniform(-1.5, 1.5, 150)), 3.0)
    test = plant.run(Sequence(rng.uniform(-1.5, 1.5, 100)), 2.0)
    model = SpeedIntegrationModel(params, base_model(n_inducing=60, hyper_steps=100))
    model.fit(*train.transitions(), rng)
    X, U, Xn = test.transitions()
    x = torch.as_tensor(X)
    u = torch.as_tensor(U)
    true = torch.as_tensor(Xn[:, 2:] - X[:, 2:]).T
    with torch.no_grad():
        prior = model.prior_mean(x, u)
        mean, _ = model.delta(x, u)
    err_prior = float(torch.sqrt(((prior - true) ** 2).mean()))
    err_gp = float(torch.sqrt(((mean - true) ** 2).mean()))
    assert err_gp < 0.3 * err_prior
    assert gp_input(x, u).shape == (len(u), 7)
    # sin before cos in the GP input
    assert torch.allclose(gp_input(x, u)[:, 2], torch.sin(x[:, 0]))
