"""The policy's hold at deployment: the policy's torques at 50 Hz on the 500 Hz simulator, held (zero-order) or ramped
(first-order) over each 20 ms control period, per run of a batch."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers.base import BatchController
from controllers.mcpilco.deployment.kernels import hold_output, hold_tick, ramp_output
from controllers.mcpilco.deployment.options import HOLD_MODES


class PolicyController(BatchController):
    """Hold of ``fn`` (states [m, 4] -> active torques [m]) on joint ``active`` (0 or 1). ``mode`` ``zoh``: the
    new command is applied for the ``hold`` steps; ``ramp`` (first-order hold): at sub-step j = 0 .. hold-1 of a
    control period the applied command is ``(1 - a) prev + a new``, a = (j + 1) / hold (:func:`~controllers.mcpilco.deployment.kernels.ramp_output`), with
    ``prev`` the run's previous command (0 at the start of each run), so it reaches the new command exactly at the
    period's last step. While a run is on the LQR its counter and both commands stay frozen, as in ``zoh``."""

    supports_active = True
    pause_kind = "masked"

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], active: int, hold: int = 10, mode: str = "zoh",
                 later: Callable[[np.ndarray], np.ndarray] | None = None, later_from: float = np.inf):
        if mode not in HOLD_MODES:
            raise ValueError(f"hold mode must be one of {', '.join(HOLD_MODES)}, got {mode!r}")
        self.fn = fn
        self.active_joint = int(active)
        self.hold = int(hold)
        self.mode = mode
        # the recovery policy: from time ``later_from`` [s] on, new actions come from ``later`` (same batch for all
        # runs: t is shared), so a run the first policy did not bring into the switch region gets another try
        self.later, self.later_from = later, float(later_from)
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.count = np.zeros(n, dtype=np.int64)
        self.held = np.zeros(n)
        self.prev = np.zeros(n)  # ramp: the command of the previous control period

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        n = len(X)
        if len(self.count) != n:
            raise ValueError(f"batch of {n} runs but reset_batch was called for {len(self.count)}")
        use = np.ones(n, dtype=bool) if active is None else np.ascontiguousarray(active, dtype=bool)
        new = np.empty(n, dtype=bool)
        if hold_tick(self.count, self.hold, use, new):  # new = use & (count % hold == 0); count[use] += 1
            if self.mode == "ramp":
                self.prev[new] = self.held[new]
            fn = self.later if self.later is not None and t >= self.later_from else self.fn
            self.held[new] = fn(X[new])
        out = np.empty((n, 2))
        if self.mode == "ramp":  # (1 - a) prev + a held, a = ((count - 1) % hold + 1) / hold, where used, else 0
            ramp_output(self.prev, self.held, self.count, self.hold, use, self.active_joint, out)
        else:
            hold_output(self.held, use, self.active_joint, out)  # held where used, else 0; the other joint 0
        return out
