"""Imported by the worker pool's fork server (``scoring.workers.context``): loads the compiled simulator kernels
once, for every kind of run of the robustness benchmark (plant changes with and without friction, noise, delay,
responsiveness, pulses), by simulating a few of those runs for a few steps. Workers forked from the server then
start with the kernels in memory instead of each loading them from numba's cache before its first chunk.
Nothing here enters a result."""

from __future__ import annotations

import dataclasses


def warm_kernels() -> None:
    from scoring.robustness import noise_rngs, run_definitions
    from simulator.controller import ZeroController
    from simulator.simulate import SimConfig, simulate_batch
    from simulator.stage import load_stage

    stage = load_stage("v2")
    runs = run_definitions(stage, stage.robot_parameters("pendubot"), 0)
    pick = [runs[i] for i in range(0, len(runs), 30)]  # every sweep, friction runs included
    short = dataclasses.replace(stage, t_final=stage.t0 + 5 * stage.dt)
    simulate_batch(ZeroController(), [r.params for r in pick], [r.disturbances for r in pick], noise_rngs(pick, 0),
                   config=SimConfig.from_stage(short))


try:
    warm_kernels()
except Exception:  # noqa: BLE001, S110 - a warm-up only; a worker loads whatever it needs itself
    pass
