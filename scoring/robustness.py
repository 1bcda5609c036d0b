"""The robustness benchmark (benchmark.md C.2-C.5): six sweeps, 722 runs for stage v2, final-state success.

Every run has its own random stream, ``SeedSequence(seed, spawn_key=(criterion, level, repetition))``, so any run can
be redone alone and the result does not depend on batching, chunking or the number of processes (decision H).
Runs are executed in chunks through :func:`simulator.simulate.simulate_batch`; finished chunks are checkpointed so an
interrupted benchmark resumes where it stopped (see :mod:`scoring.runner`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from simulator.disturbances import (
    Delay,
    Disturbances,
    MeasurementNoise,
    Responsiveness,
    TorqueNoise,
    gaussian_pulses,
)
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult
from simulator.stage import Stage

CRITERIA = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation")
RUN_COLUMNS = ("run", "criterion", "parameter", "value", "repetition", "seed", "success", "q1", "q2", "dq1", "dq2",
               "cost", "failure")


@dataclasses.dataclass(frozen=True)
class RunDef:
    """One robustness run: what is varied, the run's plant and disturbances, and its seed key."""

    index: int
    criterion: str
    parameter: str
    value: float
    repetition: int
    spawn_key: tuple[int, int, int]
    params: ModelParameters
    disturbances: Disturbances

    def seed_label(self, seed: int) -> str:
        return f"{seed}/" + "/".join(str(k) for k in self.spawn_key)


def par_list(nominal: float, lo: float, hi: float, n: int) -> np.ndarray:
    """The reference's ``get_par_list``: relative values around a non-zero nominal (n made odd), else zeros."""
    if nominal != 0.0:
        if n % 2 == 0:
            n += 1
        return np.linspace(lo, hi, n) * nominal
    return np.linspace(0.0, hi, n) * nominal


def model_sweep_values(nominal: ModelParameters, spec: dict[str, Any], n: int) -> np.ndarray:
    name = spec["name"]
    if spec["kind"] == "linspace":
        return np.linspace(float(spec["lo"]), float(spec["hi"]), n)
    base = {"m1r1": nominal.m1 * nominal.r1, "m2r2": nominal.m2 * nominal.r2}.get(name)
    base = getattr(nominal, name) if base is None else base
    return par_list(base, float(spec["lo"]), float(spec["hi"]), n)


def nominal_value(nominal: ModelParameters, name: str) -> float:
    """The nominal value of a swept model parameter (products for m1r1 / m2r2)."""
    return {"m1r1": nominal.m1 * nominal.r1, "m2r2": nominal.m2 * nominal.r2}.get(name, getattr(nominal, name, 0.0))


def changed_plant(nominal: ModelParameters, name: str, value: float) -> ModelParameters:
    """The plant of one model-sweep run: m1r1 / m2r2 keep the mass and set r = value / m."""
    if name == "m1r1":
        return nominal.replace(r1=value / nominal.m1)
    if name == "m2r2":
        return nominal.replace(r2=value / nominal.m2)
    return nominal.replace(**{name: float(value)})


def run_definitions(stage: Stage, nominal: ModelParameters, seed: int) -> list[RunDef]:
    """All robustness runs of the stage in a fixed order (model, meas. noise, torque noise, resp., delay, pert.)."""
    cfg = stage.robustness
    runs: list[RunDef] = []

    def add(ci: int, level: int, rep: int, parameter: str, value: float, params: ModelParameters, d: Disturbances):
        runs.append(RunDef(len(runs), CRITERIA[ci], parameter, float(value), rep, (ci, level, rep), params, d))

    n_model = int(cfg["model"]["n_values"])
    level = 0
    for spec in cfg["model"]["parameters"]:
        for value in model_sweep_values(nominal, spec, n_model):
            add(0, level, 0, spec["name"], value, changed_plant(nominal, spec["name"], value), Disturbances())
            level += 1
    mn = cfg["measurement_noise"]
    for level, sigma in enumerate(np.linspace(mn["lo"], mn["hi"], mn["n"])):
        for rep in range(int(mn["repetitions"])):
            add(1, level, rep, "sigma", sigma, nominal, Disturbances(measurement_noise=MeasurementNoise(float(sigma), mn["mode"])))
    un = cfg["torque_noise"]
    for level, sigma in enumerate(np.linspace(un["lo"], un["hi"], un["n"])):
        for rep in range(int(un["repetitions"])):
            add(2, level, rep, "sigma", sigma, nominal, Disturbances(torque_noise=TorqueNoise(float(sigma))))
    rs = cfg["responsiveness"]
    for level, k in enumerate(np.linspace(rs["lo"], rs["hi"], rs["n"])):
        add(3, level, 0, "k", k, nominal, Disturbances(responsiveness=Responsiveness(float(k))))
    dl = cfg["delay"]
    for level, delay in enumerate(np.linspace(dl["lo"], dl["hi"], dl["n"])):
        add(4, level, 0, "delay", delay, nominal, Disturbances(delay=Delay(float(delay), dl["mode"])))
    pt = cfg["perturbation"]
    for level in range(int(pt["n_profiles"])):
        rng = np_rng(seed, (5, level, 0))
        pulses = gaussian_pulses(rng, t_max=stage.t_final, dt=stage.dt, n_per_joint=int(pt["n_per_joint"]),
                                 min_t_dist=float(pt["min_t_dist"]), sigma=tuple(pt["sigma"]),
                                 amplitude=tuple(pt["amplitude"]))
        add(5, level, 0, "profile", level, nominal, Disturbances(pulses=pulses))
    return runs


def np_rng(seed: int, spawn_key: tuple[int, ...]) -> np.random.Generator:
    """The run's own generator: independent of every other run and of execution order."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=spawn_key))


#: the sweeps whose runs draw nothing from the seed (their run definitions and rows are the same for every seed)
DETERMINISTIC = ("model", "u_responsiveness", "delay")
#: the seed label of a deterministic run shared by all seeds of a multi-seed benchmark
SHARED = "shared"


def noise_rngs(runs: Sequence[RunDef], seed: int | Sequence[int]) -> list[np.random.Generator | None]:
    """Generators for the runs that draw noise (measurement and torque noise); None for the others. ``seed``: one
    root seed, or one per run."""
    seeds = [seed] * len(runs) if isinstance(seed, (int, np.integer)) else list(seed)
    return [np_rng(s, r.spawn_key) if r.criterion in ("measurement_noise", "u_noise") else None
            for s, r in zip(seeds, runs)]


def wrap_top(X: np.ndarray) -> np.ndarray:
    """q1 mod 2pi in [0, 2pi), q2 wrapped to [-pi, pi), velocities unchanged."""
    Y = np.array(X, dtype=float, copy=True)
    Y[..., 0] = np.mod(Y[..., 0], 2.0 * np.pi)
    Y[..., 1] = np.mod(Y[..., 1] + np.pi, 2.0 * np.pi) - np.pi
    return Y


def final_state_success(X_final: np.ndarray, goal: Sequence[float], eps: Sequence[float]) -> np.ndarray:
    """C.3: success iff every |wrap_top(x_N) - goal| < eps (strict); X_final [n, 4] -> bool [n]."""
    Y = wrap_top(X_final)
    return np.all(np.abs(Y - np.asarray(goal)) < np.asarray(eps), axis=-1)


def free_cost(X: np.ndarray, U: np.ndarray, goal: Sequence[float], cost_cfg: dict[str, Any]) -> np.ndarray:
    """C.2 free cost per run: mean stage cost over the first N states, mean torque cost, final cost (no wrapping).
    X [n, N+1, 4], U [n, N, 2] -> [n]."""
    Q, R, Qf = (np.asarray(cost_cfg[k], dtype=float) for k in ("Q", "R", "Qf"))
    N = X.shape[1] - 1
    E = X - np.asarray(goal)
    stage_cost = np.sum(E[:, :N] ** 2 * Q, axis=(1, 2)) / N
    torque_cost = np.sum(U**2 * R, axis=(1, 2)) / N
    final = np.sum(E[:, N] ** 2 * Qf, axis=1)
    return stage_cost + torque_cost + final


def summarise_batch(result: BatchResult, runs: Sequence[RunDef], stage: Stage, seed: int,
                    labels: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Per-run result rows (the robustness_runs.csv layout) of a simulated chunk; ``labels``: the seed column of
    each run (default ``run.seed_label(seed)``)."""
    cfg = stage.robustness
    X_final = result.X[:, -1]
    ok = final_state_success(X_final, stage.goal, cfg["success_epsilon"])
    with np.errstate(all="ignore"):
        cost = free_cost(result.X, result.U, stage.goal, cfg["cost"])
    rows = []
    for i, r in enumerate(runs):
        failure = result.failure[i] or ""
        rows.append({
            "run": r.index, "criterion": r.criterion, "parameter": r.parameter, "value": r.value,
            "repetition": r.repetition, "seed": r.seed_label(seed) if labels is None else labels[i],
            "success": bool(ok[i]) and not failure,
            "q1": float(X_final[i, 0]), "q2": float(X_final[i, 1]), "dq1": float(X_final[i, 2]),
            "dq2": float(X_final[i, 3]), "cost": float(cost[i]), "failure": failure,
        })
    return rows


def sub_scores(rows: Sequence[dict[str, Any]], stage: Stage) -> dict[str, float]:
    """C.5: model = successes/210; noise criteria = fraction of levels whose success rate is > 0.5 (strict);
    responsiveness, delay, perturbation = success fractions; overall = mean of the six."""
    return scores_of_rows(rows, float(stage.robustness.get("noise_success_fraction", 0.5)))


def scores_of_rows(rows: Sequence[dict[str, Any]], frac: float) -> dict[str, float]:
    """:func:`sub_scores` with the noise criteria's level threshold ``frac`` (the stage's
    ``noise_success_fraction``)."""
    by: dict[str, list[dict[str, Any]]] = {c: [] for c in CRITERIA}
    for row in rows:
        by[row["criterion"]].append(row)
    scores: dict[str, float] = {}
    for c in CRITERIA:
        group = by[c]
        if not group:
            scores[c] = 0.0
        elif c in ("measurement_noise", "u_noise"):
            levels: dict[float, list[bool]] = {}
            for row in group:
                levels.setdefault(row["value"], []).append(bool(row["success"]))
            scores[c] = float(np.mean([np.mean(v) > frac for v in levels.values()]))
        else:
            scores[c] = float(np.mean([bool(row["success"]) for row in group]))
    scores["overall"] = float(np.mean([scores[c] for c in CRITERIA]))
    return scores
