"""Sum-of-Gaussians policy with angle features (MC-PILCO, report eq. 9), torch (training) and numpy (deployment).

Features phi(x) = [q1', q2', cos q1, cos q2, sin q1, sin q2] (cosine before sine). With length-scales l (shared by
all bases), centres c_j and weights w_j (the layout of the published ``policy_1_5NM`` files, baselines.md D.8):

    s = phi / l,   a = sum_j w_j exp(-||c_j / l - s||^2),   u = u_M tanh(a / u_M)   [Nm]

No factor 1/2, no bias. Dropout (training only) multiplies the basis activations by a Bernoulli mask / (1 - p).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from controllers.mcpilco.kernels import squared_distances, weighted_row_sums

if TYPE_CHECKING:  # torch is imported where it is used, so the numpy deployment does not load it
    import torch

N_FEATURES = 6


def features_torch(x: torch.Tensor) -> torch.Tensor:
    """x [N, 4] -> phi [N, 6]."""
    import torch

    q = x[:, :2]
    return torch.cat([x[:, 2:], torch.cos(q), torch.sin(q)], 1)


def features_numpy(x: np.ndarray) -> np.ndarray:
    """x [n, 4] -> phi [n, 6]."""
    q = x[:, :2]
    return np.concatenate([x[:, 2:], np.cos(q), np.sin(q)], 1)


def policy_apply(
    x: torch.Tensor,
    log_lengthscales: torch.Tensor,
    centers: torch.Tensor,
    linear_weights: torch.Tensor,
    u_max: float,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """The policy as a pure function: x [N, 4] -> u [N] (mask [N, Nb] scaled by 1/(1-p), or None)."""
    import torch

    inv = torch.exp(-log_lengthscales)
    s = features_torch(x) * inv
    c = centers * inv
    d2 = (s * s).sum(1, keepdim=True) + (c * c).sum(1)[None, :] - 2.0 * s @ c.T
    act = torch.exp(-torch.clamp(d2, min=0.0))
    if mask is not None:
        act = act * mask
    a = act @ linear_weights
    return u_max * torch.tanh(a / u_max)


class TorchPolicy:
    """Trainable parameters ``log_lengthscales [6]``, ``centers [Nb, 6]``, ``linear_weights [Nb]`` (leaf tensors)."""

    def __init__(self, log_lengthscales: torch.Tensor, centers: torch.Tensor, linear_weights: torch.Tensor, u_max: float):
        self.log_lengthscales = log_lengthscales.detach().clone().requires_grad_(True)
        self.centers = centers.detach().clone().requires_grad_(True)
        self.linear_weights = linear_weights.detach().clone().requires_grad_(True)
        self.u_max = float(u_max)

    @classmethod
    def random(cls, n_basis: int, u_max: float, gen: torch.Generator, vel_range: float = 2.0 * math.pi) -> TorchPolicy:
        """The report's initialisation: weights ~ U(-u_M, u_M); velocity centres ~ U(-vel_range, vel_range);
        angle centres (cos th, sin th) with th ~ U(-pi, pi) per joint (uniform over the image of phi); l = 1."""
        import torch

        dt = torch.float64
        w = (2.0 * torch.rand(n_basis, generator=gen, dtype=dt) - 1.0) * u_max
        vel = (2.0 * torch.rand(n_basis, 2, generator=gen, dtype=dt) - 1.0) * vel_range
        th = (2.0 * torch.rand(n_basis, 2, generator=gen, dtype=dt) - 1.0) * math.pi
        centers = torch.cat([vel, torch.cos(th), torch.sin(th)], 1)
        return cls(torch.zeros(N_FEATURES, dtype=dt), centers, w, u_max)

    def parameters(self) -> list[torch.Tensor]:
        return [self.log_lengthscales, self.centers, self.linear_weights]

    def __call__(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """x [N, 4] -> u [N]; ``mask`` [N, Nb] already scaled by 1/(1-p) (None: no dropout)."""
        return policy_apply(x, self.log_lengthscales, self.centers, self.linear_weights, self.u_max, mask)

    def arrays(self) -> dict[str, np.ndarray]:
        """The npz layout: log_lengthscales (6,), centers (Nb, 6), linear_weights (Nb,)."""
        return {
            "log_lengthscales": self.log_lengthscales.detach().numpy().copy(),
            "centers": self.centers.detach().numpy().copy(),
            "linear_weights": self.linear_weights.detach().numpy().copy(),
        }

    def state(self) -> list[torch.Tensor]:
        return [p.detach().clone() for p in self.parameters()]

    def load_state(self, state: list[torch.Tensor]) -> None:
        import torch

        with torch.no_grad():
            for p, v in zip(self.parameters(), state):
                p.copy_(v)


class NumpyPolicy:
    """Deployment form of the same policy, vectorised over states: ``__call__(X [n, 4]) -> u [n]``."""

    def __init__(self, log_lengthscales: np.ndarray, centers: np.ndarray, linear_weights: np.ndarray, u_max: float):
        self.inv_ls = np.exp(-np.asarray(log_lengthscales, dtype=float))
        self.cs = np.asarray(centers, dtype=float) * self.inv_ls  # [Nb, 6]
        self.w = np.asarray(linear_weights, dtype=float)
        self.u_max = float(u_max)

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], u_max: float) -> NumpyPolicy:
        return cls(arrays["log_lengthscales"], arrays["centers"], arrays["linear_weights"], u_max)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """u [n] for states X [n, 4]: compiled squared distances and row sums, numpy's exp and tanh; bit-identical
        to :meth:`call_numpy` and row-independent (:mod:`controllers.mcpilco.kernels`)."""
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
        d2 = np.empty((len(X), len(self.w)))
        squared_distances(X, self.inv_ls, np.ascontiguousarray(self.cs.T), d2)
        a = np.empty(len(X))
        weighted_row_sums(np.exp(-d2), np.ascontiguousarray(self.w), a)
        return self.u_max * np.tanh(a / self.u_max)

    def call_numpy(self, X: np.ndarray) -> np.ndarray:
        """The array form of :meth:`__call__` (the reference for the compiled path)."""
        s = features_numpy(np.atleast_2d(np.asarray(X, dtype=float))) * self.inv_ls
        # squared distances feature by feature and a reduction along the basis axis: every row is computed the
        # same way whatever the batch size (no matrix product, whose BLAS kernel depends on it)
        d2 = (s[:, None, 0] - self.cs[None, :, 0]) ** 2
        for j in range(1, s.shape[1]):
            d2 = d2 + (s[:, None, j] - self.cs[None, :, j]) ** 2
        a = np.sum(np.exp(-d2) * self.w, axis=1)
        return self.u_max * np.tanh(a / self.u_max)
