"""The helpers every layer may import (simulator, controllers, scoring, leaderboard): atomic file writes, and the
user-facing error types and one-line messages of :mod:`simulator.errors`, re-exported here (their documented
import path, ``simulator.common.HarnessError``). ``simulator.trajectory.write_atomic`` re-exports
:func:`write_atomic` for compatibility."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from simulator.errors import HarnessError, ParameterError, StageError, TrajectoryError, one_line

__all__ = ["HarnessError", "ParameterError", "StageError", "TrajectoryError", "one_line", "write_atomic"]


def write_atomic(path: str | Path, text: str | bytes) -> None:
    """Write a file atomically (temporary file in the same folder, then rename): never half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
