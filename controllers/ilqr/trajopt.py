"""iLQR trajectory optimisation of the swing-up (baselines.md D.3), and the compiled iLQR core the MPC reuses.

Problem: N knots x_0 .. x_{N-1} (4,) [rad, rad/s], N - 1 torques u_0 .. u_{N-2} [Nm] on the active joint,
x_{i+1} = RK4(x_i, u_i, dt) (:mod:`controllers.ilqr.dynamics`), |u_i| <= tl, minimise

    J = sum_{i<N-1} [ sum_j q_j (x_ij - x*_ij)^2 + r (u_i - u*_i)^2 ] + sum_j qf_j (x_{N-1,j} - x*_{N-1,j})^2

with q = [sCp1, sCp2, sCv1, sCv2] / (N - 1), r = sCu / (N - 1), qf = [fCp1, fCp2, fCv1, fCv2] (the reference's
weights and its division of the stage cost by N - 1; its eps = 1e-6 angle offset is dropped). Targets x*, u*
are rows of reference arrays (a single row = a fixed goal). With ``wrap`` the angle errors are wrapped to
[-pi, pi).

The algorithm is the standard iLQR (not the reference C++ of quirk Q7):

* backward pass with the exact RK4 derivatives, Q_uu regularised as Q_uu + mu (Levenberg-Marquardt); the 1-D
  box-QP of control-limited DDP (Tassa et al. 2014): k = clip(-Q_u / (Q_uu + mu), -tl - u, tl - u), K = 0
  where clamped, else K = -Q_ux / (Q_uu + mu); standard value update V_x = Q_x + K Q_uu k + K Q_u + Q_ux k,
  V_xx = Q_xx + K Q_uu K^T + K Q_ux^T + Q_ux K^T (symmetrised);
* forward pass u = clip(u + alpha k + K (x_new - x), -tl, tl) with a backtracking line search over alpha; a
  step is accepted only if the cost decreases (Armijo fraction 1e-4 of the expected reduction), so J is
  monotone;
* mu <- max(mu * mu_down, mu_min) after an accepted step, mu <- mu * mu_up after a rejected one (stop when it
  exceeds mu_max); stop when the expected reduction -(sum k Q_u + 1/2 k^2 Q_uu) < tol or after max_iter.

Torques in every rollout are inside the limits, so the returned U satisfies |u| <= tl exactly. The returned
gains K (N-1, 4) follow u = u_ref + K (x - x_ref) and come from a last backward pass at the returned
trajectory.
"""

from __future__ import annotations

import dataclasses
import time
from importlib import resources
from typing import Any

import numpy as np

from controllers.ilqr import dynamics
from simulator.jit import njit
from simulator.parameters import ModelParameters
from simulator.yaml_loader import load_yaml

#: iteration outcomes (``status``)
STATUS = {0: "max_iter", 1: "converged", 2: "regularisation limit"}
_ARMIJO = 1e-4


@njit(cache=True)
def _err(x: float, xr: float, j: int, wrap: bool) -> float:
    e = x - xr
    if wrap and j < 2 and (e >= np.pi or e < -np.pi):
        e = (e + np.pi) % (2.0 * np.pi) - np.pi
    return e


@njit(cache=True)
def _rollout_cost(x0, X, U, K, kff, alpha, Xref, Uref, off, w, c, dt, wrap, Xn, Un, Fx, Fu, derivs) -> float:
    """Forward pass: Xn, Un from x0 with u = clip(U + alpha kff + K (x - X)); returns the cost J.
    ``w`` (9,) = [q (4), r, qf (4)] (see :func:`weights`). With ``derivs`` also the step Jacobians along the
    new trajectory, Fx (n, 4, 4) and Fu (n, 4) (same states, bit for bit)."""
    W = np.empty((14, 4))
    n = Un.shape[0]
    M = Xref.shape[0]
    Mu = Uref.shape[0]
    tl = c[11]
    for j in range(4):
        Xn[0, j] = x0[j]
    J = 0.0
    for i in range(n):
        u = U[i] + alpha * kff[i]
        for j in range(4):
            u += K[i, j] * (Xn[i, j] - X[i, j])
        u = min(max(u, -tl), tl)
        Un[i] = u
        ti = min(off + i, M - 1)
        for j in range(4):
            e = _err(Xn[i, j], Xref[ti, j], j, wrap)
            J += w[j] * e * e
        du = u - Uref[min(off + i, Mu - 1)]
        J += w[4] * du * du
        if derivs:
            dynamics.rk4_step_derivatives(Xn[i], u, c, dt, Xn[i + 1], Fx[i], Fu[i], W)
        else:
            dynamics.rk4_step(Xn[i], u, c, dt, Xn[i + 1])
    ti = min(off + n, M - 1)
    for j in range(4):
        e = _err(Xn[n, j], Xref[ti, j], j, wrap)
        J += w[5 + j] * e * e
    return J


@njit(cache=True)
def _derivatives(X, U, c, dt, Fx, Fu) -> None:
    """Step Jacobians Fx (n, 4, 4), Fu (n, 4) along the trajectory (X, U)."""
    W = np.empty((14, 4))
    xn = np.empty(4)
    for i in range(U.shape[0]):
        dynamics.rk4_step_derivatives(X[i], U[i], c, dt, xn, Fx[i], Fu[i], W)


@njit(cache=True)
def _backward(X, U, Xref, Uref, off, w, c, Fxs, Fus, wrap, mu, K, kff):
    """Backward pass about (X, U) with its step Jacobians Fxs (n, 4, 4), Fus (n, 4); fills K, kff. Returns
    (ok, dV1, dV2), expected change alpha dV1 + alpha^2 dV2. ok is False when Q_uu + mu <= 0 somewhere (then
    mu must grow)."""
    n = U.shape[0]
    M = Xref.shape[0]
    Mu = Uref.shape[0]
    tl = c[11]
    Vx = np.empty(4)
    Vxx = np.empty((4, 4))
    Qx = np.empty(4)
    Qxx = np.empty((4, 4))
    Qux = np.empty(4)
    VF = np.empty((4, 4))
    VFu = np.empty(4)
    ti = min(off + n, M - 1)
    for a in range(4):
        Vx[a] = 2.0 * w[5 + a] * _err(X[n, a], Xref[ti, a], a, wrap)
        for b in range(4):
            Vxx[a, b] = 0.0
        Vxx[a, a] = 2.0 * w[5 + a]
    dV1 = 0.0
    dV2 = 0.0
    for i in range(n - 1, -1, -1):
        Fx = Fxs[i]
        Fu = Fus[i]
        ti = min(off + i, M - 1)
        # VF = Vxx Fx, VFu = Vxx Fu
        for a in range(4):
            s = 0.0
            for b in range(4):
                s += Vxx[a, b] * Fu[b]
            VFu[a] = s
            for b in range(4):
                s = 0.0
                for m in range(4):
                    s += Vxx[a, m] * Fx[m, b]
                VF[a, b] = s
        Qu = 2.0 * w[4] * (U[i] - Uref[min(off + i, Mu - 1)])
        Quu = 2.0 * w[4]
        for a in range(4):
            Qu += Fu[a] * Vx[a]
            Quu += Fu[a] * VFu[a]
        for a in range(4):
            s = 2.0 * w[a] * _err(X[i, a], Xref[ti, a], a, wrap)
            su = 0.0
            for m in range(4):
                s += Fx[m, a] * Vx[m]
                su += VFu[m] * Fx[m, a]
            Qx[a] = s
            Qux[a] = su
            for b in range(a, 4):
                s = 0.0
                for m in range(4):
                    s += Fx[m, a] * VF[m, b]
                Qxx[a, b] = s
            Qxx[a, a] += 2.0 * w[a]
        den = Quu + mu
        if not den > 0.0:
            return False, 0.0, 0.0
        k = -Qu / den
        clamped = False
        if U[i] + k > tl:
            k = tl - U[i]
            clamped = True
        elif U[i] + k < -tl:
            k = -tl - U[i]
            clamped = True
        kff[i] = k
        for a in range(4):
            K[i, a] = 0.0 if clamped else -Qux[a] / den
        dV1 += k * Qu
        dV2 += 0.5 * k * k * Quu
        for a in range(4):
            Ka = K[i, a]
            Vx[a] = Qx[a] + Ka * Quu * k + Ka * Qu + Qux[a] * k
            for b in range(a, 4):
                Kb = K[i, b]
                v = Qxx[a, b] + Ka * Quu * Kb + Ka * Qux[b] + Qux[a] * Kb
                Vxx[a, b] = v
                Vxx[b, a] = v
    return True, dV1, dV2


@njit(cache=True)
def ilqr(x0, U, Xref, Uref, off, w, c, dt, wrap, opts, alphas, X, K, kff, Fx, Fu, history):
    """Optimise the torques U (n,) in place from x0 (4,); X (n+1, 4), K (n, 4), kff (n,) are outputs, Fx
    (n, 4, 4) and Fu (n, 4) hold the step Jacobians about the trajectory of the last backward pass.

    ``w`` (9,) = [q (4), r, qf (4)] (:func:`weights`); ``opts`` (7,) = [max_iter, tol, mu0, mu_min, mu_max,
    mu_up, mu_down] (:func:`options`); ``alphas`` the line-search steps, tried in order; ``wrap`` wraps the
    angle errors; the plant ``c`` and step dt [s] as :mod:`controllers.ilqr.dynamics`.

    Targets: stage i uses Xref[min(off+i, M-1)], Uref[min(off+i, Mu-1)], the final knot Xref[min(off+n, M-1)].
    ``history`` (max_iter + 1,) receives the cost after each iteration (NaN beyond the last). K and kff are
    those of the last backward pass (about the trajectory before the last accepted step). Returns (J,
    iterations, status, mu); status as :data:`STATUS`.
    """
    max_iter = int(opts[0])
    tol, mu0, mu_min, mu_max, mu_up, mu_down = opts[1], opts[2], opts[3], opts[4], opts[5], opts[6]
    n = U.shape[0]
    tl = c[11]
    for i in range(n):
        U[i] = min(max(U[i], -tl), tl)
        kff[i] = 0.0
        for j in range(4):
            K[i, j] = 0.0
    Xn = np.empty_like(X)
    Un = np.empty_like(U)
    FxN = np.empty_like(Fx)
    FuN = np.empty_like(Fu)
    J = _rollout_cost(x0, X, U, K, kff, 0.0, Xref, Uref, off, w, c, dt, wrap, X, Un, Fx, Fu, True)
    for i in range(history.shape[0]):
        history[i] = np.nan
    history[0] = J
    mu = mu0
    status = 0
    it = 0
    while it < max_iter:
        ok, dV1, dV2 = _backward(X, U, Xref, Uref, off, w, c, Fx, Fu, wrap, mu, K, kff)
        if not ok:
            mu *= mu_up
            it += 1
            history[it] = J
            if mu > mu_max:
                status = 2
                break
            continue
        if -(dV1 + dV2) < tol:
            status = 1
            break
        accepted = False
        # the full step is usually accepted: its rollout also gives the Jacobians for the next backward pass
        first = it + 1 < max_iter
        for alpha in alphas:
            Jn = _rollout_cost(
                x0, X, U, K, kff, alpha, Xref, Uref, off, w, c, dt, wrap, Xn, Un, FxN, FuN, first
            )
            expected = -(alpha * dV1 + alpha * alpha * dV2)
            if Jn < J and J - Jn >= _ARMIJO * expected:
                accepted = True
                break
            first = False
        it += 1
        if accepted:
            X[:] = Xn
            U[:] = Un
            if first:
                Fx[:] = FxN
                Fu[:] = FuN
            elif it < max_iter:
                _derivatives(X, U, c, dt, Fx, Fu)
            J = Jn
            mu = max(mu * mu_down, mu_min)
        else:
            mu *= mu_up
            if mu > mu_max:
                history[it] = J
                status = 2
                break
        history[it] = J
    return J, it, status, mu


# ---------------------------------------------------------------------------------------------- Python API
@dataclasses.dataclass
class TrajoptResult:
    """A swing-up: T (N,) [s]; X (N, 4) knots; U (N-1,) active-joint torques [Nm]; K (N-1, 4) and k (N-1,) the
    iLQR feedback (u = U + K (x - X)); cost J; cost after each iteration ``history``; iteration count, status,
    wall time [s] of the optimisation (compilation excluded)."""

    T: np.ndarray
    X: np.ndarray
    U: np.ndarray
    K: np.ndarray
    k: np.ndarray
    cost: float
    history: np.ndarray
    iterations: int
    status: str
    wall_time: float
    active: int
    settings: dict[str, Any]


def default_settings(robot: str) -> dict[str, Any]:
    """Settings of the stored swing-ups (``data/trajopt.yml``: ``common`` merged with the robot's section)."""
    text = resources.files("controllers.ilqr").joinpath("data/trajopt.yml").read_text()
    raw = load_yaml(text, "controllers/ilqr/data/trajopt.yml")
    if robot not in raw:
        raise ValueError(f"no iLQR trajectory settings for robot '{robot}' (valid: pendubot, acrobot)")
    return {**raw["common"], **raw[robot]}


def weights(spec: dict[str, Any], n_knots: int) -> np.ndarray:
    """The weight vector (9,) = [q (4), r, qf (4)] of a weights dict (sCu, sCp [2], sCv [2], fCp [2],
    fCv [2]): q = [sCp, sCv] / (N - 1), r = sCu / (N - 1), qf = [fCp, fCv] for ``n_knots`` = N knots."""
    scale = 1.0 / (n_knots - 1)
    q = [float(v) * scale for v in (*spec["sCp"], *spec["sCv"])]
    qf = [float(v) for v in (*spec["fCp"], *spec["fCv"])]
    return np.array([*q, float(spec["sCu"]) * scale, *qf])


def options(
    max_iter: int, tol: float, mu0: float, mu_min: float, mu_max: float, mu_up: float, mu_down: float
):
    """The solver option vector (7,) of :func:`ilqr`."""
    return np.array([max_iter, tol, mu0, mu_min, mu_max, mu_up, mu_down], dtype=float)


def closed_loop(
    x0: np.ndarray,
    X: np.ndarray,
    U: np.ndarray,
    K: np.ndarray,
    c: np.ndarray,
    dt: float,
    k: np.ndarray | None = None,
    w: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Roll out u = clip(U + k + K (x - X)) from x0 about the trajectory X (n+1, 4), U (n,), K (n, 4) and
    k (n,) (default 0): returns (J, X_new (n+1, 4), U_new (n,)) with J the cost for weights ``w`` (9,)
    (default 0) and a fixed ``goal`` (4,) (default [pi, 0, 0, 0])."""
    n = len(U)
    Xn, Un = np.empty((n + 1, 4)), np.empty(n)
    k = np.zeros(n) if k is None else np.asarray(k, dtype=float)
    w = np.zeros(9) if w is None else np.asarray(w, dtype=float)
    g = np.array([[np.pi, 0.0, 0.0, 0.0]]) if goal is None else np.asarray(goal, dtype=float).reshape(1, 4)
    F = (np.empty((0, 4, 4)), np.empty((0, 4)))
    X, U, K = (np.ascontiguousarray(a, dtype=float) for a in (X, U, K))
    x0 = np.asarray(x0, dtype=float)
    J = _rollout_cost(x0, X, U, K, k, 1.0, g, np.zeros(1), 0, w, c, dt, False, Xn, Un, *F, False)
    return J, Xn, Un


def optimize(
    params: ModelParameters, settings: dict[str, Any], U0: np.ndarray | None = None
) -> TrajoptResult:
    """Swing-up trajectory for the plant ``params`` (its active joint) with ``settings`` (see
    ``data/trajopt.yml``: N, dt, x0, goal, torque_limit, seed, init_scale, sCu, sCp, sCv, fCp, fCv, max_iter,
    tol, mu0, mu_min, mu_max, mu_up, mu_down, n_alphas). Initial torques U0 (N-1,), default uniform in
    [0, init_scale) from ``numpy.random.default_rng(seed)``."""
    s = settings
    N = int(s["N"])
    dt = float(s["dt"])
    c = dynamics.pack(params, torque_limit=s.get("torque_limit"))
    w = weights(s, N)
    x0 = np.asarray(s["x0"], dtype=float).reshape(4)
    goal = np.asarray(s["goal"], dtype=float).reshape(1, 4)
    if U0 is None:
        U = np.random.default_rng(int(s["seed"])).uniform(0.0, float(s["init_scale"]), N - 1)
    else:
        U = np.array(U0, dtype=float).reshape(N - 1)
    max_iter = int(s["max_iter"])
    alphas = 0.5 ** np.arange(int(s["n_alphas"]), dtype=float)
    reg = [float(s[k]) for k in ("mu0", "mu_min", "mu_max", "mu_up", "mu_down")]
    X = np.empty((N, 4))
    K = np.empty((N - 1, 4))
    kff = np.empty(N - 1)
    Fx = np.empty((N - 1, 4, 4))
    Fu = np.empty((N - 1, 4))
    history = np.empty(max_iter + 1)
    zero = np.zeros(1)
    out = (X, K, kff, Fx, Fu, history)
    # compile (or load from the numba cache) outside the timed region: a 0-iteration call is one rollout
    ilqr(x0, U.copy(), goal, zero, 0, w, c, dt, False, options(0, 1.0, *reg), alphas, *out)
    start = time.perf_counter()
    opts = options(max_iter, float(s["tol"]), *reg)
    J, it, status, mu = ilqr(x0, U, goal, zero, 0, w, c, dt, False, opts, alphas, *out)
    # gains about the returned trajectory (one more backward pass, no step)
    _derivatives(X, U, c, dt, Fx, Fu)
    ok, _, _ = _backward(X, U, goal, zero, 0, w, c, Fx, Fu, False, reg[1], K, kff)
    if not ok:
        _backward(X, U, goal, zero, 0, w, c, Fx, Fu, False, mu, K, kff)
    wall = time.perf_counter() - start
    return TrajoptResult(
        T=dt * np.arange(N),
        X=X,
        U=U,
        K=K,
        k=kff,
        cost=float(J),
        history=history[: it + 1].copy(),
        iterations=int(it),
        status=STATUS[int(status)],
        wall_time=wall,
        active=int(c[10]),
        settings=dict(s),
    )
