"""LQR stabiliser about the upright equilibrium (baselines.md D.2).

The plant is linearised exactly (:func:`simulator.plant.linear_matrices`) at the goal ``x_g`` (default
[pi, 0, 0, 0]) with u = 0, in continuous time: x' ~ A (x - x_g) + B u, A [4, 4], B [4, 2]. The passive joint's
column of B is zero (its actuation is 0), and the full 2x2 R is used, so the gain row of the passive joint is
zero. The continuous algebraic Riccati equation

    A^T S + S A - S B R^-1 B^T S + Q = 0,    K = R^-1 B^T S,

gives the control law u = -K (y - x_g), whose closed loop x' = (A - B K) x has the eigenvalues E. ``y`` is the
state with the angles wrapped around the goal (see :func:`wrap_to_goal`). Outside the quadratic bowl
{(y - x_g)^T S (y - x_g) <= cost_to_go_cut} the controller gives up and outputs ``failure_value``; the result
is clipped to the plant's torque limits [Nm] (the passive joint's limit is 0).

K and S are computed from the configuration (``lqr.yml``) when the controller is built, never pasted.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import BatchController
from simulator import plant
from simulator.errors import LQRConfigError
from simulator.jit import njit
from simulator.parameters import ModelParameters

GOAL = (np.pi, 0.0, 0.0, 0.0)


def weight_matrix(value: Any, n: int, name: str) -> np.ndarray:
    """A weight given as a diagonal (list of n numbers) or a full n x n matrix, as a float array (n, n)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise LQRConfigError(
            f"{name} must be {n} diagonal entries or a {n}x{n} matrix, got shape {arr.shape}"
        )
    return arr


def lqr_gains(
    params: ModelParameters, Q: Any, R: Any, goal: Sequence[float] = GOAL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time LQR at ``goal`` with u = 0: returns (K [2, 4], S [4, 4], E [4]).

    Convention u = -K (x - goal). ``Q`` [4, 4] (or its diagonal) weights the state error, ``R`` [2, 2] (or its
    diagonal) the torques; S solves the CARE, E are the closed-loop eigenvalues of A - B K (1/s).
    """
    Qm = weight_matrix(Q, 4, "Q")
    Rm = weight_matrix(R, 2, "R")
    if np.any(np.linalg.eigvalsh(0.5 * (Rm + Rm.T)) <= 0.0):
        raise LQRConfigError("R must be positive definite")
    A, B = plant.linear_matrices(np.asarray(goal, dtype=float), np.zeros(2), params)
    K, S = _care_solution(A, B, Qm, Rm)
    E = np.linalg.eigvals(A - B @ K)
    return K, S, E


def cache_dir() -> Path | None:
    """Where :func:`_care_solution` keeps its results: ``$DPBENCH_CACHE_DIR`` (``off``: nowhere), else
    ``$XDG_CACHE_HOME/dpbench`` or ``~/.cache/dpbench``."""
    env = os.environ.get("DPBENCH_CACHE_DIR")
    if env == "off":
        return None
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dpbench"


def _versions() -> bytes:
    from importlib import metadata

    out = [np.__version__]
    try:
        out.append(metadata.version("scipy"))
    except metadata.PackageNotFoundError:
        out.append("none")
    return " ".join(out).encode()


def _care_solution(A: np.ndarray, B: np.ndarray, Qm: np.ndarray, Rm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, S) of the CARE: scipy's ``solve_continuous_are`` (S symmetrised) and ``solve(R, B^T S)``. A solution is
    kept in :func:`cache_dir` (an npz of the inputs and the results, named by a hash of the inputs and of numpy's
    and scipy's versions) and read back, bit for bit, by a later process with the same inputs, which then need not
    import scipy (about 0.2 s of every benchmark process). A file whose inputs differ, or that cannot be read, is
    ignored and written anew."""
    inputs = {"A": A, "B": B, "Q": Qm, "R": Rm}
    h = hashlib.sha256(_versions())
    for name, m in inputs.items():
        m = np.ascontiguousarray(m, dtype=float)
        h.update(f"{name}{m.shape}".encode())
        h.update(m.tobytes())
    folder = cache_dir()
    path = None if folder is None else folder / f"care_{h.hexdigest()[:32]}.npz"
    if path is not None:
        try:
            with np.load(path, allow_pickle=False) as z:
                if all(np.array_equal(z[k], v) for k, v in inputs.items()):
                    return z["K"].copy(), z["S"].copy()
        except (OSError, ValueError, KeyError, EOFError):
            pass
    from scipy.linalg import solve, solve_continuous_are

    S = solve_continuous_are(A, B, Qm, Rm)
    S = 0.5 * (S + S.T)
    K = solve(Rm, B.T @ S, assume_a="sym")
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".care_", suffix=".npz")
            with os.fdopen(fd, "wb") as f:
                np.savez(f, K=K, S=S, **inputs)
            os.replace(tmp, path)
        except OSError:  # a read-only home: solved again next time
            pass
    return K, S


def wrap_to_goal(X: np.ndarray, goal: Sequence[float] = GOAL) -> np.ndarray:
    """Angles of X [n, 4] wrapped as the reference LQR does: q1 -> (q1 + pi - g0) mod 2 pi - (pi - g0), i.e.
    into [g0 - pi, g0 + pi); q2 -> (q2 + pi) mod 2 pi - pi in [-pi, pi); velocities unchanged."""
    Y = np.array(X, dtype=float, copy=True)
    g0 = float(goal[0])
    Y[:, 0] = np.mod(Y[:, 0] + np.pi - g0, 2.0 * np.pi) - (np.pi - g0)
    Y[:, 1] = np.mod(Y[:, 1] + np.pi, 2.0 * np.pi) - np.pi
    return Y


def quadratic_form(S: np.ndarray, E: np.ndarray) -> np.ndarray:
    """e_i^T S e_i for every row of E [n, 4] -> [n], written out term by term so that each row's result does
    not depend on the batch size (bit-identical single and batch evaluation); compiled (:func:`_quadratic_rows`)."""
    E = np.ascontiguousarray(E, dtype=float)
    out = np.empty(len(E))
    _quadratic_rows(np.ascontiguousarray(S, dtype=float), E, out)
    return out


@njit(cache=True, inline="always")
def _quadratic_row(S, e0, e1, e2, e3):
    """e^T S e for one error e, as ``sum_i e_i (S_i0 e0 + S_i1 e1 + S_i2 e2 + S_i3 e3)`` from 0.0, left to right."""
    total = 0.0
    total = total + e0 * (S[0, 0] * e0 + S[0, 1] * e1 + S[0, 2] * e2 + S[0, 3] * e3)
    total = total + e1 * (S[1, 0] * e0 + S[1, 1] * e1 + S[1, 2] * e2 + S[1, 3] * e3)
    total = total + e2 * (S[2, 0] * e0 + S[2, 1] * e1 + S[2, 2] * e2 + S[2, 3] * e3)
    total = total + e3 * (S[3, 0] * e0 + S[3, 1] * e1 + S[3, 2] * e2 + S[3, 3] * e3)
    return total


@njit(cache=True)
def _quadratic_rows(S, E, out):
    for r in range(E.shape[0]):
        out[r] = _quadratic_row(S, E[r, 0], E[r, 1], E[r, 2], E[r, 3])


@njit(cache=True, inline="always")
def _lqr_torques(x0, x1, x2, x3, goal, K, S, cut, failure_value, tl):
    """The LQR's two torques for one state, the same arithmetic as the array form (:func:`wrap_to_goal`,
    :func:`gain_times`, :func:`quadratic_form`, numpy's clip)."""
    two_pi = 2.0 * np.pi
    g0 = goal[0]
    e0 = (np.mod(x0 + np.pi - g0, two_pi) - (np.pi - g0)) - goal[0]
    e1 = (np.mod(x1 + np.pi, two_pi) - np.pi) - goal[1]
    e2 = x2 - goal[2]
    e3 = x3 - goal[3]
    fail = _quadratic_row(S, e0, e1, e2, e3) > cut
    u0 = 0.0
    u1 = 0.0
    for a in range(2):
        u = -(K[a, 0] * e0 + K[a, 1] * e1 + K[a, 2] * e2 + K[a, 3] * e3)
        if fail:
            u = failure_value
        lo = -tl[a]
        hi = tl[a]
        if not np.isnan(u):  # numpy's clip: max then min, NaN propagated (not max()/min(): signed zeros)
            u = u if u > lo else lo  # noqa: FURB136
            u = u if u < hi else hi  # noqa: FURB136
        if a == 0:
            u0 = u
        else:
            u1 = u
    return u0, u1


@njit(cache=True)
def _lqr_rows(X, goal, K, S, cut, failure_value, tl, out):
    """:meth:`LQRController.get_control_batch` row by row (:func:`_lqr_torques`)."""
    for r in range(X.shape[0]):
        out[r, 0], out[r, 1] = _lqr_torques(X[r, 0], X[r, 1], X[r, 2], X[r, 3], goal, K, S, cut, failure_value, tl)


def gain_times(K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """K e for every row: K [2, 4] (shared) or [n, 2, 4] (per row), E [n, 4] -> [n, 2], term by term (see
    :func:`quadratic_form`)."""
    K = np.asarray(K)
    out = np.empty((len(E), 2))
    for a in range(2):
        k = K[..., a, :]
        out[:, a] = k[..., 0] * E[:, 0] + k[..., 1] * E[:, 1] + k[..., 2] * E[:, 2] + k[..., 3] * E[:, 3]
    return out


class LQRController(BatchController):
    """u = -K (y - goal), clipped to the torque limits; ``failure_value`` outside the cost-to-go cut.

    Parameters: the nominal plant ``params`` (torque limits from it), weights ``Q`` [4, 4] and ``R`` [2, 2]
    (or diagonals), ``goal`` [4], ``cost_to_go_cut`` (dimensionless, the largest (y-g)^T S (y-g) still
    controlled) and ``failure_value`` [Nm] (both torques, before clipping; NaN propagates). Attributes K [2,
    4], S [4, 4], E [4]. Stateless: ``reset_batch`` does nothing.
    """

    pause_kind = "stateless"

    def __init__(
        self,
        params: ModelParameters,
        Q: Any,
        R: Any,
        goal: Sequence[float] = GOAL,
        cost_to_go_cut: float = 1000.0,
        failure_value: float = 0.0,
    ):
        self.params = params
        self.goal = np.asarray(goal, dtype=float).reshape(4)
        self.K, self.S, self.E = lqr_gains(params, Q, R, self.goal)
        self.cost_to_go_cut = float(cost_to_go_cut)
        self.failure_value = float(failure_value)
        self.torque_limit = np.asarray(params.torque_limit, dtype=float)

    def reset_batch(self, n: int) -> None:
        pass

    def error(self, X: np.ndarray) -> np.ndarray:
        """Wrapped state error y - goal [n, 4] of states X [n, 4]."""
        return wrap_to_goal(np.asarray(X, dtype=float), self.goal) - self.goal

    def cost_to_go(self, X: np.ndarray) -> np.ndarray:
        """(y - goal)^T S (y - goal) [n] of states X [n, 4] (angles wrapped as in :func:`wrap_to_goal`)."""
        return quadratic_form(self.S, self.error(X))

    def get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        """Torques [n, 2] Nm for states X [n, 4]: u = -K e, ``failure_value`` where e^T S e > cut, clipped
        (one compiled call, :func:`_lqr_rows`; the array form is :meth:`get_control_batch_numpy`)."""
        X = np.ascontiguousarray(X, dtype=float)
        out = np.empty((len(X), 2))
        _lqr_rows(X, self.goal, self.K, self.S, self.cost_to_go_cut, self.failure_value, self.torque_limit, out)
        return out

    def get_control_batch_numpy(self, t: float, X: np.ndarray) -> np.ndarray:
        """The same torques with numpy array operations (reference for the compiled path)."""
        E = self.error(X)
        u = -gain_times(self.K, E)
        u[quadratic_form(self.S, E) > self.cost_to_go_cut] = self.failure_value
        return np.clip(u, -self.torque_limit, self.torque_limit)


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> LQRController:
    """The registry's LQR: Q, R, goal, cost_to_go_cut and failure_value from ``lqr.yml`` (``config``)."""
    return LQRController(
        params,
        Q=config.get("Q", [0.97, 0.93, 0.39, 0.26]),
        R=config.get("R", [0.11, 0.11]),
        goal=config.get("goal", GOAL),
        cost_to_go_cut=config.get("cost_to_go_cut", 1000.0),
        failure_value=config.get("failure_value", 0.0),
    )
