"""Trajectories of one run and their CSV files in the reference layout.

CSV columns ``time,pos_meas1,pos_meas2,vel_meas1,vel_meas2,tau_con1,tau_con2``: despite the names, the state
columns hold the **true** state X and the torque columns the **applied** torque U (pulses included); rows are
truncated to the shortest record, i.e. N rows (5000 for stage v2: t = 0 ... 9.998), exactly as the reference's
``save_trajectory`` writes ``sim_swingup.csv``.
"""

from __future__ import annotations

import dataclasses
import io
import warnings
from pathlib import Path

import numpy as np

from simulator.common import TrajectoryError, write_atomic
from simulator.validate import regular_file

MAX_CSV_BYTES = 64 * 2**20  # a trajectory file larger than this is refused (stage v2's: 0.7 MB)
CSV_COLUMNS = ("time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2", "tau_con1", "tau_con2")


@dataclasses.dataclass
class Trajectory:
    """One simulated run.

    T [N+1] s (time before each step, then the final time); X [N+1, 4] true states; U [N, 2] applied torques
    (after responsiveness, noise, clipping, plus pulses); X_meas [N, 4] what the controller saw; U_con [N, 2] what the
    controller returned. A trajectory read from CSV has N rows in every array (no final state) and no X_meas/U_con.
    """

    T: np.ndarray
    X: np.ndarray
    U: np.ndarray
    X_meas: np.ndarray | None = None
    U_con: np.ndarray | None = None

    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, X, U) truncated to the shortest length, as the reference saves and scores them."""
        n = min(len(self.T), len(self.X), len(self.U))
        return self.T[:n], self.X[:n], self.U[:n]

    def save_csv(self, path: str | Path) -> None:
        T, X, U = self.rows()
        table = np.column_stack([T, X, U])
        write_atomic(path, _format_csv(table))

    @classmethod
    def load_csv(cls, path: str | Path) -> Trajectory:
        return read_trajectory_csv(path)


def _format_csv(table: np.ndarray) -> str:
    lines = [",".join(CSV_COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in table]
    return "\n".join(lines) + "\n"


def read_csv_columns(path: str | Path, columns: tuple[str, ...], what: str = "trajectory") -> dict[str, np.ndarray]:
    """The named columns of a numeric CSV with a header line (other columns are ignored); at least 2 finite rows.
    Raises :class:`TrajectoryError` with a one-line message naming the file and the problem."""
    path = Path(path)
    regular_file(path, what, TrajectoryError, MAX_CSV_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            first = fh.readline()
            header = [h.strip() for h in first.strip().split(",")]
            if not first.strip():
                raise TrajectoryError(f"{path}: empty file (expected a header line {','.join(columns)} and rows)")
            body = fh.read()
    except OSError as err:
        raise TrajectoryError(f"{path}: cannot read {what} ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise TrajectoryError(f"{path}: not a text CSV (not UTF-8)") from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise TrajectoryError(f"{path}: missing column '{missing[0]}' (expected {','.join(columns)})")
    if not body.strip():
        raise TrajectoryError(f"{path}: has a header line but no data rows")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    except ValueError as err:
        raise TrajectoryError(f"{path}: not a numeric CSV ({str(err).splitlines()[0]})") from None
    if data.shape[0] < 2 or data.shape[1] != len(header):
        raise TrajectoryError(f"{path}: expected at least 2 rows of {len(header)} values, got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise TrajectoryError(f"{path}: contains non-finite values")
    return {name: data[:, header.index(name)].copy() for name in columns}


def read_trajectory_csv(path: str | Path) -> Trajectory:
    """Read a reference-layout trajectory CSV (the header names the columns; extra columns are ignored)."""
    col = read_csv_columns(path, CSV_COLUMNS)
    steps = np.diff(col["time"])
    if not np.all(steps > 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        before, after = float(col["time"][k - 1]), float(col["time"][k])
        raise TrajectoryError(f"{path}: the time column does not increase (row {k + 1}: {before!r} then {after!r})")
    X = np.column_stack([col["pos_meas1"], col["pos_meas2"], col["vel_meas1"], col["vel_meas2"]])
    U = np.column_stack([col["tau_con1"], col["tau_con2"]])
    return Trajectory(T=col["time"], X=X, U=U)
