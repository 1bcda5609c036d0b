"""Benchmark: the Dask LocalCluster backend against the embedded process pool for the 722-run robustness benchmark
of ``mcpilco`` on the pendubot (2 worker processes each), the cluster's start-up reported apart.

    python benchmarks/bench_dask.py [--workers 2] [--repeats 2]
    python benchmarks/bench_scoring.py --dask      # the same, from the scoring benchmark

Target (issue 11): the LocalCluster run takes at most 20 % longer than the pool's, start-up excluded. Each repeat
runs the pool and then the cluster (alternating, so background load hits both alike); the minimum of each is
reported, and the outputs are checked to be byte-identical. Both backends keep their modules imported between runs
(the pool's fork server preloads them, the cluster's workers stay up) and build the controller anew in each run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _clear_controller_cache() -> None:
    from scoring import dask_backend

    dask_backend._CACHE.clear()


def dask_overhead(workers: int = 2, repeats: int = 2, controller: str = "mcpilco", robot: str = "pendubot") -> dict:
    import dask
    import distributed

    import scoring
    from scoring.runner import rows_to_csv

    t0 = time.perf_counter()
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=50)
    client = distributed.Client(cluster)
    startup = time.perf_counter() - t0
    pool_s, dask_s, same = [], [], True
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            pool = scoring.evaluate(controller, robot, criteria="robustness", jobs=workers, progress=False)
            pool_s.append(time.perf_counter() - t0)
            client.run(_clear_controller_cache)  # each run builds the controller on its workers, as the pool's do
            t0 = time.perf_counter()
            on_dask = scoring.evaluate(controller, robot, criteria="robustness", jobs=workers, scheduler=client,
                                       progress=False)
            dask_s.append(time.perf_counter() - t0)
            same &= rows_to_csv(pool.rows) == rows_to_csv(on_dask.rows) and pool.to_json() == on_dask.to_json()
    finally:
        client.close()
        cluster.close()
    return {"startup_s": startup, "pool_s": min(pool_s), "dask_s": min(dask_s), "runs": len(pool.rows),
            "overhead": min(dask_s) / min(pool_s) - 1.0, "identical": same, "all_pool_s": pool_s,
            "all_dask_s": dask_s}


def report(r: dict, workers: int) -> None:
    print(f"{r['runs']}-run robustness benchmark of mcpilco (pendubot), {workers} worker processes:")
    print(f"  embedded pool:        {r['pool_s']:.2f} s (runs: {', '.join(f'{v:.2f}' for v in r['all_pool_s'])})")
    print(f"  Dask LocalCluster:    {r['dask_s']:.2f} s (runs: {', '.join(f'{v:.2f}' for v in r['all_dask_s'])}), "
          f"cluster start-up {r['startup_s']:.2f} s apart")
    print(f"  overhead without start-up: {100 * r['overhead']:+.1f} % (target <= 20 %); outputs byte-identical: "
          f"{r['identical']}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    report(dask_overhead(args.workers, args.repeats), args.workers)


if __name__ == "__main__":
    main()
