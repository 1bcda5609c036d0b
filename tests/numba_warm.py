"""Fills numba's on-disk cache (``cache=True`` kernels, written to the checkout's ``__pycache__`` folders) before
``make test`` hands out its tests: ``python -m tests.numba_warm GROUP``, started by tests/conftest.py in the
pytest-xdist controller, the two groups side by side (one per core) while the workers wait.

Why: in a fresh clone nothing is compiled yet, and the longest tests start first on both workers at once. Without
this, both workers (and the CLI subprocesses and pool workers the tests start) compiled the same kernels at the
same time; the iLQR MPC's kernel alone takes ~30 s, and test_mpc.py's two bitwise tests spent 60-120 s compiling
side by side. Here each kernel is compiled once; the tests then load it from the cache (~1 s per process), as in
a second run. Nothing here is checked or enters a test: a failure only prints a notice, and the tests compile
whatever they need themselves, as before. The groups split the work about evenly: "mpc" is the MPC's kernel
alone (the longest compile, called directly: not through the simulator, whose kernels "rest" compiles).
"""

from __future__ import annotations

import dataclasses
import sys


def mpc() -> None:
    """The iLQR MPC's batch step (with the iLQR dynamics and trajectory-optimiser kernels it calls)."""
    import numpy as np

    from controllers.ilqr.mpc import ILQRMPC
    from controllers.registry import controller_config
    from simulator.stage import load_stage

    p = load_stage("v2").robot_parameters("pendubot")
    m = ILQRMPC.for_robot("pendubot", p, controller_config("ilqr_mpc", "pendubot"))
    m.reset_batch(2)
    m.get_control_batch(0.0, np.zeros((2, 4)))


def rest() -> None:
    """The simulator's kernels for every kind of robustness run (scoring.warm), LQR, TVLQR, Riccati, MC-PILCO (its
    fused step, policy with balance head, energy brake), stage v3's resets, the iLQR trajectory optimiser and rollouts."""
    import numpy as np

    import scoring.warm  # noqa: F401 - simulates a few steps of every kind of run of stage v2
    from controllers.ilqr import dynamics, trajopt
    from controllers.registry import make_controller
    from scoring.v3 import simulate_v3
    from simulator.simulate import SimConfig, simulate
    from simulator.stage import load_stage

    stage = load_stage("v2")
    short = dataclasses.replace(SimConfig.from_stage(stage), t_final=0.02)
    for robot in ("pendubot", "acrobot"):
        for name in ("lqr", "mcpilco"):
            simulate(make_controller(name, robot), stage.robot_parameters(robot), config=short)
    # the recovery policy (balance head, energy brake: their kernels), which a 0.02 s run does not reach
    make_controller("mcpilco", "pendubot").first.later(np.zeros((2, 4)))
    for name in ("tvlqr", "ilqr_riccati"):
        simulate(make_controller(name, "pendubot"), stage.robot_parameters("pendubot"), config=short)
    v3 = load_stage("v3")
    simulate_v3("mcpilco", "pendubot", dataclasses.replace(v3, t_final=2.0), repetitions=1)  # resets included
    p = stage.robot_parameters("pendubot")
    s = trajopt.default_settings("pendubot")
    s.update(N=20, dt=0.002, max_iter=2)
    res = trajopt.optimize(p, s)
    c = dynamics.pack(p, 5.0)
    dynamics.rollout(res.X[0], res.U, c, 0.002)
    trajopt.closed_loop(np.zeros(4), res.X, res.U, res.K, c, 0.002, k=np.zeros(len(res.U)), w=trajopt.weights(s, 20))
    dynamics.rhs(res.X[0], 0.0, c, np.empty(4))


GROUPS = {"mpc": mpc, "rest": rest}

if __name__ == "__main__":
    GROUPS[sys.argv[1]]()
