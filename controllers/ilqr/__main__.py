"""Regenerate the stored iLQR swing-up trajectories (package data of ``controllers.ilqr``).

Usage::

    python -m controllers.ilqr --robot pendubot   # -> controllers/ilqr/data/pendubot_trajectory.{csv,json}
    python -m controllers.ilqr --robot acrobot [--seed 0] [--out FOLDER]

The plant is stage v2's robot (``load_stage('v2').robot_parameters(robot)``) with the active joint's torque
limit set to ``torque_limit`` of ``data/trajopt.yml`` (5 Nm) during the optimisation; weights, horizon (6000
knots of 1 ms), solver settings and the seed of the initial torques are in that file. The result is
deterministic for a given seed (single-threaded, no other randomness). Exits with status 1 if the final state
misses the goal box ``--check-eps`` (default the TVLQR switching box of baselines.md D.4 for the robot).
"""

from __future__ import annotations

import argparse
import sys

import numba
import numpy as np

from controllers.ilqr import trajopt
from controllers.ilqr.trajectory_data import save_trajectory, table
from simulator.errors import HarnessError
from simulator.stage import load_stage

#: goal boxes used to check the result: the TVLQR -> LQR switching boxes (baselines.md D.4)
CHECK_EPS = {"pendubot": [0.05, 0.05, 0.1, 0.1], "acrobot": [0.1, 0.1, 0.5, 0.5]}


def generate(robot: str, seed: int | None = None, out: str | None = None, command: str = "") -> dict:
    """Optimise and store ``robot``'s swing-up; returns the metadata written to the JSON."""
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    settings = trajopt.default_settings(robot)
    if seed is not None:
        settings["seed"] = int(seed)
    res = trajopt.optimize(params, settings)
    active = res.active
    opt_params = params.replace(**{f"tl{active + 1}": float(settings["torque_limit"])})
    meta = {
        "robot": robot,
        "stage": stage.name,
        "command": command or f"python -m controllers.ilqr --robot {robot}",
        "seed": int(settings["seed"]),
        "cost": res.cost,
        "iterations": res.iterations,
        "status": res.status,
        "wall_time_s": round(res.wall_time, 3),
        "n_knots": int(settings["N"]),
        "dt": float(settings["dt"]),
        "active_joint": active + 1,
        "torque_limit": float(settings["torque_limit"]),
        "max_abs_torque": float(np.abs(res.U).max()),
        "final_state": [float(v) for v in res.X[-1]],
        "settings": settings,
        "model_parameters": opt_params.to_dict(),
        "versions": {"numpy": np.__version__, "numba": numba.__version__},
    }
    rows = table(res.T, res.X, res.U, res.K, res.k, active)
    save_trajectory(robot, rows, meta, folder=out)
    return meta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m controllers.ilqr", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", required=True, choices=("pendubot", "acrobot"))
    parser.add_argument(
        "--seed", type=int, default=None, help="seed of the initial torques (default: trajopt.yml)"
    )
    parser.add_argument("--out", default=None, help="output folder (default: the package data folder)")
    args = parser.parse_args(argv)
    command = "python -m controllers.ilqr " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        meta = generate(args.robot, seed=args.seed, out=args.out, command=command)
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    goal = np.asarray(meta["settings"]["goal"], dtype=float)
    miss = np.abs(np.asarray(meta["final_state"]) - goal) - np.asarray(CHECK_EPS[args.robot])
    print(
        f"{args.robot}: cost {meta['cost']:.6g} after {meta['iterations']} iterations ({meta['status']}), "
        f"{meta['wall_time_s']:.1f} s, max |u| {meta['max_abs_torque']:.3f} Nm, final state "
        f"{np.round(meta['final_state'], 6).tolist()}"
    )
    if (miss >= 0.0).any():
        print(f"warning: final state outside the goal box {CHECK_EPS[args.robot]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
