"""Stage v3 (stages.md V3): random resets by a PID with gravity compensation, wrapped around the controller under
test, for a batch of runs (one per (seed, repetition)).

Per run a :class:`ResetSchedule` is drawn from the run's own generator (:func:`draw_schedule`, in this order):
targets ``uniform(0, 2 pi, (factor n + 1, 4)) - pi`` with the velocities multiplied by 0, then the reset times
``linspace(T/(n+1), T - T/(n+1), n) + jitter 2 (U[0,1)(n) - 1/2)`` with ``inf`` appended (n = 15, T = 60 s).

:class:`ResetController` is called once per control step with the measured states and the time ``t`` before the
step, for every run at once, and follows the reference's ``GlobalPolicyTestingControllerV2`` per run:

1. not resetting and ``t >= times[c]``: start reset c (PID goal = targets[c], timer = 0, gravity compensation on),
   c += 1;
2. resetting and ``timer > reset_length``: the reset ends (gravity compensation off);
3. resetting: ``u = clip(P + I + D, +-6) - G(q)`` and ``timer += t - t_last``; otherwise ``u`` = the controller's
   output, its passive joint clipped to ``+-controller_passive_limit`` (0: none; 6: the reference's behaviour);
4. ``t_last = t`` (every call).

The PID keeps the reference's quirks: e = goal - q (no angle wrapping), P = kp e, I = ki sum(all e so far) dt_pid,
D = kd (e_k - e_{k-1}) / dt_pid once more than 2 errors were logged (else 0), dt_pid = 0.001 while the simulator
steps 0.002 s, and the error history is never cleared: the integral runs over all resets of a run and D spans the
gap between two resets.

The controller under test is not called while its run is resetting (as in the reference, its internal state does
not advance then). For a batch of runs this needs a controller whose rows can be paused, which it declares by its
``pause_kind`` (:data:`simulator.controller.PAUSE_KINDS`): stateless controllers and those that honour ``active``
masks are called once per step for all runs (what a ``switch`` controller changes on the paused rows, its flags,
is restored by its ``snapshot_rows``); any other controller gets one copy per run, called only on that run's own
steps. Either way a run inside a batch is bit-identical to the same run alone. This module knows no controller
class: it asks the protocol.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from simulator import plant
from simulator.controller import (
    CONTROLLER_FAULTS,
    BatchController,
    fault_text,
    has_batch,
    pause_kind,
    snapshot_rows,
)
from simulator.parameters import ModelParameters


@dataclasses.dataclass(frozen=True)
class ResetSchedule:
    """When the resets of one run start (``times`` [n + 1] s, ``inf`` last) and the poses they drive to
    (``targets`` [factor n + 1, 4]; only q1, q2 are used)."""

    times: np.ndarray
    targets: np.ndarray


def v3_rng(seed: int, repetition: int) -> np.random.Generator:
    """The generator of repetition ``repetition`` under root ``seed``: ``SeedSequence(seed, spawn_key=(rep,))``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(repetition),)))


def draw_schedule(rng: np.random.Generator, cfg: dict[str, Any], t_final: float) -> ResetSchedule:
    """Targets, then reset times, from ``rng`` (module docstring); ``cfg`` is a v3 stage's ``v3`` section."""
    n = int(cfg["n_resets"])
    targets = rng.uniform(0.0, 2.0 * np.pi, (int(cfg["n_targets_factor"]) * n + 1, 4)) - np.pi
    targets[:, 2:] *= 0.0
    spacing = t_final / float(n + 1)
    times = np.linspace(spacing, t_final - spacing, n) + float(cfg["reset_jitter"]) * 2.0 * (rng.random(n) - 0.5)
    return ResetSchedule(times=np.append(times, np.inf), targets=targets)


# ------------------------------------------------------------------------------------------------ pausing rows
class _Paused:
    """Calls a pausable batch controller for the active rows only, restoring what it changed on the others
    (:func:`~simulator.controller.snapshot_rows`)."""

    def __init__(self, controller: Any):
        self.controller = controller
        self.masked = getattr(controller, "supports_active", False)
        self.faults: dict[int, str] = {}  # a batch controller's fault fails the whole batch (the simulator's driver)

    def reset(self, n: int) -> None:
        self.faults = {}
        self.controller.reset_batch(n)

    def __call__(self, t: float, X: np.ndarray, active: np.ndarray) -> np.ndarray:
        paused = ~active
        restore = snapshot_rows(self.controller) if paused.any() else None
        if self.masked:
            u = self.controller.get_control_batch(t, X, active=active)
        else:
            u = self.controller.get_control_batch(t, X)
        if restore is not None:
            restore(paused)
        rows = getattr(self.controller, "pop_row_faults", None)  # a sandboxed controller's runs that failed
        if callable(rows):
            self.faults.update(rows())
        return np.asarray(u, dtype=float)


class _PerRun:
    """One copy of the controller per run, each called only on its own run's active steps."""

    def __init__(self, controller: Any):
        self.prototype = controller
        self.batch = has_batch(controller)
        if not self.batch and not callable(getattr(controller, "get_control", None)):
            raise TypeError("controller has no get_control(t, x) method")
        self.instances: list[Any] = []
        self.faults: dict[int, str] = {}

    def reset(self, n: int) -> None:
        self.instances = [copy.deepcopy(self.prototype) for _ in range(n)]
        self.faults = {}
        for i, inst in enumerate(self.instances):
            try:
                if self.batch:
                    inst.reset_batch(1)
                elif callable(getattr(inst, "reset", None)):
                    inst.reset()
            except CONTROLLER_FAULTS as err:
                self.faults[i] = f"t=0.000 s: reset raised {fault_text(err)}"

    def __call__(self, t: float, X: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Torques [n, 2]; a run whose copy faults (raises, wrong shape) is recorded in ``faults`` and gets 0."""
        u = np.zeros((len(X), 2))
        for i in np.flatnonzero(active):
            if i in self.faults:
                continue
            inst = self.instances[i]
            try:
                if self.batch:
                    ui = np.asarray(inst.get_control_batch(t, X[i : i + 1]), dtype=float)
                    if ui.shape != (1, 2):
                        raise ValueError(f"get_control_batch returned shape {ui.shape}, expected (1, 2)")
                    u[i] = ui[0]
                else:
                    ui = np.asarray(inst.get_control(t, X[i]), dtype=float)
                    if ui.shape != (2,):
                        raise ValueError(f"get_control returned shape {ui.shape}, expected (2,)")
                    u[i] = ui
            except CONTROLLER_FAULTS as err:  # a faulty copy fails its own run, not the batch
                self.faults[int(i)] = f"t={t:.3f} s: {fault_text(err)}"
                u[i] = 0.0
        return u


# ------------------------------------------------------------------------------------------------ the wrapper
class ResetController(BatchController):
    """The v3 reset logic around ``controller`` for ``len(schedules)`` runs (module docstring).

    ``cfg``: a v3 stage's ``v3`` section; ``plant_params``: the simulated plant (its gravity vector is
    compensated); ``robot_params``: the robot (its passive joint is the one limited to
    ``cfg['controller_passive_limit']`` for the controller under test).

    After a simulation: ``intervals[i]`` = [(start, end, target index)] of run i's resets (end = the time of the
    first call back to the controller, ``inf`` if the run ended resetting); ``in_reset`` [n, steps] bool;
    ``faults`` {run: reason} of runs whose own controller copy faulted (that run's controller torque is then 0).
    """

    def __init__(self, controller: Any, schedules: list[ResetSchedule], cfg: dict[str, Any],
                 plant_params: ModelParameters, robot_params: ModelParameters, n_steps: int):
        self.inner = _Paused(controller) if has_batch(controller) and pause_kind(controller) else _PerRun(controller)
        self.schedules = list(schedules)
        self.n = len(self.schedules)
        self.times = np.stack([s.times for s in self.schedules]) if self.n else np.zeros((0, 1))
        self.targets = np.stack([s.targets for s in self.schedules]) if self.n else np.zeros((0, 1, 4))
        self.reset_length = float(cfg["reset_length"])
        pid = cfg["pid"]
        self.kp, self.ki, self.kd, self.dt_pid = (float(pid[k]) for k in ("kp", "ki", "kd", "dt"))
        self.pid_limit = np.asarray(pid["torque_limit"], dtype=float)
        self.gravity = bool(pid["gravity_compensation"])
        self.plant = plant.constants(plant_params)
        passive = [j for j, a in enumerate(robot_params.actuation) if a == 0.0]
        self.passive = passive[0] if passive else None
        self.passive_limit = float(cfg["controller_passive_limit"])
        self.n_steps = int(n_steps)
        self.max_errors = self.n_steps + 1

    def reset_batch(self, n: int) -> None:
        if n != self.n:
            raise ValueError(f"ResetController has {self.n} schedules, asked to reset a batch of {n}")
        self.inner.reset(n)
        self.counter = np.zeros(n, dtype=np.int64)
        self.resetting = np.zeros(n, dtype=bool)
        self.timer = np.zeros(n)
        self.last_t = np.zeros(n)
        self.goal = np.zeros((n, 2))
        self.errors = np.zeros((n, 2, self.max_errors))  # the PID's error history, never cleared
        self.n_errors = np.zeros(n, dtype=np.int64)
        self.intervals: list[list[list[Any]]] = [[] for _ in range(n)]
        self.in_reset = np.zeros((n, self.n_steps), dtype=bool)
        self.step = 0

    @property
    def faults(self) -> dict[int, str]:
        return dict(self.inner.faults)

    def _pid(self, i: int, q: np.ndarray) -> np.ndarray:
        e = self.goal[i] - q
        k = self.n_errors[i]
        self.errors[i, :, k] = e
        self.n_errors[i] = k = k + 1
        out = np.empty(2)
        for j in range(2):
            hist = self.errors[i, j, :k]
            p = self.kp * e[j]
            integral = self.ki * np.sum(hist) * self.dt_pid
            d = self.kd * (hist[-1] - hist[-2]) / self.dt_pid if k > 2 else 0.0
            out[j] = min(max(p + integral + d, -self.pid_limit[j]), self.pid_limit[j])
        return out

    def get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        n = self.n
        rows = np.arange(n)
        due = self.times[rows, self.counter]
        start = ~self.resetting & (t >= due)
        if start.any():
            for i in np.flatnonzero(start):
                c = self.counter[i]
                self.goal[i] = self.targets[i, c, :2]
                self.intervals[i].append([float(t), float("inf"), int(c)])
            self.counter[start] += 1
            self.timer[start] = 0.0
            self.resetting |= start
        end = self.resetting & (self.timer > self.reset_length)
        if end.any():
            for i in np.flatnonzero(end):
                self.intervals[i][-1][1] = float(t)
            self.resetting &= ~end
        u = np.zeros((n, 2))
        active = ~self.resetting
        if active.any():
            uc = self.inner(t, X, active)
            if uc.shape != (n, 2):
                raise ValueError(f"controller returned shape {uc.shape}, expected ({n}, 2)")
            if self.passive is not None:
                lim = self.passive_limit
                uc[:, self.passive] = np.clip(uc[:, self.passive], -lim, lim)
            u[active] = uc[active]
        if self.resetting.any():
            idx = np.flatnonzero(self.resetting)
            for i in idx:
                u[i] = self._pid(int(i), X[i, :2])
            if self.gravity:
                u[idx] -= plant.gravity_vector(X[idx], self.plant)
            self.timer[idx] += t - self.last_t[idx]
            if self.step < self.n_steps:
                self.in_reset[idx, self.step] = True
        self.last_t[:] = t
        self.step += 1
        return u
