"""A torque rate limit around any batch controller: per run and joint, the output may change by at most ``step``
Nm from one simulator step to the next.

    u_k = u_{k-1} + clip(raw_k - u_{k-1}, -step, step),   u_{-1} = 0 at the start of every run

The RealAI smoothness criterion is std(diff(u)) over the whole run, so a few large jumps dominate it (the
MC-PILCO policy's bang-bang switches at its 50 Hz updates, the jump to the LQR torque at the switch); the limit
spreads each jump over several 2 ms steps. It is a deployment option like the switch level: chosen on validation
runs (``python -m controllers.mcpilco.learning.validate --rate-limits``), never on scoring results.

The wrapper honours ``active`` (the rows an enclosing switch or the v3 reset wrapper uses): the other rows keep
their last output, as a paused run keeps its state. Attributes it does not have are read from the wrapped
controller (``switch_times``, ``rho``, ...; the :class:`Forwarding` mixin, shared with
:mod:`controllers.velocity_estimate`). The compiled step of that module's wrapper, :func:`quotient_rows`, lives
here too, among the kernels compiled ahead of time (``simulator.jit.AOT_MODULES``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import BatchController, has_batch, pause_kind, snapshot_rows
from simulator.jit import njit


@njit(cache=True, inline="always")
def limit_step(raw, last, step):
    """The limited output: last + clip(raw - last, -step, step)."""
    d = raw - last
    if d > step:
        d = step
    elif d < -step:
        d = -step
    return last + d


@njit(cache=True)
def _limit_rows(raw, last, use, free, step, out):
    for r in range(raw.shape[0]):
        for j in range(2):
            if use[r] and free[r]:
                last[r, j] = raw[r, j]
            elif use[r]:
                last[r, j] = limit_step(raw[r, j], last[r, j], step)
            out[r, j] = last[r, j]


@njit(cache=True)
def quotient_rows(X, use, q1, q2, n_prev, h, two, blend, Xh):
    """The step of :class:`controllers.velocity_estimate.VelocityFromPositions`: Xh = X, and for each row in
    ``use`` with previous positions (``n_prev`` of them, q1 the last, q2 the one before) and a step h > 0, the
    velocities blend v + (1 - blend) dq with dq = ((3 q - 4 q1) + q2) / (2 h) (``two``: equal steps, two previous
    positions) or (q - q1) / h; then q2 := q1, q1 := q and n_prev += 1 (at most 2) for the rows in ``use``, n_prev
    := 0 for the others (their motion starts again)."""
    for r in range(X.shape[0]):
        for c in range(4):
            Xh[r, c] = X[r, c]
        if not use[r]:
            n_prev[r] = 0
            continue
        k = n_prev[r]
        for j in range(2):
            q = X[r, j]
            if h > 0.0 and k >= 1:
                if two and k >= 2:
                    fd = (3.0 * q - 4.0 * q1[r, j] + q2[r, j]) / (2.0 * h)
                else:
                    fd = (q - q1[r, j]) / h
                if blend == 0.0:
                    Xh[r, 2 + j] = fd
                else:
                    Xh[r, 2 + j] = blend * X[r, 2 + j] + (1.0 - blend) * fd
            q2[r, j] = q1[r, j]
            q1[r, j] = q
        n_prev[r] = k + 1 if k < 2 else 2


class Forwarding:
    """A wrapper's mixin: the attributes the wrapper lacks are read from the wrapped controller ``self.inner``, and
    the per-run state a step changes on paused rows is the wrapped controller's (``snapshot_rows``). The
    wrapper's ``pause_kind`` is its own: :class:`~simulator.controller.BatchController`'s None unless it says."""

    def __getattr__(self, name: str) -> Any:  # only called for attributes the wrapper lacks
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def snapshot_rows(self) -> Any:
        return snapshot_rows(self.inner)


class MaskedWrapper:
    """The ``pause_kind`` of a wrapper that honours ``active`` itself: ``masked`` when the wrapped controller has
    a kind (so its paused rows keep their state too), else None."""

    @property
    def pause_kind(self) -> str | None:
        return "masked" if pause_kind(self.inner) else None


class RateLimited(MaskedWrapper, Forwarding, BatchController):
    """``inner``'s torques with |u_k - u_{k-1}| <= ``step`` Nm per call (per run and joint).

    ``second_steps`` (for a :class:`controllers.switching.SwitchingController`): None, the limit acts on every
    step; N >= 0, it stops acting on a run once the run has used the second controller (the LQR) for more than N
    consecutive steps, i.e. it limits the first controller and the first N steps of the handover only (0: the
    first controller only). Noise on the measured state makes a stabilising LQR's torque jump from step to step,
    and a limit there acts like a delay."""

    supports_active = True

    def __init__(self, inner: Any, step: float, second_steps: int | None = None):
        if not has_batch(inner):
            raise TypeError("RateLimited needs a batch controller")
        step = float(step)
        if not step > 0.0 or not np.isfinite(step):
            raise ValueError(f"rate limit must be a positive number of Nm per step, got {step}")
        if second_steps is not None and (int(second_steps) != second_steps or second_steps < 0):
            raise ValueError(f"second_steps must be a whole number >= 0 or None, got {second_steps}")
        if second_steps is not None and not hasattr(inner, "active_second"):
            raise TypeError("second_steps needs a switching controller (one with active_second)")
        self.inner = inner
        self.step = step
        self.second_steps = None if second_steps is None else int(second_steps)
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.inner.reset_batch(n)
        self.last = np.zeros((n, 2))
        self.on_second = np.zeros(n, dtype=np.int64)  # consecutive steps on the second controller

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        n = len(X)
        use = np.ones(n, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_)
        if getattr(self.inner, "supports_active", False):
            raw = self.inner.get_control_batch(t, X, active=use)
        else:
            raw = self.inner.get_control_batch(t, X)
        raw = np.ascontiguousarray(raw, dtype=float).reshape(n, 2)
        if self.second_steps is None:
            free = np.zeros(n, dtype=np.bool_)
        else:
            sec = np.asarray(self.inner.active_second, dtype=bool)
            self.on_second = np.where(use, np.where(sec, self.on_second + 1, 0), self.on_second)
            free = self.on_second > self.second_steps
        out = np.empty((n, 2))
        _limit_rows(raw, self.last, use, free, self.step, out)
        return out
