"""The hardware-like stage (stages.md HW): n experiments of one controller on the identified plant, each with its
own torque pulses (acting on both joints), velocity noise and delay; the real-hardware RealAI score.

    from scoring.hw import evaluate_hw
    result = evaluate_hw("mcpilco", "pendubot", seed=0, out="results/hw")

* The plant is the stage's robot (model 1.0 with Ir, b, cf); the controllers are built on the design model
  (``Stage.controller_parameters``) with the robot's torque limits. With ``pulses.on_both_joints`` both joints are
  actuated in the plant (B = I) so the pulses on the passive joint act, while the controller's own passive-joint
  torque is clipped to ``controller_passive_limit`` (0).
* Experiment e draws its pulses from ``SeedSequence(seed, spawn_key=(e, 0))`` and its measurement noise from
  ``SeedSequence(seed, spawn_key=(e, 1))``; all experiments are one batch of
  :func:`simulator.simulate.simulate_batch`.
* Each experiment is scored like the v2 performance run (swing-up has to stay, benchmark.md C.7) with the
  stage's normalisations (real-hardware v2: 20, 60, 100, 4, 400; pi inside tanh); the summary is the success
  count, the best and the mean score over the experiments.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from scoring.performance import performance_criteria, realai_score
from scoring.v3 import build_controller
from simulator.controller import BatchController, has_batch
from simulator.disturbances import Delay, Disturbances, MeasurementNoise, Responsiveness, gaussian_pulses
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult, SimConfig, simulate_batch
from simulator.stage import Stage, load_stage_of_kind


class _PassiveLimitBatch(BatchController):
    """A batch controller whose passive-joint torque is clipped to +-limit."""

    def __init__(self, inner: Any, passive: int, limit: float):
        self.inner, self.passive, self.limit = inner, passive, float(limit)

    def reset_batch(self, n: int) -> None:
        self.inner.reset_batch(n)

    def pop_row_faults(self) -> dict[int, str]:
        """The runs that failed in a sandboxed controller's process (:mod:`controllers.sandbox`), else none."""
        rows = getattr(self.inner, "pop_row_faults", None)
        return rows() if callable(rows) else {}

    def get_control_batch(self, t: float, X: np.ndarray) -> np.ndarray:
        u = np.array(self.inner.get_control_batch(t, X), dtype=float)
        if u.ndim == 2 and u.shape[1] == 2:
            u[:, self.passive] = np.clip(u[:, self.passive], -self.limit, self.limit)
        return u


class _PassiveLimitPlain:
    """A plain controller whose passive-joint torque is clipped to +-limit (the simulator copies it per run)."""

    def __init__(self, inner: Any, passive: int, limit: float):
        self.inner, self.passive, self.limit = inner, passive, float(limit)

    def reset(self) -> None:
        reset = getattr(self.inner, "reset", None)
        if callable(reset):
            reset()

    def get_control(self, t: float, x: np.ndarray) -> np.ndarray:
        u = np.array(self.inner.get_control(t, x), dtype=float)
        if u.shape == (2,):
            u[self.passive] = min(max(u[self.passive], -self.limit), self.limit)
        return u


def limit_passive(controller: Any, robot_params: ModelParameters, limit: float) -> Any:
    """``controller`` with its passive-joint torque clipped to +-``limit``."""
    passive = 1 if robot_params.actuation == (1.0, 0.0) else 0
    cls = _PassiveLimitBatch if has_batch(controller) else _PassiveLimitPlain
    return cls(controller, passive, limit)


@dataclasses.dataclass
class HWRun:
    stage: Stage
    robot: str
    params: ModelParameters  # the robot (scoring model)
    seed: int
    result: BatchResult


def experiment_disturbances(stage: Stage, seed: int, n: int) -> tuple[list[Disturbances], list[np.random.Generator]]:
    """The disturbances and noise generators of experiments 0 ... n-1 (module docstring)."""
    cfg = stage.hw
    pc, mn, dl = cfg["pulses"], cfg["measurement_noise"], cfg["delay"]
    dists, rngs = [], []
    for e in range(n):
        prng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(e, 0)))
        pulses = gaussian_pulses(prng, t_max=stage.t_final, dt=stage.dt, n_per_joint=int(pc["n_per_joint"]),
                                 min_t_dist=float(pc["min_t_dist"]), sigma=tuple(pc["sigma"]),
                                 amplitude=tuple(pc["amplitude"]))
        dists.append(Disturbances(
            measurement_noise=MeasurementNoise(float(mn["sigma"]), mn["mode"]) if float(mn["sigma"]) > 0 else None,
            responsiveness=Responsiveness(float(cfg["responsiveness"]["k"])),
            delay=Delay(float(dl["seconds"]), dl["mode"]) if float(dl["seconds"]) > 0 else None,
            pulses=pulses,
        ))
        rngs.append(np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(e, 1))))
    return dists, rngs


def simulate_hw(controller: Any, robot: str, stage: Stage | str = "hw", seed: int = 0,
                n_experiments: int | None = None, params: ModelParameters | None = None,
                progress: Callable[[int], None] | None = None) -> HWRun:
    """Simulate the stage's experiments (default: ``hw.n_experiments``) as one batch."""
    st = load_stage_of_kind(stage, "hw")
    cfg = st.hw
    n = int(cfg["n_experiments"] if n_experiments is None else n_experiments)
    if n < 1:
        raise ValueError(f"n_experiments must be >= 1, got {n}")
    robot_params = params or st.robot_parameters(robot)
    ctrl = limit_passive(build_controller(controller, robot, st), robot_params, float(cfg["controller_passive_limit"]))
    plant_params = robot_params
    if cfg["pulses"]["on_both_joints"]:  # both motors act (B = I); the controller's passive torque stays limited
        top = max(robot_params.tl1, robot_params.tl2)
        plant_params = robot_params.replace(tl1=robot_params.tl1 or top, tl2=robot_params.tl2 or top)
    dists, rngs = experiment_disturbances(st, seed, n)
    with np.errstate(over="ignore", invalid="ignore"):
        result = simulate_batch(ctrl, plant_params, dists, rngs, config=SimConfig.from_stage(st), progress=progress)
    return HWRun(st, robot, robot_params, int(seed), result)


def score_hw(run: HWRun) -> dict[str, Any]:
    """Per-experiment criteria and scores; success count, best and mean score."""
    st = run.stage
    perf = st.performance
    rows = []
    for e in range(len(run.result)):
        T, X, U = run.result.trajectory(e).rows()
        with np.errstate(over="ignore", invalid="ignore"):
            crit = performance_criteria(T, X, U, run.params, perf, t_final=st.t_final)
            score = realai_score(crit, perf, str(perf.get("score_version", "v2")))
        failure = run.result.failure[e]
        if failure:
            crit["swingup_success"], score = 0, 0.0
        rows.append({"experiment": e, "success": int(crit["swingup_success"]), "score": float(score),
                     **{k: float(crit[k]) for k in ("swingup_time", "energy", "torque_cost", "torque_smoothness",
                                                    "velocity_cost")}, "failure": failure or ""})
    scores = np.array([r["score"] for r in rows])
    return {"stage": st.name, "stage_sha256": st.sha256, "robot": run.robot, "seed": run.seed,
            "n_experiments": len(rows), "successes": int(sum(r["success"] for r in rows)),
            "best": float(scores.max()), "mean": float(scores.mean()), "experiments": rows}


def evaluate_hw(controller: Any, robot: str, stage: Stage | str = "hw", seed: int = 0,
                n_experiments: int | None = None, params: ModelParameters | None = None,
                out: str | Path | None = None, plots: bool = True,
                progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Simulate and score the hardware-like stage; with ``out``, write ``hw_experiments.csv``, the best
    experiment's ``trajectory.csv`` and (``plots``) ``hw_scores.png``, ``timeseries.png``, ``swingup.gif``."""
    run = simulate_hw(controller, robot, stage, seed, n_experiments, params, progress)
    summary = score_hw(run)
    if out is not None:
        write_hw_outputs(run, summary, Path(out), plots=plots)
    return summary


def write_hw_outputs(run: HWRun, summary: dict[str, Any], out: Path, plots: bool = True) -> list[Path]:
    from simulator.trajectory import write_atomic

    out.mkdir(parents=True, exist_ok=True)
    keys = ("experiment", "success", "score", "swingup_time", "energy", "torque_cost", "torque_smoothness",
            "velocity_cost", "failure")
    lines = [",".join(keys)] + [",".join(repr(r[k]) if isinstance(r[k], float) else str(r[k]) for k in keys)
                                for r in summary["experiments"]]
    paths = [out / "hw_experiments.csv"]
    write_atomic(paths[0], "\n".join(lines) + "\n")
    best = int(np.argmax([r["score"] for r in summary["experiments"]]))
    traj = run.result.trajectory(best)
    traj.save_csv(out / "trajectory.csv")
    paths.append(out / "trajectory.csv")
    if plots:
        from scoring.animation import animate_swingup
        from scoring.plots import plot_experiment_scores, plot_timeseries

        hf = float(run.stage.performance.get("height_fraction", 0.9))
        paths.append(plot_experiment_scores(summary, out / "hw_scores.png"))
        paths.append(plot_timeseries(traj, run.params, out / "timeseries.png", height_fraction=hf))
        paths.append(animate_swingup(traj, run.params, out / "swingup.gif", height_fraction=hf))
    return paths
