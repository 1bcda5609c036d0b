"""Benchmark: the simulator's two engines side by side (compiled ``numba`` and the plant's ``numpy`` formulas).

    python benchmarks/bench_simulator.py [--runs 722] [--repeat 3]

1. 722 stage-v2 runs of 10 s (5000 RK4 steps each) under a linear state feedback, as one batch (target, issue 2:
   <= 10 s wall on 2 cores; the reference simulator takes about 1.3 s per run, about 16 minutes for the 722);
2. one chunk of the robustness benchmark (the last one: 92 responsiveness, delay and pulse runs) with the registered
   ``mcpilco`` controller, as ``scoring.runner`` simulates it;

each with both engines in the same process (best of --repeat), and whether their records agree bit for bit.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from controllers.base import LinearFeedback
from controllers.registry import make_controller
from scoring.robustness import noise_rngs, run_definitions
from scoring.runner import chunks
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


def best_of(repeat: int, fn):
    best, result = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def same_bits(a, b) -> bool:
    return all(getattr(a, f).tobytes() == getattr(b, f).tobytes() for f in ("X", "U", "X_meas", "U_con"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=722)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    config = SimConfig.from_stage(stage)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average {load:.2f}, "
          f"numpy {np.__version__}")
    K = np.zeros((2, 4))
    K[0] = [-74.06, -71.59, -17.24, -12.79]
    feedback = LinearFeedback(K, np.array(stage.goal))
    simulate_batch(feedback, params, n=2, config=config)  # compiled kernels loaded
    res = {}
    for engine in ("numpy", "numba"):
        wall, res[engine] = best_of(args.repeat, lambda e=engine: simulate_batch(feedback, params, n=args.runs,
                                                                                  config=config, engine=e))
        steps = res[engine].U.shape[1]
        print(f"{args.runs} runs x {steps} steps, linear feedback, one batch, engine {engine}: best of {args.repeat} = "
              f"{wall:.2f} s wall ({wall / (args.runs * steps) * 1e9:.0f} ns per run-step; reference ~1.3 s per run "
              f"-> {1.3 * args.runs / wall:.0f}x)")
    print(f"  engines bit-identical: {same_bits(res['numpy'], res['numba'])}")

    runs = run_definitions(stage, params, 0)
    part = [runs[i] for i in chunks(runs)[-1]]
    ctrl = make_controller("mcpilco", "pendubot")
    for engine in ("numpy", "numba"):
        wall, res[engine] = best_of(args.repeat, lambda e=engine: simulate_batch(
            ctrl, [r.params for r in part], [r.disturbances for r in part], noise_rngs(part, 0), config=config,
            engine=e))
        print(f"robustness chunk of {len(part)} runs, mcpilco, engine {engine}: best of {args.repeat} = {wall:.2f} s "
              f"({wall / (len(part) * steps) * 1e9:.0f} ns per run-step)")
    print(f"  engines bit-identical: {same_bits(res['numpy'], res['numba'])}")


if __name__ == "__main__":
    main()
