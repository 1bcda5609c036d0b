"""Benchmark: 722 stage-v2 runs of 10 s (5000 RK4 steps each) under a linear state feedback, as one batch.

    python benchmarks/bench_simulator.py [--runs 722] [--repeat 3]

Target (issue 2): <= 10 s wall on 2 cores. For scale, the reference simulator takes about 1.3 s per run
(about 16 minutes for the 722). Prints the best wall time of --repeat runs and the time per run-step.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from controllers.base import LinearFeedback
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=722)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    K = np.zeros((2, 4))
    K[0] = [-74.06, -71.59, -17.24, -12.79]
    controller = LinearFeedback(K, np.array(stage.goal))
    config = SimConfig.from_stage(stage)
    best = np.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        result = simulate_batch(controller, params, n=args.runs, config=config)
        best = min(best, time.perf_counter() - t0)
    steps = result.U.shape[1]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    print(f"{args.runs} runs x {steps} steps in one batch: best of {args.repeat} = {best:.2f} s wall "
          f"({best / (args.runs * steps) * 1e9:.0f} ns per run-step; reference ~1.3 s per run -> "
          f"{1.3 * args.runs / best:.0f}x faster)")


if __name__ == "__main__":
    main()
