"""Imported by the worker pool's fork server (``scoring.pool.context``): loads the compiled simulator kernels
once, for every kind of run of the robustness benchmark (plant changes with and without friction, noise, delay,
responsiveness, pulses), by simulating a few of those runs for a few steps. Workers forked from the server then
start with the kernels in memory instead of each loading them from numba's cache before its first chunk.
Nothing here enters a result."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any


def sample_runs(stage: Any, robot: str = "pendubot") -> list[Any]:
    """Runs of every sweep of stage ``stage`` (the friction runs of the model sweep included) from a copy of it with
    two levels per sweep, one repetition and one perturbation profile: the kinds of the benchmark's runs for a few
    percent of the cost of its whole run list (which the server would otherwise build once more than the workers)."""
    from scoring.robustness import run_definitions

    raw = copy.deepcopy(stage.raw)
    rob = raw["robustness"]
    rob["model"]["n_values"] = 2
    for key in ("measurement_noise", "torque_noise"):
        rob[key].update(n=2, repetitions=1)
    for key in ("responsiveness", "delay"):
        rob[key]["n"] = 2
    rob["perturbation"]["n_profiles"] = 1
    small = dataclasses.replace(stage, raw=raw)
    return run_definitions(small, stage.robot_parameters(robot), 0)


def warm_kernels() -> None:
    from scoring.robustness import noise_rngs
    from simulator.controller import ZeroController
    from simulator.simulate import SimConfig, simulate_batch
    from simulator.stage import load_stage

    stage = load_stage("v2")
    pick = sample_runs(stage)
    short = dataclasses.replace(stage, t_final=stage.t0 + 5 * stage.dt)
    simulate_batch(ZeroController(), [r.params for r in pick], [r.disturbances for r in pick], noise_rngs(pick, 0),
                   config=SimConfig.from_stage(short))


try:
    warm_kernels()
except Exception:  # noqa: BLE001, S110 - a warm-up only; a worker loads whatever it needs itself
    pass
