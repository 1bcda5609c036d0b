"""Benchmark: the baseline controllers' costs (issue 4 targets).

    python benchmarks/bench_controllers.py

* iLQR swing-up trajectory optimisation (6000 knots of 1 ms, both robots), one core: target <= 60 s each;
* iLQR MPC: mean get_control time over a nominal 10 s run (single run, plain calls): target <= 2 ms;
* full robustness benchmark wall times, read from the leaderboard's stored results (``inputs.json`` written by
  ``python -m leaderboard.build``): TVLQR, Riccati, LQR <= 20 s each; iLQR MPC <= 15 min on 2 cores.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from controllers.ilqr import trajopt
from controllers.registry import make_controller
from simulator.simulate import SimConfig, simulate
from simulator.stage import load_stage


class Timed:
    """Wraps a controller and times its calls (plain per-run protocol)."""

    def __init__(self, inner):
        self.inner, self.times = inner, []

    def reset(self):
        self.inner.reset()

    def get_control(self, t, x):
        t0 = time.perf_counter()
        u = self.inner.get_control(t, x)
        self.times.append(time.perf_counter() - t0)
        return u


def main() -> None:
    stage = load_stage("v2")
    for robot in ("pendubot", "acrobot"):
        params = stage.robot_parameters(robot)
        settings = trajopt.default_settings(robot)
        trajopt.optimize(params, dict(settings, N=200))  # compile once
        t0 = time.perf_counter()
        res = trajopt.optimize(params, settings)
        print(f"{robot}: iLQR trajopt {settings['N']} knots: {time.perf_counter() - t0:.1f} s wall, "
              f"{res.iterations} iterations, cost {res.cost:.4f}")
        mpc = make_controller("ilqr_mpc", robot)
        timed = Timed(mpc)
        simulate(timed, params, config=SimConfig.from_stage(stage))
        mpc_calls = np.array(mpc_time_while_active(timed, mpc))
        print(f"{robot}: iLQR MPC + LQR get_control: mean {np.mean(timed.times) * 1e3:.3f} ms over 5000 calls, "
              f"mean {mpc_calls.mean() * 1e3:.3f} ms / max {mpc_calls.max() * 1e3:.2f} ms while the MPC is active")
        for name in ("lqr", "tvlqr", "ilqr_riccati", "ilqr_mpc"):
            f = ROOT / "leaderboard" / "results" / robot / name / "inputs.json"
            if f.is_file():
                print(f"{robot}: {name} full scoring.run (stored leaderboard build): {json.loads(f.read_text())['wall_s']} s")


def mpc_time_while_active(timed: Timed, controller) -> list[float]:
    switch = controller.switch_times[0]
    n_active = len(timed.times) if not np.isfinite(switch) else round(switch / 0.002)
    return timed.times[: max(n_active, 1)]


if __name__ == "__main__":
    main()
