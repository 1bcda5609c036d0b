"""The LQR's lead: the stabiliser fed the state predicted ``L`` seconds ahead (deploy.yml ``lqr_lead``).

On the rows that use the LQR, the state it sees is

    q + L v + (L^2 / 2) a,    v + L a,    with a = (v_k - v_{k-1}) / h

the measured (or, with ``velocity_from_positions``, estimated) velocity v and its difference quotient over the last
two calls, h apart. A row's first call on the LQR (after the switch, after a switch back and again, or after its
rows were paused) has no previous velocity and uses a = 0. The policy and the switch tests see the state as
measured; only the LQR's torque is computed from the predicted one. Chosen on validation runs: it compensates part
of the benchmark's measurement delay (the delay sweep goes up to 40 ms) and the velocity lead L a damps the catch
(docs/notebook/mcpilco/2026-12-22-trained-policies.md, "Seventh round").

:func:`lead_states` is the one implementation, called by :class:`LeadLQR` (the composed deployment, around the
LQR inside :class:`controllers.switching.SwitchingController`) and by
:class:`controllers.mcpilco.deployment.fused.FusedDeployment`, with the same rows: the torques agree bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.mcpilco.deployment.kernels import lead_rows
from controllers.rate_limit import Forwarding
from simulator.controller import BatchController, has_batch


class LeadState:
    """The per-row memory of the lead: the previous call's velocities on the LQR rows and its time."""

    def __init__(self, n: int):
        self.v_prev = np.zeros((n, 2))
        self.has_prev = np.zeros(n, dtype=bool)
        self.t_prev: float | None = None


def lead_states(t: float, X: np.ndarray, rows: np.ndarray, lead: float, state: LeadState,
                out: np.ndarray | None = None, kernel: Any = None) -> np.ndarray:
    """The states the LQR sees: X on rows outside ``rows``; on ``rows`` the prediction of the module docstring
    (:func:`controllers.mcpilco.deployment.fused.lead_rows`, compiled). Updates ``state``: rows outside ``rows`` forget their
    velocity (their next call on the LQR starts with a = 0). ``out``: an (n, 4) buffer to write into (a new array
    by default); ``kernel``: ``lead_rows`` specialised to these argument types (the fused step's, made once per
    batch), which then must be C-contiguous float64 ``X`` and ``out`` and a bool ``rows``."""
    t = float(t)
    h = 0.0 if state.t_prev is None or not t > state.t_prev else t - state.t_prev
    state.t_prev = t
    if kernel is None:
        X = np.ascontiguousarray(X, dtype=float)
        rows = np.ascontiguousarray(rows, dtype=bool)
        kernel = lead_rows
    if out is None:
        out = np.empty_like(X)
    kernel(X, rows, state.v_prev, state.has_prev, h, float(lead), out)
    return out


class LeadLQR(Forwarding, BatchController):
    """``inner`` (the LQR) fed :func:`lead_states` of its rows: inside a
    :class:`~controllers.switching.SwitchingController` it is called every step with ``active`` = the rows on it."""

    supports_active = True

    def __init__(self, inner: Any, lead: float):
        if not has_batch(inner):
            raise TypeError("LeadLQR needs a batch controller")
        lead = float(lead)
        if not (lead > 0.0 and np.isfinite(lead)):
            raise ValueError(f"the LQR's lead must be a positive number of seconds, got {lead}")
        self.inner = inner
        self.lead = lead
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.inner.reset_batch(n)
        self.lead_state = LeadState(n)

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        rows = np.ones(len(X), dtype=bool) if active is None else np.asarray(active, dtype=bool)
        return self.inner.get_control_batch(t, lead_states(t, X, rows, self.lead, self.lead_state))
