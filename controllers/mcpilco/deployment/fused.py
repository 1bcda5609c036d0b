"""The MC-PILCO deployment in two compiled calls per step (issue 13: per-step cost near the arithmetic).

:func:`controllers.mcpilco.deployment.deploy.build_composed` builds the deployment from general parts, a
:class:`controllers.rate_limit.RateLimited` around a :class:`controllers.switching.SwitchingController` of the
:class:`controllers.mcpilco.deployment.deploy.PolicyController` and the LQR; each layer costs a few numpy calls per step, about
150 us a step in all for a batch of 180 runs, twice the plant's RK4. :class:`FusedDeployment` computes the same
step with the same state arrays (the policy controller's counter and held commands, the switch flags and times,
the rate limit's last torques and handover counters) in two compiled row loops (:mod:`controllers.mcpilco.deployment.kernels`):

1. :func:`switch_and_tick`: per used row the switch (into the region, or back out of it, from the flags of the
   previous step), the first switch time, the 50 Hz clock and, for the first-order hold, the previous command;
2. the policy (:class:`controllers.mcpilco.policy.sum_of_gaussians.NumpyPolicy`, behind its energy brake, or the recovery policy
   from its time on) on the rows that need a new command, in numpy as before (its exp and tanh stay numpy's);
3. :func:`step_output`: the hold's output, the LQR's torque on the rows on the LQR, the rate limit.

The arithmetic of every row is the composed form's, operation for operation (the same compiled helpers where
those are compiled: :func:`controllers.switching.region_value`, :func:`controllers.lqr._lqr_torques`,
:func:`controllers.rate_limit.limit_step`), so the torques agree bit for bit
(``tests/test_mcpilco_fused.py`` runs both on disturbed v2, v3 and hw runs). Rows outside ``active`` (a v3 reset in
progress) keep every piece of their state, as :mod:`scoring.v3_resets` asks of a ``masked`` controller; their
outputs are not used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.mcpilco.deployment.kernels import lead_rows, step_output, switch_and_tick
from controllers.mcpilco.deployment.lead import LeadState, lead_states
from simulator.controller import BatchController
from simulator.jit import specialise


class FusedDeployment(BatchController):
    """The composed deployment's step in two compiled calls (see the module). ``first``: the
    :class:`~controllers.mcpilco.deployment.deploy.PolicyController` whose policies and state arrays are used; ``second``: the
    LQR (None with ``use_lqr: false``); ``rho``: the switch level; ``back_distance`` / ``back_level``: the switch
    backs (None: off); ``rate_step`` / ``rate_second_steps``: the rate limit (None: none / on every step).
    Attributes as the composed form's: ``active_second``, ``switch_times``, ``last``, ``on_second``."""

    supports_active = True
    pause_kind = "masked"  # every piece of its state is per row, and rows outside ``active`` keep theirs

    def __init__(self, first: Any, second: Any = None, rho: float | None = None, back_distance: float | None = None,
                 back_level: float | None = None, rate_step: float | None = None,
                 rate_second_steps: int | None = None):
        self.first, self.second = first, second
        self.rho = None if rho is None else float(rho)
        if second is not None and self.rho is None:
            raise ValueError("a switch to the LQR needs its level rho")
        self._back_dist = -1.0 if back_distance is None else float(back_distance)
        self._back_level = -1.0 if back_level is None else float(back_level)
        self.rate_step = None if rate_step is None else float(rate_step)
        self.rate_second_steps = rate_second_steps
        if self.rate_step is not None and not (self.rate_step > 0.0 and np.isfinite(self.rate_step)):
            raise ValueError(f"rate limit must be a positive number of Nm per step, got {self.rate_step}")
        if rate_second_steps is not None and (second is None or rate_second_steps < 0):
            raise ValueError("rate_second_steps needs the LQR and must be >= 0")
        if second is not None:
            self._goal = np.ascontiguousarray(second.goal, dtype=float)
            self._K = np.ascontiguousarray(second.K, dtype=float)
            self._S = np.ascontiguousarray(second.S, dtype=float)
            self._cut, self._fail = float(second.cost_to_go_cut), float(second.failure_value)
            self._tl = np.ascontiguousarray(second.torque_limit, dtype=float)
            self._lead = getattr(second, "lead", None)  # a controllers.mcpilco.deployment.lead.LeadLQR: its input leads
        else:
            self._goal, self._K, self._S = np.zeros(4), np.zeros((2, 4)), np.zeros((4, 4))
            self._cut, self._fail, self._tl = 0.0, 0.0, np.zeros(2)
            self._lead = None
        self.reset_batch(1)

    @property
    def mode(self) -> str:
        return self.first.mode

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_kernels"] = None  # the AOT functions are this process's (chosen again on the next call)
        if "_lead_kernel" in state:
            state["_lead_kernel"] = None
        return state

    def reset_batch(self, n: int) -> None:
        self.first.reset_batch(n)
        self.active_second = np.zeros(n, dtype=bool)
        self.switch_times = np.full(n, np.nan)
        self.last = np.zeros((n, 2))
        self.on_second = np.zeros(n, dtype=np.int64)
        self._new = np.empty(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._kernels: tuple[Any, Any] | None = None  # the kernels for this batch's argument types
        if self._lead is not None:
            self.lead_state = LeadState(n)
            self._lead_rows = np.zeros(n, dtype=bool)  # the rows on the LQR this step
            self._lead_out = np.empty((n, 4))  # the LQR's input
            self._lead_kernel: Any = None

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=float)
        n = len(X)
        pc = self.first
        if len(pc.count) != n or X.shape != (n, 4):
            raise ValueError(f"batch of {n} runs but reset_batch was called for {len(pc.count)}")
        use = self._all if active is None else np.ascontiguousarray(active, dtype=bool)
        has_lqr = self.second is not None
        ramp = pc.mode == "ramp"
        new = self._new
        t = float(t)
        if use.ndim != 1 or len(use) != n:
            raise ValueError(f"active mask of shape {use.shape} for a batch of {n} runs")
        sw_args = (X, use, has_lqr, self.active_second, self.switch_times, t, self._S, self._goal,
                   self.rho if has_lqr else 0.0, self._back_dist, self._back_level, pc.count, int(pc.hold), ramp,
                   pc.held, pc.prev, new)
        out = np.empty((n, 2))
        out_args = (X, use, has_lqr, self.active_second, pc.held, pc.prev, pc.count, int(pc.hold), ramp,
                    int(pc.active_joint), self._goal, self._K, self._S, self._cut, self._fail, self._tl,
                    self.rate_step is not None, self.rate_step or 0.0,
                    -1 if self.rate_second_steps is None else int(self.rate_second_steps), self.last,
                    self.on_second, out)
        if self._kernels is None:  # every call of the batch has these types (X, use: C-contiguous, made above)
            self._kernels = (specialise(switch_and_tick, *sw_args), specialise(step_output, *out_args))
        sw, so = self._kernels
        if sw(*sw_args):
            fn = pc.later if pc.later is not None and t >= pc.later_from else pc.fn
            pc.held[new] = fn(X[new])
        if self._lead is not None:  # the LQR's input: the rows on it lead, as the composed form's LeadLQR is called
            rows, ls = self._lead_rows, self.lead_state
            np.logical_and(use, self.active_second, out=rows)
            if self._lead_kernel is None:
                self._lead_kernel = specialise(lead_rows, X, rows, ls.v_prev, ls.has_prev, 0.0, self._lead,
                                               self._lead_out)
            out_args = (lead_states(t, X, rows, self._lead, ls, self._lead_out, self._lead_kernel),
                        *out_args[1:])
        so(*out_args)
        return out
