"""Domain exceptions (compatibility re-export): they live in :mod:`simulator.common`, the one module of shared
helpers every layer imports."""

from simulator.common import HarnessError, ParameterError, StageError, TrajectoryError, one_line

__all__ = ["HarnessError", "ParameterError", "StageError", "TrajectoryError", "one_line"]
