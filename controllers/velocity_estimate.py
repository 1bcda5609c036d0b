"""Velocities from the measured positions, around any batch controller: the wrapped controller sees

    v_hat_k = a v_meas_k + (1 - a) dq_k,   dq_k = (3 q_k - 4 q_k-1 + q_k-2) / (2 h)

in place of the measured velocities, per run and joint. Here ``a`` = ``blend`` is the weight of the measured
velocity, and dq is the three-point backward difference quotient of the measured positions for steps of equal
length h. It has no lag and is exact on quadratics; a run's second call, with one previous position, uses
(q_k - q_k-1) / h.

The benchmark's measurement noise acts on the velocities only (stage v2: ``measurement_noise.mode: vel``; the
positions are as measured), so the quotient carries none of it. The delay family delays positions and velocities
alike, and the quotient of delayed positions is the delayed velocity. Where positions are noisy too, the quotient
amplifies their noise by about 2.5 / h; then ``blend`` near 1 (or no wrapper) is the choice. Like the other
deployment options it is chosen on validation runs, never on scoring results.

A run's first call, and its first call after a call on which it was not ``active`` (a v3 reset), pass the measured
velocities on unchanged: there is no previous position of the same motion. So does the first call after a gap in
the calls (more than 1.5 times the step before it: a caller that pauses the controller without ``active``, as a
per-run loop does during a v3 reset); the three-point quotient needs two equal steps. Attributes the wrapper does not have
are read from the wrapped controller (``switch_times``, ``rho``, ...). Each step is one compiled call
(:func:`controllers.rate_limit.quotient_rows`) that writes into a buffer of the wrapper, reused every step: the
wrapped controller reads its input and keeps no reference to it (as every controller of the project does).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import BatchController, has_batch
from controllers.rate_limit import Forwarding, MaskedWrapper, quotient_rows
from simulator.jit import specialise


class VelocityFromPositions(MaskedWrapper, Forwarding, BatchController):
    """``inner`` fed with velocities from the positions' difference quotient, blended with the measured
    velocities by ``blend`` in [0, 1] (0: the quotient alone)."""

    supports_active = True

    def __init__(self, inner: Any, blend: float = 0.0):
        if not has_batch(inner):
            raise TypeError("VelocityFromPositions needs a batch controller")
        blend = float(blend)
        if not 0.0 <= blend <= 1.0:
            raise ValueError(f"blend must be in [0, 1], got {blend}")
        self.inner = inner
        self.blend = blend
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.inner.reset_batch(n)
        self.q_prev = np.zeros((n, 2))
        self.q_prev2 = np.zeros((n, 2))
        self.n_prev = np.zeros(n, dtype=np.int64)  # previous positions of the same motion held (0, 1, 2)
        self.t_prev: float | None = None
        self.t_prev2: float | None = None
        self._all = np.ones(n, dtype=bool)
        self._out = np.empty((n, 4))  # the output buffer (the wrapped controller's input)
        self._kernel: Any = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_kernel"] = None  # the AOT function is this process's (chosen again on the next batch)
        return state

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=float)
        n = len(X)
        if n != len(self.n_prev) or X.shape != (n, 4):
            raise ValueError(f"batch of {n} runs but reset_batch was called for {len(self.n_prev)}")
        use = self._all if active is None else np.ascontiguousarray(active, dtype=bool)
        if use.shape != (n,):
            raise ValueError(f"active mask of shape {use.shape} for a batch of {n} runs")
        t = float(t)
        h, two = 0.0, False  # no quotient on the first call (or without a time step)
        if self.t_prev is not None and t > self.t_prev:
            h = t - self.t_prev
            if self.t_prev2 is not None:
                step = self.t_prev - self.t_prev2
                if h > 1.5 * step:
                    self.n_prev[:] = 0  # a gap in the calls (a caller that pauses the controller): rows start again
                two = abs(h - step) <= 1e-6 * h  # three points need equal steps
        args = (X, use, self.q_prev, self.q_prev2, self.n_prev, h, two, self.blend, self._out)
        if self._kernel is None:  # the same buffers every step of the batch: checked once
            self._kernel = specialise(quotient_rows, *args)
        self._kernel(*args)
        self.t_prev2, self.t_prev = self.t_prev, t
        if active is not None and getattr(self.inner, "supports_active", False):
            return self.inner.get_control_batch(t, self._out, active=use)
        return self.inner.get_control_batch(t, self._out)
