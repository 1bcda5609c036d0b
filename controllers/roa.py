"""Region of attraction (ROA) of the LQR stabiliser, estimated by simulation.

The estimate is a sublevel set of the LQR's quadratic cost-to-go, {y : (y - g)^T S (y - g) < rho}, with S from
:func:`controllers.lqr.lqr_gains` and y the wrapped state. Method ("simulation-bisection"):

1. Directions: ``n_directions`` unit vectors d_i in R^4, drawn from ``numpy.random.default_rng(seed)``
   (normal, normalised). With S = L L^T (Cholesky), the state ``g + sqrt(c) L^-T d_i`` lies on the shell
   (y-g)^T S (y-g) = c.
2. A candidate rho is *accepted* if every test state on the shells c = f_j rho (``shells`` f_j in (0, 1],
   default 1/3, 2/3, 1; 1000 directions, so 3000 test states) converges: the closed loop with the LQR (torques
   clipped to the plant's limits, 6 Nm for stage v2) is simulated with the stage-v2 plant, RK4, dt = 0.002 s,
   for ``t_sim`` s, all test states as one batch, and the final cost-to-go must be below ``converge_tol``
   (1e-3: deep inside the set, where the unsaturated linear loop contracts it at the closed-loop rate, about
   3.8 /s for both robots). A run whose cost-to-go exceeds the LQR's cut (1000) fails at once (the stabiliser
   gives up there).
3. rho is doubled from ``rho_start`` until a candidate is rejected, then bisected ``iterations`` times between
   the largest accepted and the smallest rejected value; the largest accepted value is returned.

This assumes the accepted set shrinks monotonically with rho (true for the samples of a star-shaped ROA). It
is an estimate, not a certificate: it can overestimate the true set in unsampled directions (of 3000 fresh
directions on the boundary shell rho, 0.2 % (pendubot) and 0.13 % (acrobot) did not converge; all did at
0.95 rho). The result is cached as data in ``controllers/data/roa_<robot>.json``
together with all inputs (S hash, plant, weights, sampling settings) and used when they match; regenerate with
``python -m controllers.roa --robot pendubot`` (or ``acrobot``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.lqr import GOAL, LQRController
from simulator import plant
from simulator.integrators import rk4_step
from simulator.parameters import ModelParameters
from simulator.simulate import rhs_rows
from simulator.trajectory import write_atomic

DATA_DIR = Path(__file__).resolve().parent / "data"
METHOD = "simulation-bisection"


def cache_path(robot: str, design: str | None = None) -> Path:
    """The cache of ``robot``'s ROA: ``roa_<robot>.json`` for the LQR of ``lqr.yml``; another design (other Q / R,
    e.g. a deployment's own stabiliser) has its own file ``roa_<robot>_<design>.json``, design = the S hash."""
    return DATA_DIR / (f"roa_{robot}.json" if design is None else f"roa_{robot}_{design}.json")


def shell_states(
    S: np.ndarray, goal: np.ndarray, directions: np.ndarray, levels: Sequence[float]
) -> np.ndarray:
    """States [len(levels) * n_dir, 4] with (x - goal)^T S (x - goal) = level, for unit ``directions`` [n_dir,
    4]."""
    L = np.linalg.cholesky(S)
    unit = np.linalg.solve(L.T, directions.T).T  # unit^T S unit = 1
    return np.concatenate([goal + np.sqrt(c) * unit for c in levels])


def converges(
    lqr: LQRController,
    params: ModelParameters,
    X0: np.ndarray,
    t_sim: float,
    dt: float,
    converge_tol: float,
    stop_on_failure: bool = False,
) -> np.ndarray:
    """Closed-loop RK4 simulation of the LQR from the states X0 [n, 4] (one batch); bool [n]: the final
    cost-to-go is below ``converge_tol``. A run fails once its cost-to-go exceeds the LQR's cut (or is not
    finite). Stops early once every run has converged or failed (or, with ``stop_on_failure``, when any has
    failed)."""
    c = plant.constants(params)
    tl = np.asarray(params.torque_limit, dtype=float)[:, None]
    x = np.ascontiguousarray(np.asarray(X0, dtype=float).T)  # (4, n)
    n_steps = round(t_sim / dt)
    failed = np.zeros(x.shape[1], dtype=bool)
    for k in range(n_steps):
        u = np.clip(lqr.get_control_batch(k * dt, x.T).T, -tl, tl)
        x = rk4_step(lambda xx, uu: rhs_rows(xx, uu, c), x, u, dt)
        if k % 50 == 49:
            cost = lqr.cost_to_go(x.T)
            failed |= ~(cost <= lqr.cost_to_go_cut)
            if (stop_on_failure and failed.any()) or (failed | (cost < converge_tol)).all():
                break
    cost = lqr.cost_to_go(x.T)
    return ~failed & (cost < converge_tol)


def _settings(
    params: ModelParameters,
    lqr: LQRController,
    Q: Any,
    R: Any,
    n_directions: int,
    shells: Sequence[float],
    t_sim: float,
    dt: float,
    converge_tol: float,
    seed: int,
    rho_start: float,
    iterations: int,
) -> dict[str, Any]:
    s_text = ",".join(f"{v:.10e}" for v in lqr.S.ravel())
    return {
        "method": METHOD,
        "S_hash": hashlib.sha256(s_text.encode()).hexdigest()[:16],
        "params": params.to_dict(),
        "Q": np.asarray(Q, dtype=float).tolist(),
        "R": np.asarray(R, dtype=float).tolist(),
        "goal": lqr.goal.tolist(),
        "n_directions": int(n_directions),
        "shells": [float(f) for f in shells],
        "n_samples": int(n_directions) * len(shells),
        "t_sim": float(t_sim),
        "dt": float(dt),
        "integrator": "rk4",
        "converge_tol": float(converge_tol),
        "seed": int(seed),
        "rho_start": float(rho_start),
        "iterations": int(iterations),
    }


def estimate_rho(
    lqr: LQRController,
    params: ModelParameters,
    n_directions: int = 1000,
    shells: Sequence[float] = (1 / 3, 2 / 3, 1.0),
    t_sim: float = 5.0,
    dt: float = 0.002,
    converge_tol: float = 1e-3,
    seed: int = 0,
    rho_start: float = 0.1,
    iterations: int = 10,
) -> float:
    """The bisection of the module docstring (no cache): the largest accepted rho (dimensionless)."""
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n_directions, 4))
    d /= np.linalg.norm(d, axis=1, keepdims=True)

    def accepted(rho: float) -> bool:
        X0 = shell_states(lqr.S, lqr.goal, d, [f * rho for f in shells])
        return bool(converges(lqr, params, X0, t_sim, dt, converge_tol, stop_on_failure=True).all())

    lo, hi = 0.0, float(rho_start)
    while accepted(hi):
        lo, hi = hi, 2.0 * hi
        if hi > lqr.cost_to_go_cut:
            return lo
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if accepted(mid) else (lo, mid)
    return lo


def region_of_attraction(
    robot: str,
    params: ModelParameters | None = None,
    Q: Any = None,
    R: Any = None,
    goal: Sequence[float] = GOAL,
    n_directions: int = 1000,
    shells: Sequence[float] = (1 / 3, 2 / 3, 1.0),
    t_sim: float = 5.0,
    dt: float = 0.002,
    converge_tol: float = 1e-3,
    seed: int = 0,
    rho_start: float = 0.1,
    iterations: int = 10,
    use_cache: bool = True,
    write_cache: bool = False,
) -> float:
    """Estimated ROA level rho of the LQR for ``robot``: {(y-g)^T S (y-g) < rho} (see the module docstring).

    ``params`` default to the stage-v2 plant of ``robot``, ``Q``/``R`` to ``lqr.yml``. The cached value in
    ``controllers/data/roa_<robot>.json`` is returned when every input matches; otherwise rho is computed
    (seconds) and written to the cache only if ``write_cache``.
    """
    from controllers.registry import controller_config

    if params is None:
        from simulator.stage import load_stage

        params = load_stage("v2").robot_parameters(robot)
    cfg = controller_config("lqr", robot)
    default = (Q is None or np.array_equal(np.asarray(Q, float), np.asarray(cfg["Q"], float))) and (
        R is None or np.array_equal(np.asarray(R, float), np.asarray(cfg["R"], float)))
    Q = cfg["Q"] if Q is None else Q
    R = cfg["R"] if R is None else R
    lqr = LQRController(params, Q, R, goal=goal, cost_to_go_cut=cfg.get("cost_to_go_cut", 1000.0))
    settings = _settings(
        params, lqr, Q, R, n_directions, shells, t_sim, dt, converge_tol, seed, rho_start, iterations
    )
    path = cache_path(robot, None if default else settings["S_hash"])
    if use_cache and path.is_file():
        cached = json.loads(path.read_text())
        if {k: cached.get(k) for k in settings} == settings:
            return float(cached["rho"])
    start = time.perf_counter()
    rho = estimate_rho(
        lqr, params, n_directions, shells, t_sim, dt, converge_tol, seed, rho_start, iterations
    )
    if write_cache:
        record = {
            "robot": robot,
            "rho": rho,
            **settings,
            "compute_seconds": round(time.perf_counter() - start, 1),
            "command": f"python -m controllers.roa --robot {robot}" + ("" if default else (
                " --Q " + ",".join(f"{v:g}" for v in np.ravel(Q)) + " --R " + ",".join(f"{v:g}" for v in np.ravel(R)))),
        }
        write_atomic(path, json.dumps(record, indent=2) + "\n")
    return rho


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Recompute the cached LQR region of attraction of a robot.")
    parser.add_argument("--robot", required=True, choices=["pendubot", "acrobot"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--Q", default=None, help="diagonal of Q, comma-separated (default: lqr.yml's)")
    parser.add_argument("--R", default=None, help="diagonal of R, comma-separated (default: lqr.yml's)")
    args = parser.parse_args(argv)
    try:
        Q = None if args.Q is None else [float(v) for v in args.Q.split(",")]
        R = None if args.R is None else [float(v) for v in args.R.split(",")]
    except ValueError:
        parser.exit(2, "error: --Q / --R must be comma-separated numbers\n")
    if (Q is not None and (len(Q) != 4 or min(Q) < 0)) or (R is not None and (len(R) != 2 or min(R) <= 0)):
        parser.exit(2, "error: --Q needs 4 values >= 0 and --R 2 values > 0\n")
    start = time.perf_counter()
    rho = region_of_attraction(args.robot, Q=Q, R=R, seed=args.seed, use_cache=False, write_cache=True)
    print(f"{args.robot}: rho = {rho:.6g} ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
