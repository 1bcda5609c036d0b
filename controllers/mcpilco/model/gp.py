"""Gaussian-process regression for MC-PILCO: squared-exponential kernel, exact GP and Subset of Regressors (SoR).

All functions are batched over G independent GPs (one per velocity component) that share the same inputs:
inputs ``X [n, d]``, targets ``Y [G, n]`` (already minus the prior mean), hyper-parameters per GP.

Kernel (MERL convention, **no factor 1/2** in the exponent): k(x, x') = lambda * exp(-sum_d (x_d - x'_d)^2 / l_d^2).
Linear algebra uses Cholesky factors and ``cholesky_solve`` / ``solve_triangular`` only (no explicit inverses of
kernel matrices). Predictive variances are *latent* variances (no sigma_n^2), clamped at a floor.
"""

from __future__ import annotations

import dataclasses

import torch

#: relative jitter added to kernel diagonals [lambda units]
JITTER = 1e-8
#: floor of the noise standard deviation [target units]
SIGMA_N_MIN = 1e-4
#: floor of predicted latent variances (keeps sqrt differentiable)
VAR_MIN = 1e-12


@dataclasses.dataclass
class Hyper:
    """Hyper-parameters of G GPs on d inputs: ``log_ls [G, d]`` (length-scales), ``log_lam [G]`` (kernel
    amplitude lambda), ``log_sn [G]`` (noise std sigma_n = SIGMA_N_MIN + exp(log_sn))."""

    log_ls: torch.Tensor
    log_lam: torch.Tensor
    log_sn: torch.Tensor

    def sigma_n(self) -> torch.Tensor:
        return SIGMA_N_MIN + torch.exp(self.log_sn)

    def detached(self) -> Hyper:
        return Hyper(self.log_ls.detach().clone(), self.log_lam.detach().clone(), self.log_sn.detach().clone())

    def parameters(self) -> list[torch.Tensor]:
        return [self.log_ls, self.log_lam, self.log_sn]


def init_hyper(X: torch.Tensor, Y: torch.Tensor) -> Hyper:
    """Data-scaled initial hyper-parameters: l_d = 2 std(X_d) (at least 0.3), lambda = var(Y), sigma_n = 0.1 std(Y)."""
    G = Y.shape[0]
    ls = torch.clamp(2.0 * X.std(0), min=0.3)
    yv = torch.clamp(Y.var(1), min=1e-8)
    return Hyper(
        log_ls=torch.log(ls).expand(G, -1).clone(),
        log_lam=torch.log(yv),
        log_sn=torch.log(0.1 * torch.sqrt(yv)),
    )


def se_kernel(A: torch.Tensor, B: torch.Tensor, log_ls: torch.Tensor, log_lam: torch.Tensor) -> torch.Tensor:
    """K[g, i, j] = lambda_g exp(-||(A_i - B_j) / l_g||^2). A [n, d] or [G, n, d]; B [m, d] or [G, m, d] -> [G, n, m]."""
    ls = torch.exp(log_ls)[:, None, :]
    a = (A if A.dim() == 3 else A[None]) / ls
    b = (B if B.dim() == 3 else B[None]) / ls
    d2 = (a * a).sum(-1)[:, :, None] + (b * b).sum(-1)[:, None, :] - 2.0 * a @ b.transpose(1, 2)
    return torch.exp(log_lam)[:, None, None] * torch.exp(-torch.clamp(d2, min=0.0))


def negative_log_likelihood(X: torch.Tensor, Y: torch.Tensor, hyp: Hyper) -> torch.Tensor:
    """Exact negative log marginal likelihood summed over the G GPs (constant dropped), divided by n:
    (1/n) sum_g 1/2 [y^T K^-1 y + log|K|], K = K_XX + sigma_n^2 I."""
    n = X.shape[0]
    K = se_kernel(X, X, hyp.log_ls, hyp.log_lam)
    sn2 = hyp.sigma_n() ** 2
    eye = torch.eye(n, dtype=X.dtype)
    K = K + (sn2[:, None, None] + JITTER * torch.exp(hyp.log_lam)[:, None, None]) * eye
    L = torch.linalg.cholesky(K)
    alpha = torch.cholesky_solve(Y[:, :, None], L)
    fit = (Y[:, :, None] * alpha).sum((1, 2))
    logdet = 2.0 * torch.log(torch.diagonal(L, dim1=1, dim2=2)).sum(1)
    return 0.5 * (fit + logdet).sum() / n


def fit_hyper(X: torch.Tensor, Y: torch.Tensor, hyp: Hyper, steps: int = 300, lr: float = 0.05) -> list[float]:
    """Adam on the exact NLL over all given data (full batch); updates ``hyp`` in place, returns the loss trace."""
    params = [p.detach().clone().requires_grad_(True) for p in hyp.parameters()]
    work = Hyper(*params)
    opt = torch.optim.Adam(params, lr=lr)
    trace: list[float] = []
    for _ in range(steps):
        opt.zero_grad()
        loss = negative_log_likelihood(X, Y, work)
        loss.backward()
        opt.step()
        trace.append(float(loss.detach()))
    hyp.log_ls, hyp.log_lam, hyp.log_sn = (p.detach() for p in params)
    return trace


class ExactGP:
    """Exact GP posterior (for tests and small data): mean K*X alpha, latent var k** - k*X K^-1 kX*."""

    def __init__(self, X: torch.Tensor, Y: torch.Tensor, hyp: Hyper):
        self.X, self.hyp = X, hyp
        n = X.shape[0]
        K = se_kernel(X, X, hyp.log_ls, hyp.log_lam)
        K = K + (hyp.sigma_n() ** 2 + JITTER * torch.exp(hyp.log_lam))[:, None, None] * torch.eye(n, dtype=X.dtype)
        self.L = torch.linalg.cholesky(K)
        self.alpha = torch.cholesky_solve(Y[:, :, None], self.L)[:, :, 0]

    def predict(self, Xs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Xs [m, d] -> (mean [G, m], latent variance [G, m])."""
        Ks = se_kernel(Xs, self.X, self.hyp.log_ls, self.hyp.log_lam)  # [G, m, n]
        mean = (Ks @ self.alpha[:, :, None])[:, :, 0]
        V = torch.linalg.solve_triangular(self.L, Ks.transpose(1, 2), upper=False)
        var = torch.exp(self.hyp.log_lam)[:, None] - (V * V).sum(1)
        return mean, torch.clamp(var, min=VAR_MIN)


def select_inducing(X: torch.Tensor, hyp: Hyper, m: int, threshold: float = 0.0) -> torch.Tensor:
    """Greedy selection of inducing inputs per GP (largest latent posterior std given those already chosen, i.e. a
    pivoted Cholesky of K_XX), at most m points, stopping when the std falls below ``threshold`` * sqrt(lambda).
    Returns indices [G, m'] (m' <= m, the same count for all GPs: the largest needed, so none is cut short)."""
    G, n = hyp.log_ls.shape[0], X.shape[0]
    m = min(m, n)
    out = []
    counts = []
    with torch.no_grad():
        for g in range(G):
            lam = float(torch.exp(hyp.log_lam[g]))
            diag = torch.full((n,), lam, dtype=X.dtype)
            rows = torch.zeros((m, n), dtype=X.dtype)
            idx: list[int] = []
            count = m
            for k in range(m):
                j = int(torch.argmax(diag))
                if k > 0 and diag[j] <= (threshold**2) * lam and count == m:
                    count = k
                idx.append(j)
                if diag[j] > 1e-12 * lam:  # else the data are exhausted: just fill up the count
                    kj = se_kernel(X[j : j + 1], X, hyp.log_ls[g : g + 1], hyp.log_lam[g : g + 1])[0, 0]
                    r = (kj - rows[:k].T @ rows[:k, j]) / torch.sqrt(diag[j])
                    rows[k] = r
                    diag = diag - r * r
                diag[j] = -1.0
            out.append(idx)
            counts.append(count)
    keep = max(counts)
    return torch.tensor([row[:keep] for row in out], dtype=torch.long)


class SoRGP:
    """Subset-of-Regressors posterior with inducing inputs U_g (per GP, [G, M, d]):
    Sigma = (K_UU + sigma^-2 K_UX K_XU)^-1, alpha = sigma^-2 Sigma K_UX y, mean = k*U alpha, var = k*U Sigma kU*.

    Computed in the well-conditioned form A = sigma^2 K_UU + K_UX K_XU (Cholesky L), alpha = A^-1 K_UX y and
    var = sigma^2 ||L^-1 kU*||^2. ``Linv`` (the inverse of the triangular factor, from a triangular solve) is kept
    so the particle rollout needs only matrix products.
    """

    def __init__(self, X: torch.Tensor, Y: torch.Tensor, hyp: Hyper, U: torch.Tensor):
        self.hyp = hyp
        self.U = U
        G, M, _ = U.shape
        Kuu = se_kernel(U, U, hyp.log_ls, hyp.log_lam)
        Kux = se_kernel(U, X[None].expand(G, -1, -1), hyp.log_ls, hyp.log_lam)
        sn2 = (hyp.sigma_n() ** 2)[:, None, None]
        eye = torch.eye(M, dtype=X.dtype)
        lam = torch.exp(hyp.log_lam)[:, None, None]
        A = sn2 * (Kuu + 1e-6 * lam * eye) + Kux @ Kux.transpose(1, 2)
        # relative jitter: redundant inducing points make A rank-deficient in floating point
        A = A + 1e-10 * torch.diagonal(A, dim1=1, dim2=2).mean(1)[:, None, None] * eye
        self.L = torch.linalg.cholesky(A)
        self.alpha = torch.cholesky_solve(Kux @ Y[:, :, None], self.L)[:, :, 0]  # [G, M]
        self.Linv = torch.linalg.solve_triangular(self.L, eye.expand(G, M, M), upper=False)  # [G, M, M]
        self.sn2 = sn2[:, 0, 0]
        # pre-scaled inducing inputs for fast kernels in rollouts
        self.inv_ls = torch.exp(-hyp.log_ls)[:, None, :]  # [G, 1, d]
        self.Us = U * self.inv_ls  # [G, M, d]
        self.Us_sq = (self.Us * self.Us).sum(-1)[:, None, :]  # [G, 1, M]
        self.lam = torch.exp(hyp.log_lam)[:, None, None]
        self.var_factor = self.sn2[:, None, None] ** 0.5 * self.Linv  # [G, M, M]

    def tensors(self) -> tuple[torch.Tensor, ...]:
        """The constant tensors of a prediction (inv_ls, Us, Us_sq, lam, alpha, var_factor), for ``sor_predict``."""
        return (self.inv_ls, self.Us, self.Us_sq, self.lam, self.alpha, self.var_factor)

    def predict(self, Xs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Xs [N, d] -> (mean [G, N], latent variance [G, N]); differentiable in Xs."""
        return sor_predict(Xs, self.tensors())


def sor_predict(Xs: torch.Tensor, tensors: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """SoR mean and latent variance from :meth:`SoRGP.tensors` (a pure function, so it can be compiled)."""
    inv_ls, Us, Us_sq, lam, alpha, var_factor = tensors
    a = Xs[None] * inv_ls  # [G, N, d]
    d2 = (a * a).sum(-1, keepdim=True) + Us_sq - 2.0 * a @ Us.transpose(1, 2)
    K = lam * torch.exp(-torch.clamp(d2, min=0.0))  # [G, N, M]
    mean = (K @ alpha[:, :, None])[:, :, 0]
    V = var_factor @ K.transpose(1, 2)  # [G, M, N]
    var = (V * V).sum(1)
    return mean, torch.clamp(var, min=VAR_MIN)
