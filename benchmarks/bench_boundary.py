"""The cost of the trust boundary (docs/trust.md), measured side by side (docs/speed.md):

1. the full stage-v2 benchmarks of two registered controllers (and, ``--plain-before``, of the plain controller file) (``mcpilco``, ``tvlqr``; ``--jobs 2``; they run in
   the harness's workers, not behind the boundary) on this tree against a checkout of the version before it
   (``--base``: e.g. ``git worktree add /tmp/base <commit>``, with ``simulator/_aot`` copied in so both use the
   same compiled kernels), alternated, best of ``--repeat``; target: within 10 %;
2. a plain (unbatched) controller file behind the boundary (``benchmarks/plain_controller.py:plain_mcpilco``):
   its full run against its ideal, its own call time (timed just before, as in ``bench_scoring.py``) x 3.61 M
   calls / 2 cores + its nominal run; target <= 1.3.

    python benchmarks/bench_boundary.py --base /tmp/base --repeat 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_scoring import machine, plain_ratios
from benchmarks.plain_controller import plain_mcpilco
from scoring.robustness import noise_rngs, run_definitions
from simulator.stage import load_stage

PLAIN = f"{ROOT / 'benchmarks' / 'plain_controller.py'}:plain_mcpilco"


def cli(tree: Path, args: list[str]) -> float:
    """Wall time [s] of one ``python -m scoring.run`` of the project in ``tree`` into a fresh folder."""
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "scoring.run", *args, "--out", out, "--quiet"], cwd=tree,
                              env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: scoring.run {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return wall


def side_by_side(base: Path, robot: str, repeat: int, names: tuple[str, ...]) -> None:
    """Full benchmarks of ``names`` on this tree and on ``base``, alternated (the same load for both)."""
    for name in names:
        args = ["--controller", name, "--robot", robot, "--jobs", "2"]
        now, before = [], []
        for _ in range(repeat):
            before.append(cli(base, args))
            now.append(cli(ROOT, args))
        print(f"full scoring.run {name} ({robot}, --jobs 2): this tree {min(now):.2f} s (all: "
              f"{', '.join(f'{t:.2f}' for t in now)}), before {min(before):.2f} s (all: "
              f"{', '.join(f'{t:.2f}' for t in before)}) -> ratio of the best {min(now) / min(before):.3f} "
              "(target <= 1.10)", flush=True)


def plain(robot: str, repeat: int) -> None:
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = run_definitions(stage, params, 0)
    rngs = noise_rngs(runs, 0)
    controller = plain_mcpilco(robot)
    sample = [int(i) for i in np.linspace(0, len(runs) - 1, 4).round()]
    base = ["--controller", PLAIN, "--robot", robot]
    perf = min(cli(ROOT, base + ["--criteria", "performance"]) for _ in range(repeat))
    plain_ratios(controller, runs, rngs, stage, sample[:3], lambda: cli(ROOT, base + ["--jobs", "2"]), perf, repeat,
                 "plain controller file behind the boundary")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", type=Path, help="a checkout of the version before the boundary (part 1)")
    ap.add_argument("--robot", default="pendubot")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-plain", action="store_true", help="skip part 2")
    ap.add_argument("--plain-before", action="store_true",
                    help="with --base: also the plain controller file's full run before and after, side by side")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    if args.base is not None:
        side_by_side(args.base.resolve(), args.robot, args.repeat, ("mcpilco", "tvlqr"))
        if args.plain_before:  # the plain file controller before the boundary (in the harness's worker) and now
            side_by_side(args.base.resolve(), args.robot, args.repeat, (PLAIN,))
    if not args.no_plain:
        plain(args.robot, args.repeat)
    print(f"machine at the end: {machine()}")


if __name__ == "__main__":
    main()
