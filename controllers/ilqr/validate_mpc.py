"""Validation of the iLQR MPC's iteration cap on runs the scored benchmark does not contain.

    python -m controllers.ilqr.validate_mpc --robot acrobot --max-iter 2 3 5 10 [--seed 1]

For each candidate ``max_iter`` (and ``max_iter_final``, the cap in the final phase after the reference trajectory)
the registry's "iLQR MPC + LQR" (``mpc.yml``, only these replaced) is run on
a validation set disjoint from the stage-v2 benchmark:

* model sweeps at the midpoints between neighbouring grid values (levels 4|5 and 15|16 of each of the ten
  parameters: 20 plants the benchmark never uses);
* measurement and torque noise at the grid's sigma levels 4, 8, 12, 16 with the noise streams of ``--seed``
  (default 1; the scored benchmark uses seed 0);
* responsiveness at three midpoints between grid values; three perturbation profiles drawn from ``--seed``;
* two nominal swing-ups from a slightly displaced start (q1 = +-0.02 rad), scored with the RealAI v2 score
  (the proxy of the performance score; the scored performance run starts at rest).

Prints per candidate: robustness successes out of the validation runs, the mean RealAI score of the displaced
swing-ups, the MPC iterations per call and the wall time (one core, all runs in one batch).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import numpy as np

from controllers.ilqr import mpc
from controllers.registry import controller_config
from scoring.performance import score_trajectory
from scoring.robustness import (
    CRITERIA,
    RunDef,
    changed_plant,
    final_state_success,
    model_sweep_values,
    np_rng,
)
from simulator.disturbances import (
    Disturbances,
    MeasurementNoise,
    Responsiveness,
    TorqueNoise,
    gaussian_pulses,
)
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage


def validation_runs(stage: Stage, robot: str, seed: int) -> list[RunDef]:
    """The validation set of the module docstring (spawn keys offset by 100 so no stream is the benchmark's)."""
    nominal = stage.robot_parameters(robot)
    cfg = stage.robustness
    runs: list[RunDef] = []

    def add(ci: int, parameter: str, value: float, params, d: Disturbances) -> None:
        runs.append(RunDef(len(runs), CRITERIA[ci], parameter, float(value), 0, (ci, 100 + len(runs), 0), params, d))

    n_model = int(cfg["model"]["n_values"])
    for spec in cfg["model"]["parameters"]:
        grid = model_sweep_values(nominal, spec, n_model)
        for k in (4, 15):
            value = 0.5 * (grid[k] + grid[k + 1])
            add(0, spec["name"], value, changed_plant(nominal, spec["name"], value), Disturbances())
    for ci, key in ((1, "measurement_noise"), (2, "torque_noise")):
        c = cfg[key]
        sigmas = np.linspace(c["lo"], c["hi"], c["n"])
        for k in (4, 8, 12, 16):
            d = (Disturbances(measurement_noise=MeasurementNoise(float(sigmas[k]), c["mode"])) if ci == 1
                 else Disturbances(torque_noise=TorqueNoise(float(sigmas[k]))))
            add(ci, "sigma", sigmas[k], nominal, d)
    rs = cfg["responsiveness"]
    ks = np.linspace(rs["lo"], rs["hi"], rs["n"])
    for k in (2, 9, 17):
        value = 0.5 * (ks[k] + ks[k + 1])
        add(3, "k", value, nominal, Disturbances(responsiveness=Responsiveness(float(value))))
    pt = cfg["perturbation"]
    for level in range(3):
        pulses = gaussian_pulses(np_rng(seed, (5, 100 + level, 0)), t_max=stage.t_final, dt=stage.dt,
                                 n_per_joint=int(pt["n_per_joint"]), min_t_dist=float(pt["min_t_dist"]),
                                 sigma=tuple(pt["sigma"]), amplitude=tuple(pt["amplitude"]))
        add(5, "profile", level, nominal, Disturbances(pulses=pulses))
    return runs


def evaluate(robot: str, max_iter: int, seed: int, stage: Stage, max_iter_final: int | None = None) -> dict:
    params = stage.robot_parameters(robot)
    cfg = dict(controller_config("ilqr_mpc", robot), max_iter=max_iter, max_iter_final=max_iter_final)
    runs = validation_runs(stage, robot, seed)
    rngs = [np_rng(seed, r.spawn_key) if r.criterion in ("measurement_noise", "u_noise") else None for r in runs]
    ctrl = mpc.build(robot, params, cfg)
    sim = SimConfig.from_stage(stage)
    t0 = time.perf_counter()
    res = simulate_batch(ctrl, [r.params for r in runs], [r.disturbances for r in runs], rngs, config=sim)
    wall = time.perf_counter() - t0
    ok = final_state_success(res.X[:, -1], stage.goal, stage.robustness["success_epsilon"])
    iters, calls = int(ctrl.first.iterations.sum()), int(ctrl.first.counters.sum())
    perf = []
    for q1 in (0.02, -0.02):
        x0 = (q1, 0.0, 0.0, 0.0)
        traj = simulate_batch(mpc.build(robot, params, cfg), params, config=dataclasses.replace(sim, x0=x0)).trajectory(0)
        perf.append(score_trajectory(traj, params, stage=stage.name)["realai_score"])
    by = {c: int(sum(ok[i] for i, r in enumerate(runs) if r.criterion == c)) for c in dict.fromkeys(r.criterion for r in runs)}
    return {"max_iter": max_iter, "successes": int(ok.sum()), "runs": len(runs), "by_criterion": by,
            "realai": float(np.mean(perf)), "iters_per_call": iters / max(calls, 1), "wall_s": wall}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", required=True, choices=["pendubot", "acrobot"])
    ap.add_argument("--max-iter", type=int, nargs="+", default=[2, 3, 5, 10])
    ap.add_argument("--max-iter-final", type=int, nargs="+", default=[0],
                    help="iteration caps of the final phase (0: the same as max_iter); every pair is evaluated")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    stage = load_stage("v2")
    for m, mf in itertools.product(args.max_iter, args.max_iter_final):
        r = evaluate(args.robot, m, args.seed, stage, mf or None)
        print(f"{args.robot} max_iter {m:3d} final {mf or m:3d}: validation successes {r['successes']}/{r['runs']} {r['by_criterion']}, "
              f"displaced swing-up RealAI {r['realai']:.4f}, {r['iters_per_call']:.2f} iterations per call, "
              f"{r['wall_s']:.1f} s", flush=True)


if __name__ == "__main__":
    main()
