"""The ceiling of a hw-kind stage: what controllers with full knowledge of the true plant achieve on its experiments.

    python benchmarks/bench_ceiling.py                          # stage hw, both robots -> benchmarks/results/ceiling.json
    python benchmarks/bench_ceiling.py --stage my_robot.yml --robots pendubot --max-iter 3000

Full knowledge: the controllers are designed on the stage's *true* plant (``Stage.robot_parameters``: the identified
model with its Coulomb friction, damping and motor inertia), not on the design model the stage gives its
controllers. Every run has the stage's pulses, noise and delay. Two parts:

1. **Holding the top** (the stabiliser alone, started at the goal, 10 s): LQR (``lqr.yml`` weights) designed on
   the design model, on the true plant without its Coulomb term, and on the true plant linearised at the goal
   (the Coulomb term arctan(100 q') linearises to the slope b + 100 cf), each with the active joint alone
   (passive limit 0) and with the passive joint's motor at the stage's limit (the LQR then has two inputs, the
   passive one clipped). Columns: the stage's pulses, the passive-joint pulses at half amplitude, no pulses.
   Counted: experiments whose end effector is above 0.9 (l1 + l2) at the end (the score's success) and
   experiments that never drop below it.
2. **Swing-up and stabilisation**: an iLQR swing-up optimised on the true plant (``controllers/ilqr/data/
   trajopt.yml``'s weights and limits), time-varying LQR along it on the true plant (``tvlqr.yml`` weights), then
   the true-plant LQR; the switch (candidates: the epsilon boxes of ``tvlqr.yml`` and ``mpc.yml``, or the LQR's
   cost-to-go (x - g)^T S (x - g) < 1) is **chosen on other draws of the experiments (seeds 1 and 2)** and scored
   on the stage's own (seed 0). With the active joint alone and with the passive joint at the stage's limit
   (two-input TVLQR and LQR). ``--cache DIR`` keeps the iLQR trajectories (npz, by stage hash and robot).

The passive limit "0" rows are the stage as it was before the passive joint's motor was given to the controllers
(docs/notebook/2026-05-01-hw-passive-motor.md). Wall time: dominated by the iLQR (minutes per robot, 10000
iterations at most).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.ilqr import trajopt
from controllers.lqr import LQRController
from controllers.registry import controller_config
from controllers.switching import SwitchingController, epsilon_box
from controllers.tvlqr import TVLQRController
from scoring.hw import experiment_disturbances, score_hw, simulate_hw
from simulator.disturbances import TorquePulses
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage_of_kind, stage_from_dict

ROBOTS = ("pendubot", "acrobot")
GOAL = (np.pi, 0.0, 0.0, 0.0)
#: switches to the LQR tried for part 2 (chosen on seeds 1, 2): epsilon boxes, or the LQR's cost-to-go below 1
SWITCHES = {"box of tvlqr.yml": {"pendubot": [0.05, 0.05, 0.1, 0.1], "acrobot": [0.1, 0.1, 0.5, 0.5]},
            "box of mpc.yml": {"pendubot": [0.2, 0.2, 1.0, 1.0], "acrobot": [0.14, 0.14, 0.5, 0.5]},
            "cost-to-go < 1": {"pendubot": 1.0, "acrobot": 1.0}}
CHOICE_SEEDS = (1, 2)


def with_passive_limit(stage: Stage, limit: float) -> Stage:
    """The stage with ``hw.controller_passive_limit`` = ``limit`` [Nm]."""
    raw = copy.deepcopy(stage.raw)
    raw["hw"]["controller_passive_limit"] = float(limit)
    raw["name"] = f"{stage.name}_passive{limit:g}"
    return stage_from_dict(raw, stage.source, label=raw["name"])


def controller_plant(params: ModelParameters, passive_limit: float) -> ModelParameters:
    """``params`` with the passive joint's torque limit: a two-input plant when the limit is positive."""
    key = "tl2" if params.actuation == (1.0, 0.0) else "tl1"
    return params.replace(**{key: float(passive_limit)})


def stabilisers(stage: Stage, robot: str, passive_limit: float) -> dict[str, LQRController]:
    """The LQRs of part 1 (module docstring) for one passive limit."""
    cfg = controller_config("lqr", robot)
    true = stage.robot_parameters(robot)
    plants = {"design model": stage.controller_parameters(robot),
              "true plant without Coulomb": true.replace(cf1=0.0, cf2=0.0),
              "true plant (slope b + 100 cf)": true}
    return {name: LQRController(controller_plant(p, passive_limit), cfg["Q"], cfg["R"]) for name, p in plants.items()}


def hold_the_top(stage: Stage, robot: str, ctrl, passive_scale: float, active_scale: float = 1.0,
                 seed: int = 0) -> tuple[int, int]:
    """(successes at the end, experiments never below the line) of ``ctrl`` started at the goal, the stage's pulses
    scaled by ``passive_scale`` on the passive joint and ``active_scale`` on the active one."""
    n = int(stage.hw["n_experiments"])
    dists, rngs = experiment_disturbances(stage, seed, n)
    true = stage.robot_parameters(robot)
    passive = 1 if true.actuation == (1.0, 0.0) else 0
    for i, d in enumerate(dists):
        prof = d.pulses.profile.copy()
        prof[passive] *= passive_scale
        prof[1 - passive] *= active_scale
        dists[i] = dataclasses.replace(d, pulses=TorquePulses(prof))
    top = max(true.tl1, true.tl2)
    plant = true.replace(tl1=true.tl1 or top, tl2=true.tl2 or top)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate_batch(ctrl, plant, dists, rngs, config=SimConfig(dt=stage.dt, t_final=stage.t_final, x0=GOAL))
    h = -true.l1 * np.cos(res.X[:, :, 0]) - true.l2 * np.cos(res.X[:, :, 0] + res.X[:, :, 1])
    up = h > 0.9 * (true.l1 + true.l2)
    return int(up[:, -2].sum()), int(up[:, 1:].all(axis=1).sum())


def swingup(stage: Stage, robot: str, max_iter: int | None, cache: Path | None = None) -> dict:
    """The iLQR swing-up on the true plant: T, X, U, active, status, iterations, cost, wall_s (read from ``cache``
    when it holds this stage's and robot's, written there otherwise)."""
    settings = trajopt.default_settings(robot)
    if max_iter is not None:
        settings["max_iter"] = int(max_iter)
    path = None if cache is None else cache / f"ilqr_{stage.sha256[:16]}_{robot}_{settings['max_iter']}.npz"
    if path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return {k: (z[k] if z[k].ndim else z[k].item()) for k in z.files}
    t0 = time.perf_counter()
    res = trajopt.optimize(stage.robot_parameters(robot), settings)
    out = {"T": res.T, "X": res.X, "U": res.U, "active": res.active, "status": res.status,
           "iterations": res.iterations, "cost": res.cost, "wall_s": round(time.perf_counter() - t0, 1)}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **out)
    return out


def full_knowledge(stage: Stage, robot: str, traj, passive_limit: float, switch: list[float] | float):
    """TVLQR along ``traj`` (T, X, U, active) then LQR, both on the true plant with the passive limit; switched
    in the epsilon box ``switch`` (a list) or below the cost-to-go ``switch`` (a number)."""
    true = controller_plant(stage.robot_parameters(robot), passive_limit)
    lqr_cfg, tv_cfg = controller_config("lqr", robot), controller_config("tvlqr", robot)
    lqr = LQRController(true, lqr_cfg["Q"], lqr_cfg["R"])
    U = np.zeros((len(traj["U"]), 2))
    U[:, int(traj["active"])] = traj["U"]
    Qf = lqr.S if tv_cfg["Qf"] == "lqr" else tv_cfg["Qf"]
    tv = TVLQRController(traj["T"][:-1], traj["X"][:-1], U, true, Q=tv_cfg["Q"], R=tv_cfg["R"], Qf=Qf)
    if isinstance(switch, list):
        return SwitchingController(tv, lqr, epsilon_box(GOAL, switch))
    level = float(switch)
    return SwitchingController(tv, lqr, lambda t, X: lqr.cost_to_go(X) < level)


def ceiling(stage: Stage, robot: str, max_iter: int | None, cache: Path | None = None, log=print) -> dict:
    """Parts 1 and 2 for one robot (module docstring)."""
    limits = sorted({0.0, float(stage.hw["controller_passive_limit"])})
    out: dict = {"robot": robot, "hold": {}, "swingup": {}}
    for pl in limits:
        for name, ctrl in stabilisers(stage, robot, pl).items():
            row = {"pulses": hold_the_top(stage, robot, ctrl, 1.0),
                   "passive pulses x0.5": hold_the_top(stage, robot, ctrl, 0.5),
                   "no pulses": hold_the_top(stage, robot, ctrl, 0.0, 0.0)}
            out["hold"][f"{name}, passive {pl:g} Nm"] = row
            log(f"{robot} hold the top, {name}, passive {pl:g} Nm: {row}")
    traj = swingup(stage, robot, max_iter, cache)
    out["ilqr"] = {k: traj[k] for k in ("status", "iterations", "cost", "wall_s")}
    log(f"{robot} iLQR on the true plant: {traj['status']} after {traj['iterations']} iterations, {traj['wall_s']} s")
    for pl in limits:
        st = with_passive_limit(stage, pl)
        choice = {}
        for name, switches in SWITCHES.items():
            ctrl = full_knowledge(stage, robot, traj, pl, switches[robot])
            runs = [score_hw(simulate_hw(ctrl, robot, st, seed=s)) for s in CHOICE_SEEDS]
            choice[name] = (sum(r["successes"] for r in runs), round(float(np.mean([r["mean"] for r in runs])), 3))
        best = max(choice, key=lambda k: choice[k])
        ctrl = full_knowledge(stage, robot, traj, pl, SWITCHES[best][robot])
        s = score_hw(simulate_hw(ctrl, robot, st, seed=0))
        out["swingup"][f"passive {pl:g} Nm"] = {"switch": best, "choice": choice, "successes": s["successes"],
                                                "mean": s["mean"], "best": s["best"],
                                                "scores": [round(e["score"], 3) for e in s["experiments"]]}
        log(f"{robot} iLQR + TVLQR + LQR (true plant), passive {pl:g} Nm, switch {best} (seeds 1-2: {choice}): "
            f"{s['successes']}/{s['n_experiments']}, mean {s['mean']:.3f}, best {s['best']:.3f}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", default="hw", help="a hw-kind stage: name or stage file")
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    ap.add_argument("--max-iter", type=int, default=None, help="iLQR iterations (default: trajopt.yml's)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "ceiling.json"))
    ap.add_argument("--cache", default=None, help="folder for the iLQR trajectories (read when present)")
    args = ap.parse_args(argv)
    stage = load_stage_of_kind(args.stage, "hw")
    cache = None if args.cache is None else Path(args.cache)
    t0 = time.perf_counter()
    results = {"stage": stage.name, "stage_sha256": stage.sha256,
               "robots": {r: ceiling(stage, r, args.max_iter, cache) for r in args.robots}}
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out} ({results['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
