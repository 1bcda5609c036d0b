"""``python -m simulator --robot pendubot [--params FILE.yml] [--out DIR]``: one nominal 10 s run of the stage-v2
plant under an open-loop excitation (or zero torque), written as ``trajectory.csv`` in the reference layout."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from simulator.controller import OpenLoopController, ZeroController
from simulator.errors import HarnessError
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m simulator", description=__doc__)
    ap.add_argument("--robot", default="pendubot")
    ap.add_argument("--stage", default="v2")
    ap.add_argument("--params", help="model_parameters.yml (reference flat keys) replacing the stage plant")
    ap.add_argument("--torque", choices=["sine", "zero"], default="sine",
                    help="sine: 1.5 sin(2 pi 0.7 t) Nm on the actuated joint; zero: no torque")
    ap.add_argument("--out", default="results/simulation")
    args = ap.parse_args(argv)
    try:
        stage = load_stage(args.stage)
        params = ModelParameters.load(args.params) if args.params else stage.robot_parameters(args.robot)
        act = np.array(params.actuation)
        if args.torque == "zero":
            controller = ZeroController()
        else:
            controller = OpenLoopController(lambda t: act * 1.5 * np.sin(2 * np.pi * 0.7 * t))
        traj = simulate(controller, params, config=SimConfig.from_stage(stage))
        out = Path(args.out)
        traj.save_csv(out / "trajectory.csv")
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    x = traj.X[-1]
    print(f"wrote {out / 'trajectory.csv'} ({len(traj.U)} steps); final state {np.round(x, 4).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
