"""MC-PILCO learning a robot through simulator.robot.Robot (issue 29): the training command on hw-kind stages, then
its deployment scored on the stage's 10 experiments (seed 0).

    python benchmarks/bench_learning.py --stages hw --robots pendubot                  # stage hw
    python benchmarks/bench_learning.py --stages validation --robots pendubot acrobot  # benchmarks/plants/validation
    python benchmarks/bench_learning.py --stages heldout                               # once per change of the recipe
    python benchmarks/bench_learning.py --stages benchmarks/plants/validation/val02.yml --seed 1

Per (stage, robot): ``python -m controllers.mcpilco.train --robot R --stage STAGE --out DIR --seed N`` (a subprocess,
the recipe's defaults: robot time <= 60 s) and ``mcpilco`` with ``deployment=DIR`` scored as ``scoring.run`` scores
it (``scoring.hw.evaluate_hw``). Rows: successes, mean and best score, the robot time the robot's clock counted, the
training's wall time, the machine. Written to ``--out`` (json, default benchmarks/results/learning_<stages>.json),
row by row, so that a cut-off run keeps what it has. The held-out family is scored as it comes out; no setting is
chosen on it (docs/learning.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.registry import make_controller
from scoring.hw import evaluate_hw
from simulator.stage import load_stage

FAMILIES = {"validation": ROOT / "benchmarks" / "plants" / "validation",
            "heldout": ROOT / "benchmarks" / "plants" / "heldout"}


def stages(names: list[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        if name in FAMILIES:
            out += [str(p) for p in sorted(FAMILIES[name].glob("*.yml"))]
        else:
            out.append(name)
    return out


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, {platform.python_version()}"


def one(stage: str, robot: str, seed: int, runs: Path, extra: list[str]) -> dict:
    st = load_stage(stage)
    out = runs / f"{st.name}_{robot}_seed{seed}"
    cmd = [sys.executable, "-m", "controllers.mcpilco.train", "--robot", robot, "--stage", stage, "--out", str(out),
           "--seed", str(seed), *extra]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    wall = time.perf_counter() - t0
    row = {"stage": st.name, "robot": robot, "seed": seed, "train_wall_s": round(wall, 1), "machine": machine(),
           "out": str(out)}
    if proc.returncode != 0:
        return {**row, "error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
    dep = json.loads((out / "deployment.json").read_text())
    ctrl = make_controller("mcpilco", robot, params=st.controller_parameters(robot),
                           overrides={"deployment": str(out)})
    s = evaluate_hw(ctrl, robot, st, seed=0)
    level = (dep.get("stabiliser") or {}).get("level")
    return {**row, "successes": s["successes"], "n": s["n_experiments"], "mean": round(s["mean"], 4),
            "best": round(s["best"], 4), "robot_time_s": dep["robot_time_s"], "switch_level": level,
            "chosen_trial": dep["chosen_trial"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stages", nargs="+", default=["hw"], help="stage names, files, or the families validation, heldout")
    p.add_argument("--robots", nargs="+", default=["pendubot", "acrobot"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=Path, default=ROOT / "runs" / "bench_learning", help="the training runs' folders")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--train-args", default="", help="extra arguments of the training command (quoted)")
    args = p.parse_args()
    out = args.out or ROOT / "benchmarks" / "results" / f"learning_{'_'.join(Path(s).stem for s in args.stages)}.json"
    rows: list[dict] = []
    for stage in stages(args.stages):
        for robot in args.robots:
            row = one(stage, robot, args.seed, args.runs, args.train_args.split())
            rows.append(row)
            print(json.dumps(row), flush=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
