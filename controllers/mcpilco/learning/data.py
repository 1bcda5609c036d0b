"""Where MC-PILCO's data come from: the trials on the plant the learner may touch, and the time spent on it.

A data source runs a policy (states [n, 4] -> the actuated joint's torques [n], held for 20 ms) for some seconds and
returns a :class:`Trial`: the states the learner has at the 50 Hz control instants, the torques applied over each
control period, and the transitions (x_k, u_k, x_{k+1}) the model learns from. Its ``seconds`` count every second
run on the plant (the interaction, the robot time of a real robot). The learner knows of the plant only its
``design`` model (the prior mean) and the ``robot`` name; the true trajectory a trial also carries (``T500``,
``X500``) is for the log's summary (:func:`trial_summary`).

* :class:`SimulatorTrials`: a stage's nominal plant (v2, v3), sampled exactly at the control instants;
* :class:`RobotTrials`: a robot (:class:`simulator.robot.Robot`, the black box with a clock: a ``hw`` stage or a
  user's stage file): the data are the measured states at the control instants, every second is on the robot's
  clock, and the learner never sees the true plant (its summaries use the measured states and the design model).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.mcpilco.deployment.hold import PolicyController
from simulator import plant
from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness
from simulator.errors import RobotBudgetError
from simulator.parameters import ModelParameters
from simulator.robot import Robot, Trials
from simulator.simulate import SimConfig, simulate
from simulator.stage import Stage, load_stage

HOLD = 10  # simulator steps per control period

#: a policy as a data source runs it: states [n, 4] -> the actuated joint's torques [n]
PolicyFn = Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass
class Trial:
    """One run on the plant: ``X`` [K, 4] the states at the control instants (K + 1 with the final state where the
    source has it), ``U`` [K'] the torques applied over each period, the transitions (:meth:`transitions`) and the
    true 500 Hz trajectory ``T500`` [M], ``X500`` [M, 4] for the summary."""

    X: np.ndarray
    U: np.ndarray
    T500: np.ndarray
    X500: np.ndarray

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X [n, 4], U [n], Xn [n, 4]): consecutive samples and the torque between them."""
        n = min(len(self.X) - 1, len(self.U))
        return self.X[:n], self.U[:n], self.X[1 : n + 1]


class Sequence:
    """Open-loop torques, one value per call (the hold controller calls it once per control period)."""

    def __init__(self, values: np.ndarray):
        self.values = values
        self.k = 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        v = self.values[min(self.k, len(self.values) - 1)]
        self.k += 1
        return np.full(len(X), v)


def exploration(u_max: float, seconds: float, Ts: float, rng: np.random.Generator) -> Sequence:
    """Uniform random torques in [-u_max, u_max], a new value every ``Ts`` for ``seconds``."""
    return Sequence(rng.uniform(-u_max, u_max, round(seconds / Ts)))


class SimulatorTrials:
    """Trials on the nominal plant of ``stage`` (v2 or v3) for ``robot``, with the policy's hold ``hold_mode``
    (``ramp``: U is the mean applied torque of each period)."""

    def __init__(self, stage: str | Stage, robot: str, hold_mode: str = "zoh"):
        st = load_stage(stage) if isinstance(stage, str) else stage
        self.robot = robot
        self.params = st.robot_parameters(robot)
        self.design = st.controller_parameters(robot)
        self.hold_mode = hold_mode
        self.seconds = 0.0

    def run(self, fn: PolicyFn, seconds: float, x0: np.ndarray | None = None) -> Trial:
        active = 0 if self.params.actuation[0] == 1.0 else 1
        ctrl = PolicyController(fn, active=active, hold=HOLD, mode=self.hold_mode)
        config = SimConfig(t_final=seconds) if x0 is None else SimConfig(t_final=seconds,
                                                                          x0=tuple(float(v) for v in x0))
        traj = simulate(ctrl, self.params, config=config)
        self.seconds += seconds
        K = len(traj.U) // HOLD
        if self.hold_mode == "zoh":
            U = traj.U[: K * HOLD : HOLD, active].copy()
        else:
            U = traj.U[: K * HOLD, active].reshape(K, HOLD).mean(axis=1)
        return Trial(traj.X[: K * HOLD + 1 : HOLD].copy(), U, traj.T, traj.X)


def sensing(st: Stage) -> Disturbances:
    """The hw stage's velocity noise, delay and responsiveness, without pulses (a training run on the robot)."""
    cfg = st.hw
    mn, dl = cfg["measurement_noise"], cfg["delay"]
    return Disturbances(
        measurement_noise=MeasurementNoise(float(mn["sigma"]), mn["mode"]) if float(mn["sigma"]) > 0 else None,
        responsiveness=Responsiveness(float(cfg["responsiveness"]["k"])),
        delay=Delay(float(dl["seconds"]), dl["mode"]) if float(dl["seconds"]) > 0 else None,
    )


class RobotTrials:
    """Trials on a robot (:class:`simulator.robot.Robot`): the only source a learner has on a ``hw`` stage or a
    user's stage file. Every second runs on the robot's clock (``seconds`` is its counter, ``used_s``); a trial
    asked for longer than the budget has left is cut to what is left (whole control periods), and with nothing left
    :class:`~simulator.errors.RobotBudgetError` stops the run. The learner knows ``design`` (the robot's design
    model) and the torque limits; the trial's summary comes from the measured states.

    ``run(fn, seconds)``: ``fn(X [n, 4]) -> [n]`` the active joint's torque, or, for a callable with
    ``two_inputs = True``, ``fn(X) -> [n, 2]`` both joints' torques (a stabiliser driving the passive joint's motor
    too, within the robot's limit for it); ``fn`` may have ``reset()``, called before the trial."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.design = robot.design
        self.params = robot.design  # what the learner's summaries use: the design geometry (no true plant here)
        self.active = 0 if self.design.actuation[0] == 1.0 else 1
        self.trials: list[Trials] = []

    @property
    def seconds(self) -> float:
        return self.robot.used_s

    @property
    def remaining_s(self) -> float:
        return self.robot.remaining_s

    @property
    def torque_limit(self) -> tuple[float, float]:
        return self.robot.torque_limit

    def record(self) -> dict[str, Any]:
        """What the robot's clock counted: robot time [s], budget, its runs (trials of :attr:`Robot.log`)."""
        r = self.robot
        return {"stage": r.stage_name, "stage_sha256": r.stage_sha256, "robot_time_s": r.used_s,
                "budget_s": r.budget_s, "trials": r.n_trials, "runs": list(r.log)}

    def run(self, fn: PolicyFn, seconds: float, x0: np.ndarray | None = None) -> Trial:
        if x0 is not None:
            raise ValueError("a trial on the robot starts where the robot is (at rest), not at a chosen state")
        dt = self.robot.control_dt
        left = self.robot.remaining_s
        periods = round(seconds / dt)
        if math.isfinite(left):
            periods = min(periods, math.floor(left / dt + 1e-9))
        if periods < 1:
            raise RobotBudgetError(f"robot budget exhausted: {self.robot.used_s:g} s of {self.robot.budget_s:g} s used")
        if hasattr(fn, "reset"):
            fn.reset()
        active, two = self.active, bool(getattr(fn, "two_inputs", False))

        def policy(t: float, X: np.ndarray) -> np.ndarray:
            if two:
                return np.asarray(fn(X), dtype=float)
            U = np.zeros((len(X), 2))
            U[:, active] = np.asarray(fn(X), dtype=float)
            return U

        tr = self.robot.run(policy, periods * dt)
        self.trials.append(tr)
        X, U2 = tr.x[0], tr.u[0]
        return RobotTrial(X, U2[:, active].copy(), tr.t, X, U2, self.design, dt)


@dataclasses.dataclass
class RobotTrial(Trial):
    """A trial on the robot: ``U2`` [K, 2] both joints' commands; its transitions have the passive joint's command's
    effect taken out of the next states (the design model's accelerations with and without it over the period), so
    the model, whose input is the active joint's torque, learns the robot's own dynamics (friction, motor inertia)."""

    U2: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    design: ModelParameters | None = None
    Ts: float = 0.02

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        X, U, Xn = super().transitions()
        passive = 1 - (0 if self.design.actuation[0] == 1.0 else 1)
        up = self.U2[: len(U), passive]
        if not np.any(up):
            return X, U, Xn
        return X, U, Xn - passive_effect(self.design, X, self.U2[: len(U)], self.Ts)


def both_motors(design: ModelParameters) -> ModelParameters:
    """``design`` with both joints actuated (a torque limit is only the actuation's selector in the equations)."""
    return design.replace(tl1=design.tl1 or 1.0, tl2=design.tl2 or 1.0)


def passive_effect(design: ModelParameters, X: np.ndarray, U2: np.ndarray, Ts: float) -> np.ndarray:
    """The design model's change of the next state [n, 4] over ``Ts`` due to the passive joint's torque in ``U2``
    [n, 2] (the speed-integration step's form: velocities by Ts q'', positions by Ts^2 / 2 q'')."""
    c = plant.constants(both_motors(design))
    passive = 1 - (0 if design.actuation[0] == 1.0 else 1)
    U0 = U2.copy()
    U0[:, passive] = 0.0
    a = np.stack(plant.accelerations(X[:, 0], X[:, 1], X[:, 2], X[:, 3], U2[:, 0], U2[:, 1], c), 1)
    b = np.stack(plant.accelerations(X[:, 0], X[:, 1], X[:, 2], X[:, 3], U0[:, 0], U0[:, 1], c), 1)
    d = Ts * (a - b)
    return np.concatenate([0.5 * Ts * d, d], 1)


def real_cost(X: np.ndarray, lc: float, H: int) -> float:
    """The particles' saturated cost summed over the first H control-instant samples of a trial."""
    Xh = X[:H]
    d2 = (np.abs(Xh[:, 0]) - math.pi) ** 2 + Xh[:, 1] ** 2
    return float((1.0 - np.exp(-d2 / lc)).sum())


def trial_summary(trial: Trial, params: ModelParameters) -> dict[str, float]:
    """Max end-effector height [m] and the first time above 0.9 (l1 + l2) [s] (nan if never), of the trajectory
    the source gives (the true 500 Hz one in simulation; on a robot the measured states at the control instants,
    with the design model's geometry)."""
    h = plant.end_effector_height(trial.X500, params)
    up = np.flatnonzero(h > 0.9 * (params.l1 + params.l2))
    return {"max_height": float(h.max()), "t_up": float(trial.T500[up[0]]) if len(up) else float("nan")}
