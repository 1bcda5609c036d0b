"""iLQR model-predictive control along the stored swing-up, then LQR (baselines.md D.6, ``ilqr_mpc``).

Every control step (500 Hz) solves a short iLQR problem from the measured state x [rad, rad/s] with the
compiled core of :mod:`controllers.ilqr.trajopt` (exact RK4 derivatives, line search, Levenberg-Marquardt
Q_uu + mu, control limits ±tl of the nominal plant, 6 Nm) and applies the first torque:

* horizon N = 100 knots of dt = 0.002 s (99 torques); at most ``max_iter`` = 10 iterations, stopping early
  when the expected reduction is below ``break_cost_redu``; mu restarts at ``regu_init`` every step;
* reference: the stored 1 ms iLQR trajectory (:mod:`controllers.ilqr.trajectory_data`) resampled exactly to
  the 2 ms grid by taking every other knot, x_ref[j] = X(0.002 j), u_ref[j] = U(0.002 j), j = 0 .. 2999 (t = 0
  .. 5.998 s). The reference instead evaluates 40-piece cubic fits at 2999 points of spacing 0.0020007 s;
* step counter c (one per run, counts this controller's calls; t is ignored). **Tracking phase** while the
  whole horizon lies on the reference (c + N - 1 < len(x_ref)): stage targets x_ref[c + i], u_ref[c + i] and
  final target x_ref[c + N - 1] with the tracking weights. **Final phase** afterwards: target [pi, 0, 0, 0],
  u* = 0, the final weights. Angle errors are wrapped to [-pi, pi) in the cost. (The reference's final target
  is x_ref[c + N], one knot beyond its horizon; here the final knot's own time is used.)
* warm start: the previous solution shifted by one, the new last torque u_ref[c + N - 1] (0 past the end); the
  first step starts from u_ref[0 .. N - 2]. There is no extra feedback on the output (trajectory
  stabilisation).

Weights (D.6, the same for both robots), stage cost divided by N - 1: tracking sCu 0.1, sCp [0.1, 0.1],
sCv [0.01, 0.1], fCp [100, 10], fCv [10, 1] (the values as written; the reference C++ bug used fCv1 = fCv2);
final phase sCu 0.1, sCp [0.1, 0.1], sCv [0.01, 0.01], fCp [10, 10], fCv [1, 1].

:class:`ILQRMPC` is a batch controller: ``get_control_batch(t, X, active)`` solves all active runs in one
compiled call (per-run counters and warm starts); a run's result does not depend on the batch. :func:`build`
returns the registry's "iLQR MPC + LQR": the MPC until the epsilon box of ``mpc.yml`` holds, then the LQR of
``lqr.yml``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import BatchController
from controllers.ilqr import dynamics, trajopt
from simulator.jit import njit
from simulator.parameters import ModelParameters


@njit(cache=True)
def mpc_step_batch(
    X, active, counters, Uw, x_ref, u_ref, goal, w_track, w_final, c, dt, opts, opts_final, alphas, out, iters
):
    """One MPC step for every run r with active[r]: optimise the warm start Uw[r] (N-1,) from X[r] (4,), write
    the first torque to out[r], shift Uw[r], count counters[r] and add the iterations to iters[r].

    x_ref (M, 4), u_ref (M,) the resampled reference; goal (1, 4); w_track and w_final (9,) the weights of the
    two phases and opts, opts_final (7,) their solver options (:func:`controllers.ilqr.trajopt.ilqr`)."""
    n_u = Uw.shape[1]
    M = x_ref.shape[0]
    Xb = np.empty((n_u + 1, 4))
    Kb = np.empty((n_u, 4))
    kb = np.empty(n_u)
    Fxb = np.empty((n_u, 4, 4))
    Fub = np.empty((n_u, 4))
    hist = np.empty(int(max(opts[0], opts_final[0])) + 1)
    zero = np.zeros(1)
    for r in range(X.shape[0]):
        if not active[r]:
            continue
        cr = counters[r]
        U = Uw[r]
        if cr + n_u < M:  # tracking: the whole horizon on the reference
            _, it, _, _ = trajopt.ilqr(
                X[r], U, x_ref, u_ref, cr, w_track, c, dt, True, opts, alphas, Xb, Kb, kb, Fxb, Fub, hist
            )
        else:  # final phase: the goal everywhere
            _, it, _, _ = trajopt.ilqr(
                X[r], U, goal, zero, 0, w_final, c, dt, True, opts_final, alphas, Xb, Kb, kb, Fxb, Fub, hist
            )
        out[r] = U[0]
        for i in range(n_u - 1):
            U[i] = U[i + 1]
        U[n_u - 1] = u_ref[cr + n_u] if cr + n_u < M else 0.0
        counters[r] = cr + 1
        iters[r] += it


def resample_reference(table: dict[str, Any], active: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(x_ref (M, 4), u_ref (M,)) on the grid of ``dt`` [s] from a stored trajectory (see module docstring):
    every (dt / dt_table)-th row; dt must be an integer multiple of the table's step."""
    ratio = dt / table["dt"]
    step = round(ratio)
    if step < 1 or abs(ratio - step) > 1e-9:
        raise ValueError(f"MPC dt {dt} is not a multiple of the trajectory step {table['dt']}")
    return np.ascontiguousarray(table["X"][::step]), np.ascontiguousarray(table["U"][::step, active])


class ILQRMPC(BatchController):
    """iLQR MPC (module docstring). ``params``: the controller's model (nominal plant; torque limit of the
    active joint = rollout and output limit); ``x_ref`` (M, 4), ``u_ref`` (M,) the reference on the MPC grid;
    ``config`` keys: N, dt, max_iter, break_cost_redu, regu_init, min_regu, max_regu, regu_up, regu_down,
    n_alphas, tracking / final weight dicts (sCu, sCp, sCv, fCp, fCv), goal.

    After steps: ``counters`` [n] calls per run, ``iterations`` [n] iLQR iterations per run.
    """

    supports_active = True
    pause_kind = None  # each run's call counter and warm start advance with its calls: stage v3 copies it per run

    def __init__(self, params: ModelParameters, x_ref: np.ndarray, u_ref: np.ndarray, config: dict[str, Any]):
        self.active_joint = dynamics.active_joint(params)
        self.c = dynamics.pack(params)
        self.N = int(config["N"])
        self.dt = float(config["dt"])
        self.x_ref = np.ascontiguousarray(x_ref, dtype=float).reshape(-1, 4)
        self.u_ref = np.ascontiguousarray(u_ref, dtype=float).reshape(-1)
        if len(self.u_ref) != len(self.x_ref) or len(self.x_ref) < self.N:
            raise ValueError(
                f"reference needs >= N = {self.N} rows of x and u, got {self.x_ref.shape}, {self.u_ref.shape}"
            )
        self.goal = np.asarray(config.get("goal", [np.pi, 0.0, 0.0, 0.0]), dtype=float).reshape(1, 4)
        self.w_track = trajopt.weights(config["tracking"], self.N)
        self.w_final = trajopt.weights(config["final"], self.N)
        self.max_iter = int(config["max_iter"])
        self.max_iter_final = int(config.get("max_iter_final") or self.max_iter)
        regu = [float(config[k]) for k in ("regu_init", "min_regu", "max_regu", "regu_up", "regu_down")]
        self.opts = trajopt.options(self.max_iter, float(config["break_cost_redu"]), *regu)
        self.opts_final = trajopt.options(self.max_iter_final, float(config["break_cost_redu"]), *regu)
        self.alphas = 0.5 ** np.arange(int(config["n_alphas"]), dtype=float)
        self.reset_batch(1)

    @classmethod
    def for_robot(cls, robot: str, params: ModelParameters, config: dict[str, Any]) -> ILQRMPC:
        """The MPC along the project's stored swing-up of ``robot``."""
        from controllers.ilqr.trajectory_data import load_trajectory

        table = load_trajectory(robot)
        x_ref, u_ref = resample_reference(table, dynamics.active_joint(params), float(config["dt"]))
        return cls(params, x_ref, u_ref, config)

    def reset_batch(self, n: int) -> None:
        self.counters = np.zeros(n, dtype=np.int64)
        self.iterations = np.zeros(n, dtype=np.int64)
        self.Uw = np.repeat(self.u_ref[None, : self.N - 1], n, axis=0)

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Torques [n, 2] Nm (active joint's column; 0 elsewhere and in rows outside ``active`` [n])."""
        X = np.ascontiguousarray(X, dtype=float)
        n = len(X)
        if n != len(self.counters):
            raise ValueError(f"batch of {n} states after reset_batch({len(self.counters)})")
        mask = np.ones(n, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_)
        u = np.zeros(n)
        out = np.zeros((n, 2))
        if not mask.any():
            return out
        mpc_step_batch(
            X, mask, self.counters, self.Uw, self.x_ref, self.u_ref, self.goal, self.w_track, self.w_final,
            self.c, self.dt, self.opts, self.opts_final, self.alphas, u, self.iterations,
        )  # fmt: skip
        out[:, self.active_joint] = u
        return out


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """The registry's "iLQR MPC + LQR": :class:`ILQRMPC` (``mpc.yml``) until ``epsilon`` box holds, then the
    LQR stabiliser of ``lqr.yml`` (permanent switch)."""
    from controllers import lqr
    from controllers.registry import controller_config
    from controllers.switching import SwitchingController, epsilon_box

    mpc = ILQRMPC.for_robot(robot, params, config)
    stabiliser = lqr.build(robot, params, controller_config("lqr", robot))
    goal = config.get("goal", [np.pi, 0.0, 0.0, 0.0])
    return SwitchingController(mpc, stabiliser, epsilon_box(goal, config["epsilon"]))
