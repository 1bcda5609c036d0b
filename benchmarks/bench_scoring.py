"""Benchmark: the scoring harness against a naive per-run loop, side by side in one run (issue 13).

    python benchmarks/bench_scoring.py [--robot pendubot] [--sample 12] [--repeat 3] [--no-cli]

Measured, all on this machine in this one process (ratios side by side are what count on a shared machine):

1. **naive per-run loop** (the reference harness's design): one run at a time, 5000 steps, the benchmark's step order
   (delay, measurement noise, ``get_control``, responsiveness, torque noise, clip, pulses, RK4), the plant's forward
   dynamics on a (4,) state (``simulator.plant.rhs``), the controller's ``get_control(t, x)`` per step; no batching,
   no compilation in the harness. Timed on ``--sample`` runs spread over the 722 and scaled to 722. The same
   controller (MC-PILCO + LQR, ``mcpilco``) is used in its plain form; its own call time is timed separately, and
   the sampled runs' final states are compared bit for bit with the batched harness's;
2. **batched harness, in process, one core**: all 722 runs as ``scoring.runner`` simulates them (4 chunks of one
   batch each, result rows included), in run-steps per second;
3. **CLI** (``python -m scoring.run``, imports and worker start included): the full run (performance + 722 runs +
   plots + GIF) with ``--jobs 2`` against the naive loop's 722 runs (target >= 100x); the robustness part alone
   (``--criteria robustness --no-plots``) with ``--jobs 1`` and ``--jobs 2``, measured alternately (target >= 1.7x)
   and its throughput (target >= 1 M run-steps/s on 2 cores). Each: best of ``--repeat``;
4. **plain-controller efficiency** (issue 13 item 3): the full run of the plain controller
   (``benchmarks/plain_controller.py:plain_mcpilco``, ``--jobs 2``) divided by (its own 3.6 M calls' time / 2
   cores + its nominal run with plots, ``--criteria performance``); target <= 1.3. Each of ``--repeat`` full runs
   is divided by its own call time measured just before it (about 3 of the sampled naive runs, the time inside
   ``get_control``): the median ratio and the range are reported;
5. the harness overhead per call of a trivial unbatched controller.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.plain_controller import plain_mcpilco
from scoring.robustness import RunDef, noise_rngs, run_definitions
from scoring.runner import chunks, simulate_chunk
from simulator import plant
from simulator.disturbances import draw_noise
from simulator.integrators import rk4_step
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage


def machine() -> str:
    from scoring.machine import cpu_model

    model = cpu_model()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{model}, {os.cpu_count()} cores, load average {load:.2f}, Python {platform.python_version()}, numpy {np.__version__}"


# ------------------------------------------------------------------------------------------------ naive loop
def naive_run(controller, run: RunDef, rng, stage: Stage) -> tuple[np.ndarray, float, int]:
    """One run, one step at a time (module docstring). Returns (final state, seconds inside get_control, steps).
    The noise is drawn up front from the run's generator (the same draws as the harness), everything else per
    step on (4,) and (2,) arrays."""
    cfg = SimConfig.from_stage(stage)
    dt = cfg.dt
    T = stage.time_grid()
    N = len(T) - 1
    p = run.params
    d = run.disturbances
    c = plant.constants(p)
    tl = np.array(p.torque_limit)
    meas_sigma = d.measurement_noise.sigmas() if d.measurement_noise is not None else np.zeros(4)
    u_sigma = d.torque_noise.sigmas(p.torque_limit) if d.torque_noise is not None else np.zeros(2)
    zm, zu = draw_noise(rng, N, bool(meas_sigma.any()), bool(u_sigma.any()))
    k_resp = d.responsiveness.k if d.responsiveness is not None else 1.0
    delay = d.delay.steps(dt) if d.delay is not None else 0
    vel_only = d.delay is not None and d.delay.mode == "vel"
    profile = d.pulses.profile if d.pulses is not None else None

    def f(x, u):
        return plant.rhs(x, u, c)

    ctrl = copy.deepcopy(controller)
    ctrl.reset()
    x = np.array(cfg.x0, dtype=float)
    X = [x]
    u_last = np.zeros(2)
    in_ctrl = 0.0
    for k in range(N):
        t = float(T[k])
        xm = X[max(k - delay, 0)].copy() if delay else x.copy()
        if vel_only:
            xm[:2] = x[:2]
        if zm is not None:
            xm = xm + meas_sigma * zm[k]
        t0 = time.perf_counter()
        u = np.asarray(ctrl.get_control(t, xm), dtype=float)
        in_ctrl += time.perf_counter() - t0
        nu = u_last + k_resp * (u - u_last)
        if zu is not None:
            nu = nu + u_sigma * zu[k]
        nu = np.clip(nu, -tl, tl)
        pidx = int(t / dt)
        if profile is not None and pidx < profile.shape[1]:
            nu = nu + profile[:, pidx]
        x = rk4_step(f, x, nu, dt)
        X.append(x)
        u_last = nu
    return x, in_ctrl, N


def cli(args: list[str]) -> float:
    """Wall time [s] of one ``python -m scoring.run`` into a fresh folder."""
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "scoring.run", *args, "--out", out, "--quiet"], cwd=ROOT,
                              capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"scoring.run {' '.join(args)} failed:\n{proc.stderr}")
    return wall


def best_cli(args: list[str], repeat: int) -> float:
    return min(cli(args) for _ in range(repeat))


def best_cli_pair(a: list[str], b: list[str], repeat: int) -> tuple[float, float]:
    """Best of ``repeat`` wall times of two commands measured alternately (a, b, a, b, ...): on a shared machine
    both see the same load, so their ratio is fair."""
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(cli(a))
        tb.append(cli(b))
    return min(ta), min(tb)


def plain_against_ideal(controller, runs, rngs, stage: Stage, sample: list[int], full_run, perf: float):
    """(full run [s], ideal [s], call time [s]): the call time of ``controller`` inside get_control on the runs of
    ``sample`` (timed just before: the machine's speed drifts), then ``full_run()``; the ideal is the call time x
    every run-step / 2 cores + ``perf`` (the nominal run)."""
    own, n = 0.0, 0
    for i in sample:
        _x, tc, k = naive_run(controller, runs[i], rngs[i], stage)
        own, n = own + tc, n + k
    call = own / n
    full = full_run()
    return full, call * len(runs) * (len(stage.time_grid()) - 1) / 2 + perf, call


def plain_ratios(controller, runs, rngs, stage: Stage, sample: list[int], full_run, perf: float, repeat: int,
                 label: str) -> list[float]:
    """``repeat`` x :func:`plain_against_ideal`, each printed, then their median and range (target <= 1.3)."""
    ratios = []
    run_steps = len(runs) * (len(stage.time_grid()) - 1)
    for _ in range(repeat):
        full, ideal, call = plain_against_ideal(controller, runs, rngs, stage, sample, full_run, perf)
        ratios.append(full / ideal)
        print(f"{label}: full run --jobs 2 {full:.1f} s; ideal {ideal:.1f} s = {call * 1e6:.1f} us (timed just "
              f"before) x {run_steps / 1e6:.2f} M calls / 2 cores + nominal run {perf:.1f} s -> ratio "
              f"{full / ideal:.2f}", flush=True)
    print(f"plain-controller ratio over {len(ratios)} full runs: median {float(np.median(ratios)):.2f}, range "
          f"{min(ratios):.2f}-{max(ratios):.2f} (target <= 1.3)")
    return ratios


# ------------------------------------------------------------------------------------------------ overhead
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
    ctrl = Trivial()
    x = np.zeros(4)
    t0 = time.perf_counter()
    for _ in range(calls // 10):
        ctrl.get_control(0.0, x)
    own = (time.perf_counter() - t0) * 10 / calls
    return (plain - batched) / calls - own, plain / calls


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="pendubot")
    ap.add_argument("--sample", type=int, default=12, help="runs of the naive loop (spread over the 722)")
    ap.add_argument("--repeat", type=int, default=3, help="CLI timings: best of this many")
    ap.add_argument("--no-cli", action="store_true", help="skip the scoring.run timings")
    ap.add_argument("--jobs", type=int, default=2, help="workers of the Dask comparison (--dask)")
    ap.add_argument("--dask", action="store_true", help="only the Dask LocalCluster overhead (bench_dask.py)")
    args = ap.parse_args()
    if args.dask:
        dask_benchmark(args.jobs)
        return
    robot = args.robot
    print(f"machine: {machine()}")
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    runs = run_definitions(stage, params, 0)
    rngs = noise_rngs(runs, 0)
    n_runs = len(runs)
    steps = len(stage.time_grid()) - 1
    run_steps = n_runs * steps

    # 1. naive per-run loop on a sample
    controller = plain_mcpilco(robot)
    sample = sorted({int(i) for i in np.linspace(0, n_runs - 1, args.sample).round()})
    naive_final = {}
    t0 = time.perf_counter()
    in_ctrl = 0.0
    calls = 0
    for i in sample:
        x, tc, n = naive_run(controller, runs[i], rngs[i], stage)
        naive_final[i] = x
        in_ctrl += tc
        calls += n
    naive_wall = time.perf_counter() - t0
    per_run = naive_wall / len(sample)
    naive_722 = per_run * n_runs
    call_s = in_ctrl / calls
    print(f"naive per-run loop, mcpilco ({robot}), {len(sample)} runs: {per_run:.3f} s per run -> {naive_722:.0f} s "
          f"for {n_runs} runs ({steps / per_run:,.0f} run-steps/s); inside get_control {call_s * 1e6:.1f} us per call")

    # 2. batched harness in process, one core
    from controllers.registry import make_controller

    batch_ctrl = make_controller("mcpilco", robot)
    simulate_chunk(batch_ctrl, runs[:2], stage, 0)  # compiled kernels loaded
    t0 = time.perf_counter()
    rows = []
    for part in chunks(runs):
        rows += simulate_chunk(batch_ctrl, [runs[i] for i in part], stage, 0)
    batch_wall = time.perf_counter() - t0
    same = all(
        np.array([rows[i][k] for k in ("q1", "q2", "dq1", "dq2")]).tobytes() == naive_final[i].tobytes() for i in sample
    )
    print(f"batched harness in process (4 chunks, one core): {batch_wall:.2f} s for {n_runs} runs = "
          f"{run_steps / batch_wall / 1e6:.2f} M run-steps/s ({naive_722 / batch_wall:.0f}x the naive loop); "
          f"sampled final states bit-identical to the naive loop: {same}")

    if not args.no_cli:
        # 3. CLI: full run and robustness part
        base = ["--controller", "mcpilco", "--robot", robot]
        full = best_cli(base + ["--jobs", "2"], args.repeat)
        print(f"full scoring.run mcpilco (performance + {n_runs} runs + plots + GIF), --jobs 2: {full:.1f} s wall -> "
              f"{naive_722 / full:.0f}x the naive loop (target >= 100x)")
        rob = base + ["--criteria", "robustness", "--no-plots", "--jobs"]
        rob1, rob2 = best_cli_pair(rob + ["1"], rob + ["2"], args.repeat)
        print(f"robustness part (CLI wall, imports and workers included): --jobs 1 {rob1:.1f} s, --jobs 2 {rob2:.1f} s "
              f"-> ratio {rob1 / rob2:.2f} (target >= 1.7); {run_steps / rob2 / 1e6:.2f} M run-steps/s with --jobs 2, "
              f"{run_steps / rob1 / 1e6:.2f} M with --jobs 1 (target >= 1 M)")
        # 4. plain controller: each of --repeat full runs against its own call time measured just before it (the
        # machine's speed drifts 2-3x within minutes, so a call time from the naive loop's minute is not this run's)
        spec = f"{ROOT / 'benchmarks' / 'plain_controller.py'}:plain_mcpilco"
        pbase = ["--controller", spec, "--robot", robot]
        perf = best_cli(pbase + ["--criteria", "performance"], args.repeat)
        plain_ratios(controller, runs, rngs, stage, sample[:: max(1, len(sample) // 3)],
                     lambda: cli(pbase + ["--jobs", "2"]), perf, args.repeat,
                     "plain controller (mcpilco as get_control only)")

    # 5. per-call harness overhead of an unbatched controller
    over, total = overhead_per_call()
    print(f"unbatched trivial controller: harness overhead {over * 1e6:.2f} us per get_control call "
          f"(total {total * 1e6:.2f} us per run-step including the batched dynamics)")
    print(f"machine at the end: {machine()}")


def dask_benchmark(workers: int = 2) -> None:
    """The Dask LocalCluster against the embedded pool, 722 runs, start-up apart (see bench_dask.py)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_dask import dask_overhead, report

    report(dask_overhead(workers), workers)


if __name__ == "__main__":
    main()
