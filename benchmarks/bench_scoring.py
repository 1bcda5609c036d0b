"""Benchmark: the full ``scoring.run`` (performance + 722 robustness runs + plots) of a batched controller as costly
per step as MC-PILCO + LQR, and the harness overhead per call of an unbatched controller.

    python benchmarks/bench_scoring.py [--jobs 2]

Targets (issue 3): full scoring.run <= 20 s wall on 2 cores; harness overhead <= 5 us per get_control call of an
unbatched controller. The batched stand-in is the published MC-PILCO pendubot policy with the reference's LQR
switching (tests/fixtures/reference_mcpilco.py, read from ../shared/conformance in place); the reference
implementation took 938 s for the same 722 runs on the development machine.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage


class Trivial:
    """The cheapest possible unbatched controller."""

    def __init__(self) -> None:
        self.u = np.zeros(2)

    def get_control(self, t, x):
        return self.u


class TrivialBatch:
    def reset_batch(self, n):
        self.u = np.zeros((n, 2))

    def get_control_batch(self, t, x):
        return self.u


def overhead_per_call(runs: int = 722) -> tuple[float, float]:
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    config = SimConfig.from_stage(stage)
    t0 = time.perf_counter()
    simulate_batch(TrivialBatch(), params, n=runs, config=config)
    batched = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = simulate_batch(Trivial(), params, n=runs, config=config)
    plain = time.perf_counter() - t0
    calls = runs * res.U.shape[1]
    own = 0.0
    ctrl = Trivial()
    x = np.zeros(4)
    t0 = time.perf_counter()
    for _ in range(calls // 10):
        ctrl.get_control(0.0, x)
    own = (time.perf_counter() - t0) * 10 / calls
    return (plain - batched) / calls - own, plain / calls


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--dask", action="store_true", help="only the Dask LocalCluster overhead (bench_dask.py)")
    args = ap.parse_args()
    if args.dask:
        dask_benchmark(args.jobs)
        return
    spec = f"{ROOT / 'tests' / 'fixtures' / 'reference_mcpilco.py'}:batch_controller"
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "scoring.run", "--controller", spec, "--robot", "pendubot",
                               "--out", out, "--jobs", str(args.jobs), "--quiet"], cwd=ROOT, capture_output=True,
                              text=True, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(proc.stderr)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(("performance", "robustness"))]
    print(f"full scoring.run (performance + 722 runs + plots + GIF), batched MC-PILCO+LQR stand-in, "
          f"--jobs {args.jobs}: {wall:.1f} s wall (reference: 938 s -> {938 / wall:.0f}x)")
    for ln in lines:
        print("  " + ln)
    over, total = overhead_per_call()
    print(f"unbatched trivial controller: harness overhead {over * 1e6:.2f} us per get_control call "
          f"(total {total * 1e6:.2f} us per run-step including the batched dynamics)")


def dask_benchmark(workers: int = 2) -> None:
    """The Dask LocalCluster against the embedded pool, 722 runs, start-up apart (see bench_dask.py)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_dask import dask_overhead, report

    report(dask_overhead(workers), workers)


if __name__ == "__main__":
    main()
