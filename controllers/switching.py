"""Switching between two controllers on state conditions (the reference's ``CombinedController``, D.1).

Every run starts with ``first``. At each step, *before* computing the torque, the condition of the inactive
controller is evaluated on the measured state: a run using ``first`` flips to ``second`` when
``to_second(t, X)`` holds, and a run using ``second`` flips back when ``to_first(t, X)`` holds
(``to_first=None``: never, the switch is permanent). The torque then comes from the (possibly new) active
controller. Conditions are vectorised: ``cond(t, X [n, 4]) -> bool [n]``; each run has its own active flag.

Sub-controllers:

* a batch controller that declares ``supports_active = True`` is called every step as
  ``get_control_batch(t, X, active=mask)`` and only has to compute the rows where ``mask`` [n] is True (other
  rows are discarded);
* any other batch controller is called every step on the whole batch, whether or not a run uses it, so
  stateful sub-controllers (e.g. a 50 Hz zero-order hold counting its calls) keep ticking in every run;
* a plain controller (``get_control(t, x)``) is wrapped: one deep copy per run, each reset and called every
  step.

``switch_times`` [n] holds, per run, the time [s] of the first switch to ``second`` (NaN if it never
happened).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.base import BatchController, has_batch, pause_kind, snapshot_rows
from controllers.lqr import _quadratic_row
from simulator.jit import njit

Condition = Callable[[float, np.ndarray], np.ndarray]


def wrap_top(X: np.ndarray) -> np.ndarray:
    """The reference's ``wrap_angles_top`` for X [n, 4]: q1 mod 2 pi in [0, 2 pi), q2 into [-pi, pi)."""
    Y = np.array(X, dtype=float, copy=True)
    Y[:, 0] = np.mod(Y[:, 0], 2.0 * np.pi)
    Y[:, 1] = np.mod(Y[:, 1] + np.pi, 2.0 * np.pi) - np.pi
    return Y


def epsilon_box(goal: Sequence[float], eps: Sequence[float]) -> Condition:
    """Condition ``max_i(|wrap_top(x)_i - g_i| - eps_i) <= 0`` (D.4), i.e. every component inside its box."""
    g = np.asarray(goal, dtype=float).reshape(4)
    e = np.asarray(eps, dtype=float).reshape(4)

    def condition(t: float, X: np.ndarray) -> np.ndarray:
        out = np.empty(len(X), dtype=np.bool_)
        _epsilon_rows(np.ascontiguousarray(X, dtype=float), g, e, out)
        return out

    return condition


def in_region(S: np.ndarray, rho: float, goal: Sequence[float]) -> Condition:
    """Condition ``(y - g)^T S (y - g) < rho`` with y = wrap_top(x): inside the ellipsoidal region of
    attraction."""
    S = np.ascontiguousarray(S, dtype=float).reshape(4, 4)
    g = np.asarray(goal, dtype=float).reshape(4)
    rho = float(rho)

    def condition(t: float, X: np.ndarray) -> np.ndarray:
        out = np.empty(len(X), dtype=np.bool_)
        _region_rows(np.ascontiguousarray(X, dtype=float), S, g, rho, out)
        return out

    return condition


# compiled row-by-row forms of the two conditions: the arithmetic of wrap_top, np.abs / np.max and
# controllers.lqr.quadratic_form, so they agree bit for bit with the array expressions in the docstrings
@njit(cache=True)
def _epsilon_rows(X, g, e, out):
    two_pi = 2.0 * np.pi
    for r in range(X.shape[0]):
        d0 = abs(np.mod(X[r, 0], two_pi) - g[0]) - e[0]
        d1 = abs((np.mod(X[r, 1] + np.pi, two_pi) - np.pi) - g[1]) - e[1]
        d2 = abs(X[r, 2] - g[2]) - e[2]
        d3 = abs(X[r, 3] - g[3]) - e[3]
        out[r] = d0 <= 0.0 and d1 <= 0.0 and d2 <= 0.0 and d3 <= 0.0  # max <= 0 (False with a NaN)


@njit(cache=True, inline="always")
def region_value(x0, x1, x2, x3, S, g):
    """(y - g)^T S (y - g) of one state with y = wrap_top(x) (the left side of :func:`in_region`'s test)."""
    two_pi = 2.0 * np.pi
    e0 = np.mod(x0, two_pi) - g[0]
    e1 = (np.mod(x1 + np.pi, two_pi) - np.pi) - g[1]
    return _quadratic_row(S, e0, e1, x2 - g[2], x3 - g[3])


@njit(cache=True)
def _region_rows(X, S, g, rho, out):
    for r in range(X.shape[0]):
        out[r] = region_value(X[r, 0], X[r, 1], X[r, 2], X[r, 3], S, g) < rho


class _PerRun(BatchController):
    """A plain controller as a batch controller: one deep copy per run, each reset before the batch."""

    def __init__(self, controller: Any):
        self.prototype = controller
        self.instances: list[Any] = []

    def reset_batch(self, n: int) -> None:
        self.instances = [copy.deepcopy(self.prototype) for _ in range(n)]
        for inst in self.instances:
            reset = getattr(inst, "reset", None)
            if callable(reset):
                reset()

    def get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        return np.array(
            [np.asarray(c.get_control(t, x), dtype=float).reshape(2) for c, x in zip(self.instances, X)]
        )


def _as_batch(controller: Any) -> Any:
    if has_batch(controller):
        return controller
    if not callable(getattr(controller, "get_control", None)):
        raise TypeError(f"{type(controller).__name__} has no get_control(t, x) method")
    return _PerRun(controller)


class SwitchingController(BatchController):
    """``first`` until ``to_second`` holds, then ``second`` (and back when ``to_first`` holds, if given).

    Attributes after a step: ``active_second`` bool [n] (True = run uses ``second``), ``switch_times`` [n] s.
    """

    supports_active = True

    def __init__(self, first: Any, second: Any, to_second: Condition, to_first: Condition | None = None):
        self.first = _as_batch(first)
        self.second = _as_batch(second)
        self.to_second = to_second
        self.to_first = to_first
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.first.reset_batch(n)
        self.second.reset_batch(n)
        self.active_second = np.zeros(n, dtype=bool)
        self.switch_times = np.full(n, np.nan)

    @property
    def pause_kind(self) -> str | None:
        """``switch`` when both sub-controllers can be paused (its flags update on every row, and
        :meth:`snapshot_rows` restores them on the paused ones), else None."""
        return "switch" if pause_kind(self.first) and pause_kind(self.second) else None

    def snapshot_rows(self) -> Any:
        """The flags and switch times now (and the sub-controllers' snapshots): ``restore(rows)`` puts them
        back on ``rows`` after a step."""
        flags, times = self.active_second.copy(), self.switch_times.copy()
        inner = [r for r in (snapshot_rows(self.first), snapshot_rows(self.second)) if r is not None]

        def restore(rows: np.ndarray) -> None:
            self.active_second[rows] = flags[rows]
            self.switch_times[rows] = times[rows]
            for r in inner:
                r(rows)

        return restore

    @staticmethod
    def _call(controller: Any, t: float, X: np.ndarray, mask: np.ndarray) -> np.ndarray:
        if getattr(controller, "supports_active", False):
            return np.asarray(controller.get_control_batch(t, X, active=mask), dtype=float)
        return np.asarray(controller.get_control_batch(t, X), dtype=float)

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Torques [n, 2] for measured states X [n, 4]; ``active`` [n] (optional, from an enclosing switch)
        limits the rows that matter. Flags still update for every row."""
        X = np.asarray(X, dtype=float)
        on_second = self.active_second
        if not on_second.all():
            flip = np.asarray(self.to_second(t, X), dtype=bool) & ~on_second
            if flip.any():
                first_time = flip & np.isnan(self.switch_times)
                self.switch_times[first_time] = t
                on_second = on_second | flip
        if self.to_first is not None and self.active_second.any():
            back = np.asarray(self.to_first(t, X), dtype=bool) & self.active_second
            on_second = on_second & ~back
        self.active_second = on_second
        need = np.ones(len(X), dtype=bool) if active is None else np.asarray(active, dtype=bool)
        u_first = self._call(self.first, t, X, need & ~on_second)
        u_second = self._call(self.second, t, X, need & on_second)
        return np.where(on_second[:, None], u_second, u_first)
