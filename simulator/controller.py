"""The controller protocol every controller follows, and trivial controllers (the simulator's layer: nothing here
imports ``controllers``; ``controllers.base`` re-exports all of it).

A controller is any object with ``get_control(t, x) -> ndarray (2,)``: ``t`` the time [s] before the step, ``x`` the
measured state [q1, q2, q1', q2'] (rad, rad/s), the result the torques [u1, u2] in Nm (the simulator clips to the
torque limits and zeroes the passive joint). Optional:

* ``reset()`` is called before every run (no state may leak from one run into the next);
* ``get_control_batch(t, X) -> ndarray (n, 2)`` for ``X`` of shape (n, 4) steps n independent runs in one call;
  a batch controller also implements ``reset_batch(n)``, called before a batch of n runs. Without a batch method
  the simulator gives each run its own copy of the controller and calls it per run;
* a batch controller that sets the class attribute ``supports_active = True`` also accepts
  ``get_control_batch(t, X, active=mask)`` with ``mask`` bool (n,): only the rows where ``mask`` is True are
  used (the others may be anything), so it may skip them. :class:`controllers.switching.SwitchingController`
  passes the mask of the runs currently using that sub-controller;
* ``pause_kind`` says how a batch controller's runs can be paused, for stage v3's resets (:func:`pause_kind`),
  and ``snapshot_rows()`` restores what a ``switch`` controller changes on paused runs (:func:`snapshot_rows`).

Note the argument order: time first, ``get_control(t, x)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from simulator.errors import NotAController, shown


@runtime_checkable
class Controller(Protocol):
    def get_control(self, t: float, x: np.ndarray) -> np.ndarray: ...


#: what a controller may raise that fails its runs instead of the harness: any Exception, and ``SystemExit``
#: (``sys.exit()`` inside ``get_control``). ``KeyboardInterrupt`` is not among them: Ctrl-C still interrupts.
CONTROLLER_FAULTS: tuple[type[BaseException], ...] = (Exception, SystemExit)


def fault_text(err: BaseException) -> str:
    """One-line reason of a controller fault (``sys.exit(3)`` for SystemExit, else ``Type: message``)."""
    if isinstance(err, SystemExit):
        return f"sys.exit({shown(err.code)}) called"
    return f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__


#: how the runs of a batch controller can be paused. Stage v3 resets some runs of a batch (a PID drives them) while
#: the others go on, and a paused run's controller state must not advance (:mod:`scoring.v3_resets`). A controller
#: declares one of these as its ``pause_kind`` (the default, None: the harness calls one copy per run instead):
#:
#: * ``stateless``: its torques depend on (t, X) alone; it is called for every run;
#: * ``masked``: it honours ``active`` (``supports_active``): the rows outside the mask keep their state;
#: * ``switch``: it is called for every run (with ``active`` if it supports it) and changes nothing on a paused
#:   row but what :meth:`snapshot_rows` restores (the switch flags of :class:`controllers.switching.
#:   SwitchingController`).
#:
#: A wrapper's kind depends on what it wraps (e.g. ``masked`` if its inner controller has a kind, else None); a
#: subclass that adds per-run state must declare its own kind.
PAUSE_KINDS = ("stateless", "masked", "switch")


def pause_kind(controller: Any) -> str | None:
    """The controller's ``pause_kind`` (one of :data:`PAUSE_KINDS`), or None if it declares none."""
    kind = getattr(controller, "pause_kind", None)
    return kind if kind in PAUSE_KINDS else None


def snapshot_rows(controller: Any) -> Callable[[np.ndarray], None] | None:
    """``controller.snapshot_rows()``: a function that, called with a bool mask [n] after a step, restores the
    masked rows of the per-run state the step changed on every row (None: nothing to restore)."""
    method = getattr(controller, "snapshot_rows", None)
    return method() if callable(method) else None


def has_batch(controller: Any) -> bool:
    """True if the controller steps many runs at once (``get_control_batch`` and ``reset_batch``)."""
    return callable(getattr(controller, "get_control_batch", None)) and callable(
        getattr(controller, "reset_batch", None)
    )


def per_run(controller: Any) -> bool:
    """True if the controller's cost is the same for every run it steps, one call per run (no batch methods;
    a sandboxed user file says so for the controller in its process): its benchmark's runs are then split into
    equal chunks (:func:`scoring.chunks.chunks`), not by criterion."""
    return bool(getattr(controller, "per_run", not has_batch(controller)))


class BatchController:
    """Base class for controllers written for batches: implement ``get_control_batch`` and ``reset_batch``;
    ``get_control``/``reset`` are derived (a batch of one). ``pause_kind``: see :data:`PAUSE_KINDS`."""

    pause_kind: str | None = None

    def snapshot_rows(self) -> Callable[[np.ndarray], None] | None:
        """See :func:`snapshot_rows`: nothing to restore unless a subclass says otherwise."""
        return None

    def reset(self) -> None:
        self.reset_batch(1)

    def get_control(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.get_control_batch(t, np.asarray(x, dtype=float)[None, :])[0]

    def reset_batch(self, n: int) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def get_control_batch(self, t: float, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class ZeroController(BatchController):
    """Always zero torque."""

    pause_kind = "stateless"

    def reset_batch(self, n: int) -> None:
        pass

    def get_control_batch(self, t: float, x: np.ndarray) -> np.ndarray:
        return np.zeros((len(x), 2))


class OpenLoopController(BatchController):
    """Open-loop torque ``u(t)``: ``function(t) -> (2,)`` of the time before the step."""

    pause_kind = "stateless"

    def __init__(self, function: Callable[[float], Any]):
        self.function = function

    def reset_batch(self, n: int) -> None:
        pass

    def get_control_batch(self, t: float, x: np.ndarray) -> np.ndarray:
        u = np.asarray(self.function(t), dtype=float).reshape(2)
        return np.broadcast_to(u, (len(x), 2)).copy()


class LinearFeedback(BatchController):
    """u = u0 - K (x - x_goal) with K of shape (2, 4); no wrapping (a simple test controller)."""

    pause_kind = "stateless"

    def __init__(self, K: np.ndarray, goal: np.ndarray, u0: np.ndarray | None = None):
        self.K = np.asarray(K, dtype=float).reshape(2, 4)
        self.goal = np.asarray(goal, dtype=float).reshape(4)
        self.u0 = np.zeros(2) if u0 is None else np.asarray(u0, dtype=float).reshape(2)

    def reset_batch(self, n: int) -> None:
        pass

    def get_control_batch(self, t: float, x: np.ndarray) -> np.ndarray:
        e = x - self.goal
        # explicit sums, not a matmul: BLAS kernels change with the batch size and would break batch == single
        u = self.u0 - e[:, :1] * self.K[:, 0] - e[:, 1:2] * self.K[:, 1] - e[:, 2:3] * self.K[:, 2] - e[:, 3:] * self.K[:, 3]
        return u


class ReferenceStyleController:
    """A controller written for the reference harness, ``get_control_output(x, t)`` (state first) with optional
    ``init()`` / ``reset()``, adapted to this protocol, ``get_control(t, x)``. Before every run its ``reset()`` and
    then its ``init()`` are called (where it has them). The adapter is the only place the order is swapped, so the
    two protocols cannot be confused: an object that has both methods is refused (see :func:`as_controller`)."""

    def __init__(self, inner: Any):
        self.inner = inner

    def reset(self) -> None:
        for name in ("reset", "init"):
            method = getattr(self.inner, name, None)
            if callable(method):
                method()

    def get_control(self, t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.inner.get_control_output(x, t), dtype=float)


def as_controller(obj: Any, what: str = "the controller") -> Any:
    """``obj`` if it follows this protocol (``get_control(t, x)`` or the batch methods), a
    :class:`ReferenceStyleController` if it follows the reference's (``get_control_output(x, t)``), else raise
    :class:`NotAController` with a one-line message."""
    ours = callable(getattr(obj, "get_control", None)) or has_batch(obj)
    reference = callable(getattr(obj, "get_control_output", None))
    if ours and reference and not has_batch(obj):
        raise NotAController(f"{what} ({type(obj).__name__}) has both get_control(t, x) and the reference's "
                             "get_control_output(x, t): keep one, so the argument order is unambiguous")
    if ours:
        return obj
    if reference:
        return ReferenceStyleController(obj)
    raise NotAController(f"{what} ({type(obj).__name__}) has neither get_control(t, x) nor the reference's "
                         "get_control_output(x, t)")


def is_controller(obj: Any) -> bool:
    """True for an object of either protocol (see :func:`as_controller`)."""
    return (callable(getattr(obj, "get_control", None)) or has_batch(obj)
            or callable(getattr(obj, "get_control_output", None)))
