"""Sum-of-Gaussians policy with angle features (MC-PILCO, report eq. 9), torch (training) and numpy (deployment).

Features phi(x) = [q1', q2', cos q1, cos q2, sin q1, sin q2] (cosine before sine). With length-scales l (shared by
all bases), centres c_j and weights w_j (the layout of the published ``policy_1_5NM`` files, baselines.md D.8):

    s = phi / l,   a = sum_j w_j exp(-||c_j / l - s||^2),   u = u_M tanh(a / u_M)   [Nm]

No factor 1/2, no bias. Dropout (training only) multiplies the basis activations by a Bernoulli mask / (1 - p).

Optional balance head (our extension, ``balance_gain`` k [4] and ``balance_log_width`` log sigma [4] in the npz):
a gated linear feedback about the upright that takes over from the sum of Gaussians near the top,

    e = [wrap(q1 - pi), wrap(q2), q1', q2'],   g = exp(-1/2 sum_i (e_i / sigma_i)^2),
    a = (1 - g) a_rbf + g k.e,   u = u_M tanh(a / u_M)

(wrap to (-pi, pi] by atan2). A sum of broad Gaussians cannot make the ~30 Nm/rad slope that balancing at the top
needs (docs/notebook/mcpilco/2026-12-22-trained-policies.md, "Self-balancing policy"); the head can, and it is trained like every other policy
parameter by the particle rollouts. Policies without the head keys are the plain form, bit for bit. In training the
gain is held as k / GAIN_SCALE, so that Adam's step of about lr per step moves k by GAIN_SCALE x lr.

Deployment only (:meth:`NumpyPolicy.with_gated_head`, the ``balance_head_level`` option of ``deploy.yml``): a head
whose gate has a full precision matrix W instead of the diagonal widths, g = exp(-1/2 e^T W e); the deployment
puts there the stabiliser's Riccati ellipse, W = S / (level rho), and its gain (:func:`controllers.mcpilco.deployment.deploy`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from controllers.mcpilco.policy.files import HEAD_KEYS
from controllers.mcpilco.policy.kernels import (
    head_angles,
    head_blend,
    head_gate_exponent,
    squared_distances,
    weighted_row_sums,
)

if TYPE_CHECKING:  # torch is imported where it is used, so the numpy deployment does not load it
    import torch

N_FEATURES = 6
#: the balance head's gain is optimised in units of this many Nm per rad (rad/s)
GAIN_SCALE = 40.0


def head_error_torch(x: torch.Tensor) -> torch.Tensor:
    """x [N, 4] -> e [N, 4] = [wrap(q1 - pi), wrap(q2), q1', q2'] (wrapped by atan2 into (-pi, pi])."""
    import torch

    s1, c1 = torch.sin(x[:, 0]), torch.cos(x[:, 0])
    return torch.stack([torch.atan2(-s1, -c1), torch.atan2(torch.sin(x[:, 1]), torch.cos(x[:, 1])), x[:, 2], x[:, 3]], 1)


def head_error_numpy(x: np.ndarray) -> np.ndarray:
    """x [n, 4] -> e [n, 4], as :func:`head_error_torch`."""
    return np.stack([np.arctan2(-np.sin(x[:, 0]), -np.cos(x[:, 0])), np.arctan2(np.sin(x[:, 1]), np.cos(x[:, 1])),
                     x[:, 2], x[:, 3]], 1)


def blend_head_numpy(x: np.ndarray, a: np.ndarray, gain: np.ndarray, log_width: np.ndarray) -> np.ndarray:
    """The pre-tanh output with the balance head: (1 - g) a + g k.e (row-independent elementwise arithmetic)."""
    e = head_error_numpy(x)
    z = e * np.exp(-log_width)
    q = z[:, 0] * z[:, 0] + z[:, 1] * z[:, 1] + z[:, 2] * z[:, 2] + z[:, 3] * z[:, 3]
    g = np.exp(-0.5 * q)
    lin = e[:, 0] * gain[0] + e[:, 1] * gain[1] + e[:, 2] * gain[2] + e[:, 3] * gain[3]
    return (1.0 - g) * a + g * lin


def gate_precision_numpy(e: np.ndarray, W: np.ndarray) -> np.ndarray:
    """-1/2 e^T W e per row of e [n, 4], as 16 elementwise products summed in a fixed order (row-independent)."""
    q = np.zeros(len(e))
    for i in range(4):
        for j in range(4):
            q = q + e[:, i] * W[i, j] * e[:, j]
    return -0.5 * q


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
    head: tuple[torch.Tensor, torch.Tensor] | tuple[()] = (),
) -> torch.Tensor:
    """The policy as a pure function: x [N, 4] -> u [N] (mask [N, Nb] scaled by 1/(1-p), or None); ``head``:
    the balance head's (gain / GAIN_SCALE, log width), or () for the plain policy."""
    import torch

    inv = torch.exp(-log_lengthscales)
    s = features_torch(x) * inv
    c = centers * inv
    d2 = (s * s).sum(1, keepdim=True) + (c * c).sum(1)[None, :] - 2.0 * s @ c.T
    act = torch.exp(-torch.clamp(d2, min=0.0))
    if mask is not None:
        act = act * mask
    a = act @ linear_weights
    if head:
        gain_raw, log_width = head
        e = head_error_torch(x)
        g = torch.exp(-0.5 * ((e * torch.exp(-log_width)) ** 2).sum(1))
        a = (1.0 - g) * a + g * (e @ (GAIN_SCALE * gain_raw))
    return u_max * torch.tanh(a / u_max)


class TorchPolicy:
    """Trainable parameters ``log_lengthscales [6]``, ``centers [Nb, 6]``, ``linear_weights [Nb]`` (leaf tensors),
    and with ``head`` = (gain [4], log width [4]) the balance head's (gain held as gain / GAIN_SCALE).
    ``freeze_rbf``: only the head is trained (:meth:`trainable`); ``freeze_widths``: not the head's gate widths;
    ``freeze_gain``: not the head's gain."""

    def __init__(self, log_lengthscales: torch.Tensor, centers: torch.Tensor, linear_weights: torch.Tensor, u_max: float,
                 head: tuple[torch.Tensor, torch.Tensor] | None = None, freeze_rbf: bool = False,
                 freeze_widths: bool = False, freeze_gain: bool = False):
        if freeze_rbf and head is None:
            raise ValueError("freeze_rbf needs a balance head (nothing else would be trained)")
        if freeze_rbf and freeze_widths and freeze_gain:
            raise ValueError("freeze_rbf, freeze_widths and freeze_gain together leave nothing to train")
        rbf_grad = not freeze_rbf
        self.log_lengthscales = log_lengthscales.detach().clone().requires_grad_(rbf_grad)
        self.centers = centers.detach().clone().requires_grad_(rbf_grad)
        self.linear_weights = linear_weights.detach().clone().requires_grad_(rbf_grad)
        self.u_max = float(u_max)
        self.freeze_rbf = bool(freeze_rbf)
        self.head: tuple = ()
        if head is not None:
            gain, log_width = head
            self.head = ((gain.detach().clone() / GAIN_SCALE).requires_grad_(not freeze_gain),
                         log_width.detach().clone().requires_grad_(not freeze_widths))
        self.freeze_widths = bool(freeze_widths) and bool(self.head)
        self.freeze_gain = bool(freeze_gain) and bool(self.head)

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], u_max: float, freeze_rbf: bool = False,
                    freeze_widths: bool = False, freeze_gain: bool = False) -> TorchPolicy:
        """From the npz layout (with the balance head where its keys are present)."""
        import torch

        head = None
        if HEAD_KEYS[0] in arrays:
            head = tuple(torch.as_tensor(np.asarray(arrays[k], dtype=float)) for k in HEAD_KEYS)
        return cls(*(torch.as_tensor(np.asarray(arrays[k], dtype=float)) for k in ("log_lengthscales", "centers",
                                                                                   "linear_weights")),
                   u_max, head, freeze_rbf, freeze_widths, freeze_gain)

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
        """All parameters, in the order the particle steps take them: the three arrays, then the head's."""
        return [self.log_lengthscales, self.centers, self.linear_weights, *self.head]

    def trainable(self) -> list[torch.Tensor]:
        """The parameters the optimiser moves (only the head's with ``freeze_rbf``; not its widths with
        ``freeze_widths``, not its gain with ``freeze_gain``)."""
        out = list(self.head) if self.freeze_rbf else self.parameters()
        return [p for p in out if p.requires_grad]

    def __call__(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """x [N, 4] -> u [N]; ``mask`` [N, Nb] already scaled by 1/(1-p) (None: no dropout)."""
        return policy_apply(x, self.log_lengthscales, self.centers, self.linear_weights, self.u_max, mask, self.head)

    def arrays(self) -> dict[str, np.ndarray]:
        """The npz layout: log_lengthscales (6,), centers (Nb, 6), linear_weights (Nb,) [, balance_gain (4,),
        balance_log_width (4,)]."""
        out = {
            "log_lengthscales": self.log_lengthscales.detach().numpy().copy(),
            "centers": self.centers.detach().numpy().copy(),
            "linear_weights": self.linear_weights.detach().numpy().copy(),
        }
        if self.head:
            out["balance_gain"] = (GAIN_SCALE * self.head[0].detach()).numpy().copy()
            out["balance_log_width"] = self.head[1].detach().numpy().copy()
        return out

    def state(self) -> list[torch.Tensor]:
        return [p.detach().clone() for p in self.parameters()]

    def load_state(self, state: list[torch.Tensor]) -> None:
        import torch

        with torch.no_grad():
            for p, v in zip(self.parameters(), state):
                p.copy_(v)


class NumpyPolicy:
    """Deployment form of the same policy, vectorised over states: ``__call__(X [n, 4]) -> u [n]``."""

    def __init__(self, log_lengthscales: np.ndarray, centers: np.ndarray, linear_weights: np.ndarray, u_max: float,
                 head: tuple[np.ndarray, np.ndarray] | None = None):
        self.inv_ls = np.exp(-np.asarray(log_lengthscales, dtype=float))
        self.cs = np.asarray(centers, dtype=float) * self.inv_ls  # [Nb, 6]
        self.w = np.ascontiguousarray(linear_weights, dtype=float)
        self.u_max = float(u_max)
        self.head = None if head is None else tuple(np.asarray(h, dtype=float).copy() for h in head)
        self.precision: np.ndarray | None = None  # with_gated_head's gate precision W [4, 4] (the head then has no widths)
        self._csT = np.ascontiguousarray(self.cs.T)  # feature-major, as squared_distances reads it
        self._inv_w = None if self.head is None else np.exp(-self.head[1])  # blend_head_numpy's exp(-log_width)

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], u_max: float) -> NumpyPolicy:
        head = tuple(arrays[k] for k in HEAD_KEYS) if HEAD_KEYS[0] in arrays else None
        return cls(arrays["log_lengthscales"], arrays["centers"], arrays["linear_weights"], u_max, head)

    def with_gated_head(self, gain: np.ndarray, precision: np.ndarray) -> NumpyPolicy:
        """A copy of this policy whose balance head (replacing any it has) has the gain ``gain`` [4] and the gate
        exp(-1/2 e^T W e) with the symmetric positive definite ``precision`` W [4, 4]."""
        k = np.asarray(gain, dtype=float).reshape(-1)
        W = np.asarray(precision, dtype=float)
        if k.shape != (4,) or W.shape != (4, 4) or not np.all(np.isfinite(k)) or not np.all(np.isfinite(W)):
            raise ValueError("a gated head needs a finite gain [4] and precision [4, 4]")
        if not np.allclose(W, W.T) or np.linalg.eigvalsh(0.5 * (W + W.T)).min() <= 0.0:
            raise ValueError("the gate's precision matrix must be symmetric positive definite")
        out = NumpyPolicy.__new__(NumpyPolicy)
        out.__dict__.update(self.__dict__)
        out.head = (k.copy(), np.zeros(4))  # the widths are not used: the gate reads ``precision``
        out.precision = np.ascontiguousarray(W)
        out._inv_w = None
        return out

    def head_gate(self, X: np.ndarray) -> np.ndarray | None:
        """The balance head's gate g [n] at states X [n, 4] (None without a head)."""
        if self.head is None:
            return None
        e = head_error_numpy(np.atleast_2d(np.asarray(X, dtype=float)))
        if self.precision is not None:
            return np.exp(gate_precision_numpy(e, self.precision))
        z = e * self._inv_w
        return np.exp(-0.5 * (z * z).sum(1))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """u [n] for states X [n, 4]: compiled squared distances and row sums, numpy's exp and tanh; bit-identical
        to :meth:`call_numpy` and row-independent (:mod:`controllers.mcpilco.policy.kernels`)."""
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
        d2 = np.empty((len(X), len(self.w)))
        squared_distances(X, self.inv_ls, self._csT, d2)
        a = np.empty(len(X))
        weighted_row_sums(np.exp(-d2), self.w, a)
        if self.head is None:
            return self.u_max * np.tanh(a / self.u_max)
        # the head (blend_head_numpy's arithmetic): sin, cos and the sums compiled, arctan2 and exp numpy's
        m = len(X)
        ys, xs = np.empty((2, m)), np.empty((2, m))
        head_angles(X, ys, xs)
        e0, e1 = np.arctan2(ys[0], xs[0]), np.arctan2(ys[1], xs[1])
        if self.precision is not None:
            q = gate_precision_numpy(np.stack([e0, e1, X[:, 2], X[:, 3]], 1), self.precision)
        else:
            q = np.empty(m)
            head_gate_exponent(e0, e1, X, self._inv_w, q)
        arg = np.empty(m)
        head_blend(a, np.exp(q), e0, e1, X, self.head[0], self.u_max, arg)
        return self.u_max * np.tanh(arg)

    def call_numpy(self, X: np.ndarray) -> np.ndarray:
        """The array form of :meth:`__call__` (the reference for the compiled path)."""
        s = features_numpy(np.atleast_2d(np.asarray(X, dtype=float))) * self.inv_ls
        # squared distances feature by feature and a reduction along the basis axis: every row is computed the
        # same way whatever the batch size (no matrix product, whose BLAS kernel depends on it)
        d2 = (s[:, None, 0] - self.cs[None, :, 0]) ** 2
        for j in range(1, s.shape[1]):
            d2 = d2 + (s[:, None, j] - self.cs[None, :, j]) ** 2
        a = np.sum(np.exp(-d2) * self.w, axis=1)
        if self.head is not None and self.precision is not None:
            x = np.atleast_2d(np.asarray(X, dtype=float))
            e = head_error_numpy(x)
            g = np.exp(gate_precision_numpy(e, self.precision))
            k = self.head[0]
            a = (1.0 - g) * a + g * (e[:, 0] * k[0] + e[:, 1] * k[1] + e[:, 2] * k[2] + e[:, 3] * k[3])
        elif self.head is not None:
            a = blend_head_numpy(np.atleast_2d(np.asarray(X, dtype=float)), a, *self.head)
        return self.u_max * np.tanh(a / self.u_max)
