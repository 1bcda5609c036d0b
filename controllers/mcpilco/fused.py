"""The MC-PILCO deployment in two compiled calls per step (issue 13: per-step cost near the arithmetic).

:func:`controllers.mcpilco.deploy.build_composed` builds the deployment from general parts, a
:class:`controllers.rate_limit.RateLimited` around a :class:`controllers.switching.SwitchingController` of the
:class:`controllers.mcpilco.deploy.PolicyController` and the LQR; each layer costs a few numpy calls per step, about
150 us a step in all for a batch of 180 runs, twice the plant's RK4. :class:`FusedDeployment` computes the same
step with the same state arrays (the policy controller's counter and held commands, the switch flags and times,
the rate limit's last torques and handover counters) in two compiled row loops:

1. :func:`switch_and_tick`: per used row the switch (into the region, or back out of it, from the flags of the
   previous step), the first switch time, the 50 Hz clock and, for the first-order hold, the previous command;
2. the policy (:class:`controllers.mcpilco.policy.NumpyPolicy`, behind its energy brake, or the recovery policy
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

from controllers.lqr import _lqr_torques
from controllers.rate_limit import limit_step
from controllers.switching import region_value
from simulator.controller import BatchController
from simulator.jit import njit, specialise
from simulator.kernels import _acc, _clip


@njit(cache=True)
def switch_and_tick(X, use, has_lqr, on2, times, t, S, goal, rho, back_dist, back_level, count, hold, ramp,
                    held, prev, new):
    """Flags, switch times, clock: the composed ``SwitchingController.get_control_batch`` before its calls and
    ``PolicyController``'s ``hold_tick`` (new = used, off the LQR and count % hold == 0; count += 1 there).
    ``back_dist`` / ``back_level`` < 0: that switch back is off. Returns whether any row needs a new command."""
    two_pi = 2.0 * np.pi
    anynew = False
    for r in range(X.shape[0]):
        new[r] = False
        if not use[r]:
            continue
        if has_lqr:
            if not on2[r]:
                if region_value(X[r, 0], X[r, 1], X[r, 2], X[r, 3], S, goal) < rho:
                    if np.isnan(times[r]):
                        times[r] = t
                    on2[r] = True
            else:
                back = False
                if back_dist >= 0.0:
                    back = abs(np.mod(X[r, 0], two_pi) - np.pi) > back_dist
                if back_level >= 0.0:
                    back = back or not region_value(X[r, 0], X[r, 1], X[r, 2], X[r, 3], S, goal) < back_level
                if back:
                    on2[r] = False
            if on2[r]:
                continue
        if count[r] % hold == 0:
            new[r] = True
            anynew = True
            if ramp:
                prev[r] = held[r]
        count[r] += 1
    return anynew


@njit(cache=True)
def lead_rows(X, rows, v_prev, has_prev, h, lead, out):
    """:func:`controllers.mcpilco.lead.lead_states`' rows: on ``rows`` the state ``lead`` s ahead (a from the
    velocities of the previous call, ``h`` s before, where that row was on it; else 0), elsewhere X; then the rows'
    velocities become ``v_prev`` and ``rows`` becomes ``has_prev``."""
    half = 0.5 * lead
    for r in range(X.shape[0]):
        for j in range(4):
            out[r, j] = X[r, j]
        if rows[r]:
            for j in range(2):
                v = X[r, 2 + j]
                a = 0.0
                if h > 0.0 and has_prev[r]:
                    a = (v - v_prev[r, j]) / h
                out[r, j] = X[r, j] + (lead * v + half * lead * a)
                out[r, 2 + j] = v + lead * a
                v_prev[r, j] = v
        has_prev[r] = rows[r]


@njit(cache=True, inline="always")
def _acc_arctan(q1, q2, qd1, qd2, u1, u2, C):
    """The plant's accelerations (``simulator.kernels._acc``, one plant in column 0 of C) with the Coulomb products
    from numba's arctan (for cf = 0 the signed zeros of the simulator's frictionless step)."""
    fr1 = C[8, 0] * np.arctan(100.0 * qd1)
    fr2 = C[9, 0] * np.arctan(100.0 * qd2)
    return _acc(q1, q2, qd1, qd2, u1, u2, C, 0, fr1, fr2)


@njit(cache=True)
def delay_rows(X, use, h, q0, steps, first_u, k, n_hist, kmax, hist, C, out):
    """:mod:`controllers.mcpilco.delay`'s step before the controller: per used row the delay's identification
    (``k`` < 0: not yet; the first change of the measured positions from the row's first ones, ``steps`` calls in,
    after its first non-zero torque at call ``first_u``: k = steps - 1 - first_u, 0 beyond ``kmax`` or without a
    torque before), then ``out`` = X, or on rows with k > 0 and k recorded torques (``n_hist``) X integrated k RK4
    steps of ``h`` s with the torques of the last k calls (``hist``, a ring of kmax + 1 per row) on the plant C."""
    H = hist.shape[1]
    for r in range(X.shape[0]):
        for j in range(4):
            out[r, j] = X[r, j]
        if not use[r]:
            continue
        s = steps[r]
        if s == 0:
            q0[r, 0] = X[r, 0]
            q0[r, 1] = X[r, 1]
        elif k[r] < 0:
            m = first_u[r]
            if X[r, 0] != q0[r, 0] or X[r, 1] != q0[r, 1]:
                kk = 0 if m < 0 else s - 1 - m
                k[r] = kk if kk <= kmax else 0
            elif m >= 0 and s - 1 - m > kmax:
                k[r] = 0  # no motion within kmax steps of the first torque: no delay it identifies
        kk = k[r]
        if kk <= 0 or n_hist[r] < kk or not h > 0.0:
            continue
        x0, x1, x2, x3 = X[r, 0], X[r, 1], X[r, 2], X[r, 3]
        half = 0.5 * h
        for i in range(kk):
            idx = (s - kk + i) % H
            u1 = hist[r, idx, 0]
            u2 = hist[r, idx, 1]
            a1, a2 = _acc_arctan(x0, x1, x2, x3, u1, u2, C)
            k10, k11, k12, k13 = x2, x3, a1, a2
            y0, y1, y2, y3 = x0 + half * k10, x1 + half * k11, x2 + half * k12, x3 + half * k13
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            k20, k21, k22, k23 = y2, y3, a1, a2
            y0, y1, y2, y3 = x0 + half * k20, x1 + half * k21, x2 + half * k22, x3 + half * k23
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            k30, k31, k32, k33 = y2, y3, a1, a2
            y0, y1, y2, y3 = x0 + h * k30, x1 + h * k31, x2 + h * k32, x3 + h * k33
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            x0 = x0 + h * ((k10 + 2.0 * (k20 + k30) + y2) / 6.0)
            x1 = x1 + h * ((k11 + 2.0 * (k21 + k31) + y3) / 6.0)
            x2 = x2 + h * ((k12 + 2.0 * (k22 + k32) + a1) / 6.0)
            x3 = x3 + h * ((k13 + 2.0 * (k23 + k33) + a2) / 6.0)
        out[r, 0] = x0
        out[r, 1] = x1
        out[r, 2] = x2
        out[r, 3] = x3


@njit(cache=True)
def delay_record(u, use, tl, steps, first_u, n_hist, hist):
    """:mod:`controllers.mcpilco.delay`'s step after the controller: per used row the torque the plant applies
    (u clipped to +-tl; the passive joint's limit is 0) into the ring ``hist`` at its call ``steps``, the first
    non-zero one's call into ``first_u``, ``n_hist`` and ``steps`` + 1; a row not used (paused) restarts its
    history (n_hist = 0)."""
    H = hist.shape[1]
    for r in range(u.shape[0]):
        if not use[r]:
            n_hist[r] = 0
            continue
        s = steps[r]
        idx = s % H
        for j in range(2):
            hist[r, idx, j] = _clip(u[r, j], -tl[j], tl[j])  # the simulator's clip (B.2.3)
        if first_u[r] < 0 and (hist[r, idx, 0] != 0.0 or hist[r, idx, 1] != 0.0):
            first_u[r] = s
        if n_hist[r] < H:
            n_hist[r] += 1
        steps[r] = s + 1


@njit(cache=True)
def step_output(X, use, has_lqr, on2, held, prev, count, hold, ramp, joint, goal, K, S, cut, failure_value, tl,
                has_rate, step, second_steps, last, on2_steps, out):
    """Torques [n, 2]: the hold's command (``hold_output`` / ``ramp_output``) off the LQR, the LQR's
    (``lqr._lqr_rows``) on it, then the rate limit (``rate_limit._limit_rows``; ``second_steps`` < 0: on every
    step)."""
    for r in range(X.shape[0]):
        u0 = 0.0
        u1 = 0.0
        if has_lqr and on2[r]:
            u0, u1 = _lqr_torques(X[r, 0], X[r, 1], X[r, 2], X[r, 3], goal, K, S, cut, failure_value, tl)
        elif use[r]:
            if ramp:
                j = (count[r] - 1) % hold
                a = (j + 1) / hold
                v = (1.0 - a) * prev[r] + a * held[r]
            else:
                v = held[r]
            if joint == 0:
                u0 = v
            else:
                u1 = v
        if not has_rate:
            out[r, 0] = u0
            out[r, 1] = u1
            continue
        free = False
        if second_steps >= 0:
            if use[r]:
                on2_steps[r] = on2_steps[r] + 1 if on2[r] else 0
            free = on2_steps[r] > second_steps
        for j in range(2):
            raw = u0 if j == 0 else u1
            if use[r] and free:
                last[r, j] = raw
            elif use[r]:
                last[r, j] = limit_step(raw, last[r, j], step)
            out[r, j] = last[r, j]


class FusedDeployment(BatchController):
    """The composed deployment's step in two compiled calls (see the module). ``first``: the
    :class:`~controllers.mcpilco.deploy.PolicyController` whose policies and state arrays are used; ``second``: the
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
            self._lead = getattr(second, "lead", None)  # a controllers.mcpilco.lead.LeadLQR: its input leads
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
            from controllers.mcpilco.lead import LeadState, lead_states

            self._lead_states = lead_states  # (lead.py imports this module: imported here, not per step)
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
            out_args = (self._lead_states(t, X, rows, self._lead, ls, self._lead_out, self._lead_kernel),
                        *out_args[1:])
        so(*out_args)
        return out
