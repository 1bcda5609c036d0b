"""The controller protocol (compatibility re-export): it lives in :mod:`simulator.controller`, the simulator's
layer, so that ``simulator/`` imports nothing from ``controllers/``."""

from simulator.controller import (
    CONTROLLER_FAULTS,
    BatchController,
    Controller,
    LinearFeedback,
    OpenLoopController,
    ZeroController,
    fault_text,
    has_batch,
    pause_kind,
    snapshot_rows,
)

__all__ = ["CONTROLLER_FAULTS", "BatchController", "Controller", "LinearFeedback", "OpenLoopController",
           "ZeroController", "fault_text", "has_batch", "pause_kind", "snapshot_rows"]
