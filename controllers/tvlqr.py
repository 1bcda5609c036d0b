"""Time-varying LQR along a swing-up trajectory, then LQR (baselines.md D.4, ``ilqr_tvlqr_lqr``).

From a nominal trajectory (T [N] s at spacing dt_ref, X [N, 4], U [N, 2] Nm):

* **Riccati recursion** on the raw samples, Euler-discretised with the *table's* step dt_ref (0.001 s for the
  reference, although the controller runs every 0.002 s, quirk Q9): with A_d = I + dt_ref A(x_i, u_i),
  B_d = dt_ref B(x_i, u_i) (exact Jacobians, :func:`simulator.plant.linear_matrices`), P_{N-1} = Qf and for
  i = N-2 ... 0

      K_i = (R + B_d^T P_{i+1} B_d)^-1 B_d^T P_{i+1} A_d,    P_i = Q + A_d^T P_{i+1} (A_d - B_d K_i),

  K_{N-1} = 0. P is symmetrised after every step, which changes nothing in exact arithmetic: in floating
  point the antisymmetric rounding error of this update (the reference does not symmetrise) is propagated by
  A_d^T D (A_d - B_d K) and grows at the open-loop rate of the upright (+9.3 /s for the pendubot); after a few
  seconds of backward recursion near the top it drives K to a wrong fixed point. Along the reference pendubot
  trajectory the two recursions differ by <= 3.4e-3 in K (1.2e-4 relative); the re-simulated run is the same
  to 9e-5 rad, with the same switch time.
  Q = diag(0.64, 0.56, 0.13, 0.037), R = 0.82 I; Qf = the LQR stabiliser's S (pendubot) or
  diag(64, 56, 13, 3.7) (acrobot), see ``tvlqr.yml``.
* **Interpolation**: every column of X, U and every entry of K is fitted by a piecewise cubic
  (:class:`PiecewiseCubic`, 40 chunks of consecutive samples, an independent least-squares cubic per chunk).
* **Control** at time t [s]: tau = min(t, T_last), e = x - X^(tau) with the angle errors wrapped to (-pi, pi],
  u = U^(tau) - K^(tau) e, clipped to the torque limits.

The reference fits each chunk with ``scipy.optimize.curve_fit`` (an iterative solver) in absolute time; here
the same least-squares problem is solved exactly, in a centred and scaled time per chunk (better conditioned,
the same polynomial), all chunks and columns at once. A switch to the LQR of D.2 happens when the epsilon box
holds (pendubot [0.05, 0.05, 0.1, 0.1], acrobot [0.1, 0.1, 0.5, 0.5]).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import BatchController
from controllers.ilqr.trajectory_data import read_gain_table
from controllers.lqr import GOAL, gain_times, weight_matrix
from controllers.riccati import check_trajectory, project_trajectory
from simulator import plant
from simulator.parameters import ModelParameters


class PiecewiseCubic:
    """Piecewise least-squares cubics of the columns of Y [N, m] over T [N] (no continuity between pieces).

    The samples are split like ``np.array_split(range(N), num_break)``; piece j is used for times up to its
    last sample time (the first piece whose last time is >= tau; the last piece beyond). A column that is all
    zero fits to exactly zero.
    """

    def __init__(self, T: np.ndarray, Y: np.ndarray, num_break: int = 40):
        T = np.asarray(T, dtype=float)
        Y = np.asarray(Y, dtype=float).reshape(len(T), -1)
        chunks = np.array_split(np.arange(len(T)), num_break)
        if min(len(c) for c in chunks) < 4:
            raise ValueError(f"{len(T)} samples are too few for {num_break} cubic pieces")
        width = max(len(c) for c in chunks)
        idx = np.stack([np.pad(c, (0, width - len(c)), constant_values=c[-1]) for c in chunks])  # (nb, width)
        valid = np.stack([np.arange(width) < len(c) for c in chunks]).astype(float)  # pad rows get weight 0
        self.ends = T[[c[-1] for c in chunks]]
        self.centres = 0.5 * (T[[c[0] for c in chunks]] + self.ends)
        self.scales = 0.5 * (self.ends - T[[c[0] for c in chunks]])
        s = (T[idx] - self.centres[:, None]) / self.scales[:, None]  # (nb, width) in [-1, 1]
        V = np.stack([s**3, s**2, s, np.ones_like(s)], axis=-1) * valid[..., None]  # (nb, width, 4)
        G = np.einsum("bwi,bwj->bij", V, V)
        rhs = np.einsum("bwi,bwm->bim", V, Y[idx])
        self.coefs = np.linalg.solve(G, rhs)  # (nb, 4, m): s^3, s^2, s, 1

    def __call__(self, tau: float) -> np.ndarray:
        """Values [m] at time tau [s]."""
        j = min(int(np.searchsorted(self.ends, tau, side="left")), len(self.ends) - 1)
        s = (tau - self.centres[j]) / self.scales[j]
        a, b, c, d = self.coefs[j]
        return ((a * s + b) * s + c) * s + d


def tvlqr_gains(
    T: np.ndarray,
    X: np.ndarray,
    U: np.ndarray,
    params: ModelParameters,
    Q: Any,
    R: Any,
    Qf: Any,
    dt: float | None = None,
) -> np.ndarray:
    """Discrete time-varying LQR gains K [N, 2, 4] (u = u_ref - K e) by the backward recursion of the module
    docstring, with step ``dt`` (default T[1] - T[0]); K[N-1] = 0."""
    dt = float(T[1] - T[0]) if dt is None else float(dt)
    Qm, Rm, P = weight_matrix(Q, 4, "Q"), weight_matrix(R, 2, "R"), weight_matrix(Qf, 4, "Qf")
    A, B = plant.linear_matrices(X, U, params)
    Ad = np.eye(4) + dt * A
    Bd = dt * B
    K = np.zeros((len(T), 2, 4))
    for i in range(len(T) - 2, -1, -1):
        PB = P @ Bd[i]
        K[i] = np.linalg.solve(Rm + Bd[i].T @ PB, PB.T @ Ad[i])
        P = Qm + Ad[i].T @ P @ (Ad[i] - Bd[i] @ K[i])
        P = 0.5 * (P + P.T)  # exact arithmetic keeps P symmetric; rounding would not (see module docstring)
    return K


def wrap_error(E: np.ndarray) -> np.ndarray:
    """State errors E [n, 4] with the angle entries wrapped to (-pi, pi] (mod 2 pi, minus 2 pi above pi)."""
    E = np.array(E, dtype=float, copy=True)
    w = np.mod(E[:, :2], 2.0 * np.pi)
    E[:, :2] = np.where(w > np.pi, w - 2.0 * np.pi, w)
    return E


class TVLQRController(BatchController):
    """TVLQR tracking of a nominal trajectory (module docstring). ``params``: the controller's model
    (Jacobians) and torque limits; Q [4, 4], R [2, 2], Qf [4, 4] (or diagonals); ``num_break`` pieces per fit.
    Stateless and vectorised over runs; computes only the rows of ``active`` when given."""

    supports_active = True
    pause_kind = "stateless"

    def __init__(
        self,
        T: Any,
        X: Any,
        U: Any,
        params: ModelParameters,
        Q: Any,
        R: Any,
        Qf: Any,
        num_break: int = 40,
        torque_limit: Sequence[float] | None = None,
    ):
        self.T, self.X, self.U = check_trajectory(T, X, U)
        self.max_t = float(self.T[-1])
        self.K = tvlqr_gains(self.T, self.X, self.U, params, Q, R, Qf)
        self.fit = PiecewiseCubic(self.T, np.hstack([self.X, self.U, self.K.reshape(-1, 8)]), num_break)
        self.torque_limit = np.asarray(
            params.torque_limit if torque_limit is None else torque_limit, dtype=float
        )
        self._cache: tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    @classmethod
    def from_table(cls, table: dict[str, np.ndarray], params: ModelParameters, **kw: Any) -> TVLQRController:
        return cls(table["T"], table["X"], table["U"], params, **kw)

    @classmethod
    def from_csv(cls, path: str | Path, params: ModelParameters, **kw: Any) -> TVLQRController:
        return cls.from_table(read_gain_table(path), params, **kw)

    def reset_batch(self, n: int) -> None:
        pass

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fitted (x_ref [4], u_ref [2], K [2, 4]) at time t [s] (held after the last sample)."""
        if self._cache is None or self._cache[0] != t:
            v = self.fit(min(t, self.max_t))
            self._cache = (t, (v[:4], v[4:6], v[6:].reshape(2, 4)))
        return self._cache[1]

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Torques [n, 2] Nm for measured states X [n, 4]; rows outside ``active`` [n] are zero."""
        X = np.asarray(X, dtype=float)
        out = np.zeros((len(X), 2))
        rows = slice(None) if active is None else np.asarray(active, dtype=bool)
        Xa = X[rows]
        if len(Xa):
            x_ref, u_ref, K = self.reference(t)
            u = u_ref - gain_times(K, wrap_error(Xa - x_ref))
            out[rows] = np.clip(u, -self.torque_limit, self.torque_limit)
        return out


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """TVLQR along the project's own iLQR trajectory + the LQR of ``lqr.yml``, switched by the epsilon box.
    ``Qf: lqr`` in ``tvlqr.yml`` takes the stabiliser's S."""
    from controllers import lqr
    from controllers.registry import controller_config
    from controllers.switching import SwitchingController, epsilon_box

    table = project_trajectory(robot)
    stabiliser = lqr.build(robot, params, controller_config("lqr", robot))
    Qf = stabiliser.S if config["Qf"] == "lqr" else config["Qf"]
    tracker = TVLQRController.from_table(
        table, params, Q=config["Q"], R=config["R"], Qf=Qf, num_break=int(config.get("num_break", 40))
    )
    goal = config.get("goal", GOAL)
    return SwitchingController(tracker, stabiliser, epsilon_box(goal, config["epsilon"]))
