"""The measurement delay, identified and compensated (deploy.yml ``delay_compensation``): a Smith predictor whose
delay is read off the onset of the motion.

Identification, per run: the run starts at rest and the controller's first non-zero torque (call m) moves the
plant at once, so the measured positions change first at call m + 1 + k for a measurement delayed by k simulator
steps (benchmark.md B.2.1: the measurement is the true state k steps back, the initial state before). The wrapper
keeps the run's first measured positions and sets k = (first call whose positions differ) - 1 - m. Until then, and
where k = 0, the measurement is passed on unchanged. A run that does not move within ``max_steps`` calls of its
first torque, or that moves before it (a start that is not at rest), is taken to have no delay it can identify
(k = 0). Measurement noise on the positions makes them differ at once (k = 0: no compensation); the benchmark's
velocity noise (stage v2: ``measurement_noise.mode: vel``) leaves the positions, and the identification, as they are.

Prediction, on rows with k > 0: the controller inside sees the measured state integrated k RK4 steps forward (the
step h between calls) on the deployment's nominal plant, with the torques the plant applied on the last k calls as
the wrapper knows them: the controller's own outputs, clipped to the torque limits (:func:`delay_record`). On the
nominal plant with a pure delay the prediction is the true state (the simulator's RK4, the same arithmetic); torque
noise, responsiveness, pulses and a changed plant make it an estimate. A row paused by ``active`` (a v3 reset) or
a gap in the calls (more than 1.5 x the step before) restarts its torque history: no prediction until it holds k
new torques. Both steps are one compiled call each (:func:`controllers.mcpilco.deployment.fused.delay_rows`,
:func:`~controllers.mcpilco.deployment.fused.delay_record`), into buffers of the wrapper reused every step. Chosen on
validation runs, never on scoring results (docs/notebook/mcpilco/2026-12-22-trained-policies.md, "Eighth round").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.mcpilco.deployment.kernels import delay_record, delay_rows
from controllers.rate_limit import Forwarding, MaskedWrapper
from simulator.controller import BatchController, has_batch
from simulator.jit import specialise
from simulator.parameters import ModelParameters


class DelayCompensation(MaskedWrapper, Forwarding, BatchController):
    """``inner`` fed the measured state predicted over the identified measurement delay (see the module), on the
    nominal plant ``params``; delays up to ``max_steps`` simulator steps are identified. ``delays`` holds each
    row's identified delay in steps (-1: not yet)."""

    supports_active = True

    def __init__(self, inner: Any, params: ModelParameters, max_steps: int = 25):
        if not has_batch(inner):
            raise TypeError("DelayCompensation needs a batch controller")
        if isinstance(max_steps, bool) or int(max_steps) != max_steps or not 1 <= int(max_steps) <= 1000:
            raise ValueError(f"the most steps of delay must be a whole number in [1, 1000], got {max_steps}")
        from simulator import plant
        from simulator.kernels import pack_constants

        self.inner = inner
        self.max_steps = int(max_steps)
        self._C = np.ascontiguousarray(pack_constants(plant.constants(params), 1))
        self._tl = np.ascontiguousarray(params.torque_limit, dtype=float)
        self.reset_batch(1)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_pre"] = state["_post"] = None  # the AOT functions are this process's (chosen again next batch)
        return state

    def reset_batch(self, n: int) -> None:
        self.inner.reset_batch(n)
        self.q0 = np.zeros((n, 2))
        self.steps = np.zeros(n, dtype=np.int64)  # the row's calls so far
        self.first_u = np.full(n, -1, dtype=np.int64)  # the call of its first non-zero torque (-1: none yet)
        self.delays = np.full(n, -1, dtype=np.int64)
        self.n_hist = np.zeros(n, dtype=np.int64)  # consecutive torques recorded (up to max_steps + 1)
        self.hist = np.zeros((n, self.max_steps + 1, 2))
        self.t_prev: float | None = None
        self.h_prev = 0.0
        self._all = np.ones(n, dtype=bool)
        self._out = np.empty((n, 4))  # the inner controller's input
        self._pre: Any = None  # delay_rows / delay_record specialised to this batch's buffers (first call)
        self._post: Any = None

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=float)
        n = len(X)
        if n != len(self.steps) or X.shape != (n, 4):
            raise ValueError(f"batch of {n} runs but reset_batch was called for {len(self.steps)}")
        use = self._all if active is None else np.ascontiguousarray(active, dtype=bool)
        if use.shape != (n,):
            raise ValueError(f"active mask of shape {use.shape} for a batch of {n} runs")
        t = float(t)
        h = 0.0
        if self.t_prev is not None and t > self.t_prev:
            h = t - self.t_prev
            if self.h_prev > 0.0 and h > 1.5 * self.h_prev:
                self.n_hist[:] = 0  # a gap in the calls (a caller that paused the controller): histories restart
        pre = (X, use, h, self.q0, self.steps, self.first_u, self.delays, self.n_hist, self.max_steps, self.hist,
               self._C, self._out)
        if self._pre is None:  # the same buffers every step of the batch: checked once
            self._pre = specialise(delay_rows, *pre)
        self._pre(*pre)
        if self.t_prev is not None and t > self.t_prev:
            self.h_prev = h
        self.t_prev = t
        if active is not None and getattr(self.inner, "supports_active", False):
            u = self.inner.get_control_batch(t, self._out, active=use)
        else:
            u = self.inner.get_control_batch(t, self._out)
        u = np.ascontiguousarray(u, dtype=float)
        post = (u, use, self._tl, self.steps, self.first_u, self.n_hist, self.hist)
        if self._post is None:
            self._post = specialise(delay_record, *post)
        self._post(*post)
        return u
