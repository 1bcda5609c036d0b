"""Where MC-PILCO's data come from: the trials on the plant the learner may touch, and the time spent on it.

A data source runs a policy (states [n, 4] -> the actuated joint's torques [n], held for 20 ms) for some seconds and
returns a :class:`Trial`: the states the learner has at the 50 Hz control instants, the torques applied over each
control period, and the transitions (x_k, u_k, x_{k+1}) the model learns from. Its ``seconds`` count every second
run on the plant (the interaction, the robot time of a real robot). The learner knows of the plant only its
``design`` model (the prior mean) and the ``robot`` name; the true trajectory a trial also carries (``T500``,
``X500``) is for the log's summary (:func:`trial_summary`).

* :class:`SimulatorTrials`: a stage's nominal plant (v2, v3), sampled exactly at the control instants;
* :class:`HardwareTrials`: the hw stage's robot (its identified model with friction and motor inertia) with the
  stage's sensing (velocity noise, delay, responsiveness; no pulses, those belong to its experiments): the data are
  the measured states at the control instants. Trial k's noise: ``SeedSequence([TRAIN_ENTROPY, seed],
  spawn_key=(k,))``.

A source for a real robot (a black box with a clock) is a third class with the same ``run`` and ``seconds``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from controllers.mcpilco.deployment.hold import PolicyController
from simulator import plant
from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate, simulate_batch
from simulator.stage import Stage, load_stage

HOLD = 10  # simulator steps per control period
TRAIN_ENTROPY = 12_005_012  # noise streams of the training trials on the hw plant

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


class HardwareTrials:
    """Trials on the hw stage's robot with its sensing (module docstring); the k-th ``run`` (k = 0, 1, ...) draws
    its noise from ``SeedSequence([TRAIN_ENTROPY, seed], spawn_key=(k,))``."""

    def __init__(self, stage: Stage, robot: str, seed: int):
        self.stage, self.robot, self.seed = stage, robot, int(seed)
        self.params = stage.robot_parameters(robot)
        self.design = stage.controller_parameters(robot)
        self.seconds = 0.0
        self.k = 0

    def run(self, fn: PolicyFn, seconds: float, x0: np.ndarray | None = None) -> Trial:
        if x0 is not None:
            raise ValueError("a trial on the hw robot starts where the robot is (at rest), not at a chosen state")
        rng = np.random.default_rng(np.random.SeedSequence([TRAIN_ENTROPY, self.seed], spawn_key=(self.k,)))
        self.k += 1
        active = 0 if self.params.actuation[0] == 1.0 else 1
        ctrl = PolicyController(fn, active=active, hold=HOLD)
        res = simulate_batch(ctrl, self.params, [sensing(self.stage)], [rng],
                             config=SimConfig(dt=self.stage.dt, t_final=seconds))
        if res.failure[0] is not None:
            raise RuntimeError(f"hw trial failed: {res.failure[0]}")
        self.seconds += seconds
        K = len(res.U[0]) // HOLD
        return Trial(res.X_meas[0][: K * HOLD : HOLD].copy(), res.U[0][: K * HOLD : HOLD, active].copy(), res.T,
                     res.X[0])


def real_cost(X: np.ndarray, lc: float, H: int) -> float:
    """The particles' saturated cost summed over the first H control-instant samples of a trial."""
    Xh = X[:H]
    d2 = (np.abs(Xh[:, 0]) - math.pi) ** 2 + Xh[:, 1] ** 2
    return float((1.0 - np.exp(-d2 / lc)).sum())


def trial_summary(trial: Trial, params: ModelParameters) -> dict[str, float]:
    """Max end-effector height [m] and the first time above 0.9 (l1 + l2) [s] (nan if never), of the true
    trajectory."""
    h = plant.end_effector_height(trial.X500, params)
    up = np.flatnonzero(h > 0.9 * (params.l1 + params.l2))
    return {"max_height": float(h.max()), "t_up": float(trial.T500[up[0]]) if len(up) else float("nan")}
