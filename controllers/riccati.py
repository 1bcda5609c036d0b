"""iLQR Riccati gains along a swing-up trajectory, then LQR (baselines.md D.5, ``ilqr_riccati_lqr``).

The trajectory table (reference layout, see :func:`controllers.ilqr.trajectory_data.read_gain_table`) holds, at the knots T_n = n dt_ref, the
nominal state X_n [4], torque U_n [2] and the iLQR's feedback gain K_n [2, 4] with the convention
u = u_ref + K (x - x_ref). The controller uses the **raw** table, without interpolation: at time t [s]

    n = round(min(t, T_last) / dt_ref),    u = U_n + K_n (x - X_n),

clipped to the torque limits [Nm]. The iLQR feed-forward k is ignored (as in the reference) and the angles are
not wrapped. With dt_ref = 0.001 s and the simulator's dt = 0.002 s, step k uses knot 2k. A switch to the LQR
stabiliser of D.2 happens when the epsilon box holds (``riccati.yml``: [0.05, 0.05, 0.1, 0.1] for both
robots).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import BatchController
from controllers.lqr import GOAL, gain_times
from simulator.errors import TrajectoryError, TrajectoryUnavailableError
from simulator.parameters import ModelParameters


def check_trajectory(T: Any, X: Any, U: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a nominal trajectory: T [N] strictly increasing, X [N, 4], U [N, 2] (float arrays)."""
    T = np.asarray(T, dtype=float).reshape(-1)
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    N = len(T)
    if N < 2 or X.shape != (N, 4) or U.shape != (N, 2):
        raise TrajectoryError(
            f"trajectory needs T [N>=2], X [N, 4], U [N, 2]; got {T.shape}, {X.shape}, {U.shape}"
        )
    if not np.all(np.diff(T) > 0.0):
        raise TrajectoryError("trajectory times must be strictly increasing")
    return T, X, U


def project_trajectory(robot: str) -> dict[str, np.ndarray]:
    """The project's own iLQR swing-up trajectory of ``robot`` (``controllers.ilqr.trajectory_data``)."""
    try:
        from controllers.ilqr.trajectory_data import load_trajectory
    except ImportError:
        raise TrajectoryUnavailableError(
            "the project's iLQR trajectory module controllers.ilqr.trajectory_data is not available yet"
        ) from None
    return load_trajectory(robot)


class RiccatiController(BatchController):
    """Raw-table tracking u = U_n + K_n (x - X_n), n = round(min(t, T_last) / dt_ref); clipped to ±limits.

    ``T`` [N] s, ``X`` [N, 4], ``U`` [N, 2] Nm, ``K`` [N, 2, 4]; ``params`` give the torque limits (or
    ``torque_limit``). Stateless and vectorised over runs; computes only the rows of ``active`` when given.
    """

    supports_active = True
    pause_kind = "stateless"

    def __init__(
        self,
        T: Any,
        X: Any,
        U: Any,
        K: Any,
        params: ModelParameters,
        torque_limit: Sequence[float] | None = None,
    ):
        self.T, self.X, self.U = check_trajectory(T, X, U)
        self.K = np.asarray(K, dtype=float)
        if self.K.shape != (len(self.T), 2, 4):
            raise TrajectoryError(f"gains K must have shape ({len(self.T)}, 2, 4), got {self.K.shape}")
        self.dt_ref = float(self.T[1] - self.T[0])
        self.max_t = float(self.T[-1])
        self.torque_limit = np.asarray(
            params.torque_limit if torque_limit is None else torque_limit, dtype=float
        )

    @classmethod
    def from_table(
        cls, table: dict[str, np.ndarray], params: ModelParameters, **kw: Any
    ) -> RiccatiController:
        return cls(table["T"], table["X"], table["U"], table["K"], params, **kw)

    @classmethod
    def from_csv(cls, path: str | Path, params: ModelParameters, **kw: Any) -> RiccatiController:
        from controllers.ilqr.trajectory_data import read_gain_table

        return cls.from_table(read_gain_table(path), params, **kw)

    def reset_batch(self, n: int) -> None:
        pass

    def knot(self, t: float) -> int:
        """Index n of the table row used at time t [s]."""
        return min(int(np.rint(min(t, self.max_t) / self.dt_ref)), len(self.T) - 1)

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Torques [n, 2] Nm for measured states X [n, 4]; rows outside ``active`` [n] are zero."""
        X = np.asarray(X, dtype=float)
        n = self.knot(t)
        out = np.zeros((len(X), 2))
        rows = slice(None) if active is None else np.asarray(active, dtype=bool)
        Xa = X[rows]
        if len(Xa):
            u = self.U[n] + gain_times(self.K[n], Xa - self.X[n])
            out[rows] = np.clip(u, -self.torque_limit, self.torque_limit)
        return out


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Riccati gains of the project's own iLQR trajectory + the LQR of ``lqr.yml``, switched by the epsilon
    box."""
    from controllers import lqr
    from controllers.registry import controller_config
    from controllers.switching import SwitchingController, epsilon_box

    table = project_trajectory(robot)
    tracker = RiccatiController.from_table(table, params)
    stabiliser = lqr.build(robot, params, controller_config("lqr", robot))
    goal = config.get("goal", GOAL)
    return SwitchingController(tracker, stabiliser, epsilon_box(goal, config["epsilon"]))
