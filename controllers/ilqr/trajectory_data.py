"""The stored iLQR swing-ups (package data ``controllers/ilqr/data/<robot>_trajectory.{csv,json}``).

CSV layout of the reference's iLQR trajectories (baselines.md F), one row per torque, i = 0 .. N-2 (the
final knot x_{N-1} is not a row; it is ``final_state`` in the JSON):

    time,pos1,pos2,vel1,vel2,tau1,tau2,K11,K12,K13,K14,K21,K22,K23,K24,k1,k2

time [s]; state [rad, rad/s]; torques [Nm] with the passive joint's column 0; K the iLQR feedback gains with
the convention u = u_ref + K (x - x_ref), the active joint's row filled and the other row 0; k the
feed-forward correction of the last backward pass. Values are written with full float precision (``repr``).
The JSON holds how the trajectory was made (cost, iterations, wall time, weights, command, seed, final state).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from simulator.errors import TrajectoryError
from simulator.trajectory import read_csv_columns, write_atomic

COLUMNS = (
    "time", "pos1", "pos2", "vel1", "vel2", "tau1", "tau2",
    "K11", "K12", "K13", "K14", "K21", "K22", "K23", "K24", "k1", "k2",
)  # fmt: skip


def read_gain_table(path: str | Path) -> dict[str, np.ndarray]:
    """Any trajectory table in this layout (ours or the reference's; extra columns ignored):
    T [N] s, X [N, 4], U [N, 2] Nm, K [N, 2, 4] (u = u_ref + K (x - x_ref)) and k [N, 2] Nm."""
    col = read_csv_columns(path, COLUMNS, what="trajectory table")
    K = np.stack([np.column_stack([col[f"K{a}{j}"] for j in range(1, 5)]) for a in (1, 2)], axis=1)
    return {
        "T": col["time"],
        "X": np.column_stack([col["pos1"], col["pos2"], col["vel1"], col["vel2"]]),
        "U": np.column_stack([col["tau1"], col["tau2"]]),
        "K": K,
        "k": np.column_stack([col["k1"], col["k2"]]),
    }


def data_folder() -> Path:
    """The package's data folder (where ``python -m controllers.ilqr`` writes by default)."""
    return Path(str(resources.files("controllers.ilqr").joinpath("data")))


def paths(robot: str, folder: str | Path | None = None) -> tuple[Path, Path]:
    """(csv, json) paths of ``robot``'s trajectory in ``folder`` (default: the package data)."""
    base = Path(folder) if folder is not None else data_folder()
    return base / f"{robot}_trajectory.csv", base / f"{robot}_trajectory.json"


def table(
    T: np.ndarray, X: np.ndarray, U: np.ndarray, K: np.ndarray, k: np.ndarray, active: int
) -> np.ndarray:
    """The CSV table (N-1, 17) from knots X (N, 4) or (N-1, 4), active-joint torques U (N-1,), gains K
    (N-1, 4), k (N-1,) and the active joint (0 or 1)."""
    n = len(U)
    out = np.zeros((n, len(COLUMNS)))
    out[:, 0] = T[:n]
    out[:, 1:5] = X[:n]
    out[:, 5 + active] = U
    out[:, 7 + 4 * active : 11 + 4 * active] = K
    out[:, 15 + active] = k
    return out


def save_trajectory(
    robot: str, rows: np.ndarray, meta: dict[str, Any], folder: str | Path | None = None
) -> Path:
    """Write ``rows`` (n, 17) (see :func:`table`) and ``meta`` (JSON-serialisable); returns the CSV path."""
    csv_path, json_path = paths(robot, folder)
    lines = [",".join(COLUMNS)] + [",".join(repr(float(v)) for v in row) for row in rows]
    write_atomic(csv_path, "\n".join(lines) + "\n")
    write_atomic(json_path, json.dumps(meta, indent=2) + "\n")
    return csv_path


def load_trajectory(robot: str, folder: str | Path | None = None) -> dict[str, Any]:
    """The stored swing-up of ``robot``: a dict with T (n,) [s], X (n, 4), U (n, 2) [Nm], K (n, 2, 4) and
    k (n, 2) (n = N - 1 rows), ``x_final`` (4,) the state after the last torque, ``dt`` [s] and ``meta`` (the
    JSON).

    Raises :class:`~simulator.errors.TrajectoryError` when the files are missing or malformed.
    """
    csv_path, json_path = paths(robot, folder)
    regen = f"regenerate with `python -m controllers.ilqr --robot {robot}`"
    if not csv_path.is_file() or not json_path.is_file():
        raise TrajectoryError(
            f"no iLQR trajectory for '{robot}' ({csv_path.name}/.json missing in {csv_path.parent}); {regen}"
        )
    try:
        table = read_gain_table(csv_path)
        meta = json.loads(json_path.read_text())
    except (OSError, ValueError) as err:
        raise TrajectoryError(f"{str(err).splitlines()[0]}; {regen}") from None
    T = table["T"]
    steps = np.diff(T)
    dt = float(meta.get("dt", steps[0]))
    if not np.allclose(steps, dt, rtol=0.0, atol=1e-9 * max(1.0, T[-1])):
        raise TrajectoryError(f"{csv_path}: time column is not uniform with step {dt}")
    x_final = np.asarray(meta.get("final_state", table["X"][-1]), dtype=float)
    if x_final.shape != (4,):
        raise TrajectoryError(f"{json_path}: final_state must have 4 entries")
    return {**table, "x_final": x_final, "dt": dt, "meta": meta}
