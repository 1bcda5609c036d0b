"""The robot as a black box with a clock: a learner's only access to the true plant of a stage.

    from simulator.robot import Robot
    robot = Robot("hw", "pendubot", budget_s=60.0, seed=0)    # a stage name or the path of a stage file
    trials = robot.run(policy, seconds=5.0, n=2)             # two trials from rest, stepped as one batch
    robot.used_s, robot.remaining_s                          # 10.0, 50.0

**What the learner knows** (the attributes of a :class:`Robot`): ``design``, the model the stage gives its
controllers (for a ``hw`` stage the design model: geometry, masses and inertias, no friction, no motor inertia;
:meth:`simulator.stage.Stage.controller_parameters`) with the robot's torque limits; ``torque_limit``, the commands
the robot accepts [Nm] per joint (the passive joint's is the stage's ``hw.controller_passive_limit``); ``control_dt``,
the period of the control loop [s]; ``x0`` (the state at rest), ``goal`` and ``task_seconds`` (the length of the
stage's experiments). The true plant (the identified model with its friction and motor inertia) stays inside.

**A trial** starts at rest (``x0``, the hanging state; a robot is reset by letting it come to rest, which is not
counted) and runs ``seconds`` at the control rate: at every control instant ``t_k = k control_dt`` the policy is
called with the *measured* states of the batch, ``policy(t_k, X [n, 4]) -> U [n, 2]`` [Nm]; each command is clipped
to ``torque_limit`` and held over the simulator steps of the period (zero-order hold). The plant is stepped exactly
as the stage's experiments are (:func:`simulator.simulate.simulate_batch`: the stage's integrator and step, the
motors' responsiveness, and for a ``hw`` stage with ``pulses.on_both_joints`` a motor on both joints). What a trial
feels is what the robot in the lab feels: the sensors' noise and delay of the stage, the motors' responsiveness, and
no one pushing it. The stage's torque pulses are the protocol of its scored experiments (the competition's
perturbation script), not part of the robot: a trial has them only with ``pulses=True`` (then drawn as for one of the stage's experiments, over
``task_seconds``, and cut to the trial's length, from the robot's own streams, never the scored experiments' draws), e.g. to
check a stabiliser against them on the robot, which is counted like any trial.

**What a trial returns** (:class:`Trials`): the measured states at the control instants ``t_0 .. t_K`` (K + 1 of
them: the last one after the last command) and the K commands the robot applied; never the true states.

**The clock** counts every simulated second of every trial, a batch of n trials as n trials, in simulator steps
(integers: exact), read in seconds as ``used_s``. With a budget the robot refuses a run that does not fit in what
is left (:class:`RobotBudgetError`, nothing is run, nothing is counted); a trial whose policy fails (raises, returns
a wrong shape or a non-finite torque) has run and is counted, then :class:`RobotError` says why.

**Seeds**: the i-th trial this robot runs (batched trials counted one by one, in order) draws its sensor noise from
``SeedSequence([ROBOT_ENTROPY, seed], spawn_key=(i, 1))`` and its pulses from ``spawn_key=(i, 0)``: a batch of n
trials gives exactly what n single trials give, and the same seed gives the same trials.

**The seal** (:func:`sealed_plant`): while it is active, building a stage's true plant
(:meth:`simulator.stage.Stage.robot_parameters`) anywhere but inside a :class:`Robot` raises
:class:`TruePlantAccess`, for a stage whose true plant differs from its design model. A test runs a learner inside
it to check that the learner touches the robot only through this object.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from simulator.common import one_line
from simulator.controller import BatchController
from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness, gaussian_pulses
from simulator.errors import RobotBudgetError, RobotError, TruePlantAccess
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage

#: entropy of the robot's noise and pulse streams (disjoint from the stage's experiments, which use the bare seed)
ROBOT_ENTROPY = 29_060_029
KINDS = ("v2", "hw")
Policy = Callable[[float, np.ndarray], np.ndarray]

_INSIDE: contextvars.ContextVar[bool] = contextvars.ContextVar("inside_robot", default=False)


@dataclasses.dataclass(frozen=True)
class Trials:
    """n trials of K control periods: ``t`` [K + 1] control instants [s] from the start of a trial; ``x`` [n, K + 1, 4]
    measured states at those instants (rad, rad/s: what the policy saw, then the state after the last command);
    ``u`` [n, K, 2] the commands applied [Nm] (clipped); ``first`` the robot's index of trial 0; ``pulses`` whether
    the stage's pulses acted."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    first: int
    pulses: bool

    def __len__(self) -> int:
        return self.x.shape[0]

    @property
    def seconds(self) -> float:
        """The length of one trial [s]."""
        return float(self.t[-1])

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All one-period transitions of all trials: (X [n K, 4], U [n K, 2], X_next [n K, 4]), trial by trial."""
        X = self.x[:, :-1].reshape(-1, 4)
        return X, self.u.reshape(-1, 2), self.x[:, 1:].reshape(-1, 4)


class _HeldPolicy(BatchController):
    """The robot's control loop: ``policy`` at every ``hold``-th simulator step on the measured states, its
    command clipped to ``limit`` and held in between."""

    def __init__(self, policy: Policy, hold: int, periods: int, limit: np.ndarray, dt: float):
        self.policy, self.hold, self.periods, self.limit, self.dt = policy, hold, periods, limit, dt

    def reset_batch(self, n: int) -> None:
        self.n, self.calls, self.u = n, 0, np.zeros((n, 2))

    def get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        k = self.calls // self.hold
        if self.calls % self.hold == 0 and k < self.periods:
            u = np.asarray(self.policy(k * self.hold * self.dt, np.array(X, dtype=float)), dtype=float)
            if u.shape != (self.n, 2):
                raise ValueError(f"the policy returned shape {u.shape}, expected ({self.n}, 2)")
            if not np.isfinite(u).all():
                raise ValueError(f"the policy returned a non-finite torque at t = {k * self.hold * self.dt:.3f} s")
            self.u = np.clip(u, -self.limit, self.limit)
        self.calls += 1
        return self.u


class Robot:
    """The true plant of ``stage`` (a name or a stage file's path) for ``robot``, behind a clock and a budget
    (module docstring). ``budget_s`` [s] (``math.inf``: none), ``control_dt`` [s] (a multiple of the stage's
    step), ``seed`` (the trials' noise and pulse streams)."""

    def __init__(self, stage: Stage | str | Path, robot: str, budget_s: float = math.inf, control_dt: float = 0.02,
                 seed: int = 0):
        st = stage if isinstance(stage, Stage) else load_stage(stage)
        if st.kind not in KINDS:
            raise RobotError(f"stage '{st.name}' is of kind {st.kind}: a robot needs a stage of kind "
                             f"{' or '.join(KINDS)}")
        if robot not in st.robots:
            raise RobotError(f"stage '{st.name}' has no robot '{robot}' (valid: {', '.join(st.robots)})")
        if isinstance(budget_s, bool) or not isinstance(budget_s, (int, float)) or not budget_s > 0:
            raise RobotError(f"the robot budget must be a positive number of seconds, got {budget_s!r}")
        hold = round(control_dt / st.dt) if control_dt > 0 else 0
        if hold < 1 or abs(hold * st.dt - control_dt) > 1e-9 * control_dt:
            raise RobotError(f"control_dt must be a positive multiple of the stage's step {st.dt:g} s, "
                             f"got {control_dt!r}")
        self.robot, self.stage_name, self.stage_sha256 = robot, st.name, st.sha256
        self.design: ModelParameters = st.controller_parameters(robot)
        self.control_dt = float(hold * st.dt)
        self.x0 = tuple(st.x0)
        self.goal = tuple(st.goal)
        self.task_seconds = float(st.t_final - st.t0)
        self.seed = int(seed)
        self.budget_s = float(budget_s)
        self.log: list[dict[str, Any]] = []
        self.__hold, self.__dt, self.__integrator = hold, st.dt, st.integrator
        self.__budget_steps = math.inf if math.isinf(budget_s) else math.floor(budget_s / st.dt + 1e-9)
        self.__steps = 0
        self.__trials = 0
        token = _INSIDE.set(True)
        try:
            true = st.robot_parameters(robot)
        finally:
            _INSIDE.reset(token)
        passive = 1 if true.actuation == (1.0, 0.0) else 0
        limit = np.array(true.torque_limit, dtype=float)
        self.__plant, self.__sensing, self.__pulses = true, Disturbances(), None
        if st.kind == "hw":
            cfg = st.hw
            limit[passive] = float(cfg["controller_passive_limit"])
            if cfg["pulses"]["on_both_joints"]:  # both motors exist: as the stage's experiments (scoring.hw)
                top = max(true.tl1, true.tl2)
                self.__plant = true.replace(tl1=true.tl1 or top, tl2=true.tl2 or top)
            mn, dl = cfg["measurement_noise"], cfg["delay"]
            self.__sensing = Disturbances(
                measurement_noise=MeasurementNoise(float(mn["sigma"]), mn["mode"]) if float(mn["sigma"]) > 0 else None,
                responsiveness=Responsiveness(float(cfg["responsiveness"]["k"])),
                delay=Delay(float(dl["seconds"]), dl["mode"]) if float(dl["seconds"]) > 0 else None,
            )
            self.__pulses = cfg["pulses"]
        self.torque_limit: tuple[float, float] = (float(limit[0]), float(limit[1]))
        self.__limit = limit

    # ------------------------------------------------------------------ the clock
    @property
    def used_steps(self) -> int:
        """Simulator steps run on the robot so far (all trials)."""
        return self.__steps

    @property
    def used_s(self) -> float:
        """Robot time used so far [s]."""
        return self.__steps * self.__dt

    @property
    def remaining_s(self) -> float:
        """Robot time left [s] (``inf`` without a budget)."""
        return math.inf if math.isinf(self.__budget_steps) else (self.__budget_steps - self.__steps) * self.__dt

    @property
    def n_trials(self) -> int:
        """Trials run so far."""
        return self.__trials

    def periods(self, seconds: float) -> int:
        """Control periods in a trial of ``seconds`` (a positive multiple of ``control_dt``), else RobotError."""
        ok = isinstance(seconds, (int, float)) and not isinstance(seconds, bool) and math.isfinite(seconds)
        k = round(seconds / self.control_dt) if ok else 0
        if k < 1 or abs(k * self.control_dt - seconds) > 1e-9 * max(1.0, seconds):
            raise RobotError(f"a trial's length must be a positive multiple of the control period "
                             f"{self.control_dt:g} s, got {seconds!r}")
        return k

    # ------------------------------------------------------------------ trials
    def run(self, policy: Policy, seconds: float, n: int = 1, pulses: bool = False) -> Trials:
        """Run n trials of ``seconds`` from rest with ``policy(t, X [n, 4]) -> U [n, 2]`` (module docstring)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise RobotError(f"the number of trials must be a positive integer, got {n!r}")
        if pulses and self.__pulses is None:
            raise RobotError(f"stage '{self.stage_name}' has no torque pulses (only a hw stage has them)")
        K = self.periods(seconds)
        steps = K * self.__hold
        need = int(n) * steps
        if self.__steps + need > self.__budget_steps:
            raise RobotBudgetError(one_line(
                f"robot budget exhausted: {n} trial(s) of {K * self.control_dt:g} s need {need * self.__dt:g} s, "
                f"{self.remaining_s:g} s of {self.budget_s:g} s are left"))
        first = self.__trials
        dists, rngs = [], []
        for i in range(first, first + int(n)):
            seq = np.random.SeedSequence([ROBOT_ENTROPY, self.seed], spawn_key=(i, 1))
            rngs.append(np.random.default_rng(seq))
            d = self.__sensing
            if pulses:
                pc = self.__pulses
                prng = np.random.default_rng(np.random.SeedSequence([ROBOT_ENTROPY, self.seed], spawn_key=(i, 0)))
                d = dataclasses.replace(d, pulses=gaussian_pulses(
                    prng, t_max=self.task_seconds, dt=self.__dt, n_per_joint=int(pc["n_per_joint"]),
                    min_t_dist=float(pc["min_t_dist"]), sigma=tuple(pc["sigma"]), amplitude=tuple(pc["amplitude"])))
            dists.append(d)
        # one step more than counted: its measurement is the state after the last command (it is never integrated
        # into anything the learner sees)
        config = SimConfig(dt=self.__dt, t0=0.0, t_final=(steps + 0.5) * self.__dt, x0=self.x0,
                           integrator=self.__integrator)
        loop = _HeldPolicy(policy, self.__hold, K, self.__limit, self.__dt)
        with np.errstate(over="ignore", invalid="ignore"):
            res = simulate_batch(loop, self.__plant, dists, rngs, config=config)
        if res.X_meas.shape[1] != steps + 1:  # the float time grid (t += dt) has exactly the steps asked for
            raise AssertionError(f"simulated {res.X_meas.shape[1]} steps, expected {steps + 1}")
        self.__steps += need
        self.__trials += int(n)
        self.log.append({"first_trial": first, "n": int(n), "seconds": K * self.control_dt, "pulses": bool(pulses)})
        failed = [(i, f) for i, f in enumerate(res.failure) if f is not None]
        if failed:
            i, reason = failed[0]
            raise RobotError(one_line(f"trial {first + i} failed (its {K * self.control_dt:g} s are counted): {reason}"))
        h = self.__hold
        return Trials(t=np.arange(K + 1) * self.control_dt, x=res.X_meas[:, ::h].copy(),
                      u=res.U_con[:, : steps : h].copy(), first=first, pulses=bool(pulses))


@contextlib.contextmanager
def sealed_plant() -> Iterator[None]:
    """While active, :meth:`Stage.robot_parameters` raises :class:`TruePlantAccess` outside a :class:`Robot` for a
    stage whose true plant differs from its design model (module docstring)."""
    original = Stage.robot_parameters

    def guarded(self: Stage, robot: str) -> ModelParameters:
        true = original(self, robot)
        if not _INSIDE.get() and self.kind == "hw" and true != self.controller_parameters(robot):
            raise TruePlantAccess(f"the true {robot} plant of stage '{self.name}' was built outside the robot "
                                  "(simulator.robot.Robot)")
        return true

    Stage.robot_parameters = guarded  # type: ignore[method-assign]
    try:
        yield
    finally:
        Stage.robot_parameters = original  # type: ignore[method-assign]
