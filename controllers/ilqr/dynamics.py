"""Scalar, numba-compiled double-pendulum dynamics for iLQR: continuous f(x, u), one RK4 step and its exact
derivatives.

Same equations of motion as :mod:`simulator.plant` (M q'' + C q' - G + F - B u = 0, friction
F = b q' + cf arctan(100 q'), motor inertia Ir with gear ratio gr in M), written for one state at a time so
the iLQR loops (which cannot be vectorised over knots) run compiled. One actuator is active (n_u = 1): joint 1
for the pendubot, joint 2 for the acrobot; ``u`` is that joint's torque [Nm].

The plant is a float64 vector ``c`` (:func:`pack`), entries :data:`C_FIELDS`: the
:class:`simulator.plant.PlantConstants` combinations, the active joint (0 or 1) and its torque limit [Nm].

Discrete dynamics: ``x_{k+1} = F(x_k, u_k) = RK4(f, x_k, clip(u_k, -tl, tl), dt)`` with the torque held over
the step (the simulator's zero-order hold). :func:`rk4_step_derivatives` returns the exact Jacobians
dF/dx (4, 4) and dF/du (4,) by the chain rule through the four RK4 stages (not the reference C++'s
stage-averaged approximation); dF/du is 0 where the clip saturates (strictly outside the limits).
"""

from __future__ import annotations

import numpy as np

from simulator import plant
from simulator.jit import njit
from simulator.parameters import ModelParameters

#: names of the entries of the packed plant vector ``c``
C_FIELDS = ("m11", "m12", "m22", "h", "g1", "g2", "b1", "b2", "cf1", "cf2", "active", "tl")
_M11, _M12, _M22, _H, _G1, _G2, _B1, _B2, _CF1, _CF2, _ACT, _TL = range(len(C_FIELDS))


def active_joint(params: ModelParameters) -> int:
    """Index of the single actuated joint: 0 (pendubot) or 1 (acrobot). Raises ValueError for a fully actuated
    plant (the iLQR here has n_u = 1)."""
    act = params.actuation
    if act == (1.0, 0.0):
        return 0
    if act == (0.0, 1.0):
        return 1
    raise ValueError(f"iLQR needs exactly one actuated joint, got actuation {act}")


def pack(params: ModelParameters, torque_limit: float | None = None) -> np.ndarray:
    """The plant vector ``c`` (len(C_FIELDS),) for ``params``; ``torque_limit`` [Nm] overrides the active
    joint's."""
    pc = plant.constants(params)
    j = active_joint(params)
    tl = params.torque_limit[j] if torque_limit is None else float(torque_limit)
    return np.array(
        [pc.m11, pc.m12, pc.m22, pc.h, pc.g1, pc.g2, pc.b1, pc.b2, pc.cf1, pc.cf2, float(j), tl], dtype=float
    )


@njit(cache=True)
def clip_torque(u: float, c: np.ndarray) -> float:
    """u clipped to [-tl, tl]."""
    tl = c[_TL]
    return min(max(u, -tl), tl)


@njit(cache=True)
def _forces(q1: float, q2: float, qd1: float, qd2: float, u: float, c: np.ndarray):
    """Shared terms of :func:`accelerations` and :func:`acceleration_jacobian` (one code path, so both give
    bit-identical accelerations): (s1, c1, s2, c2, s12, c12, v1, v2, m11, m12, 1 / det M) with
    v = G + B u - C q' - F."""
    h = c[_H]
    s1 = np.sin(q1)
    c1 = np.cos(q1)
    s2 = np.sin(q2)
    c2 = np.cos(q2)
    s12 = s1 * c2 + c1 * s2  # sin(q1 + q2), cos(q1 + q2) by the addition theorems: 4 trig calls, not 6
    c12 = c1 * c2 - s1 * s2
    hc2 = h * c2
    hs2 = h * s2
    m11 = c[_M11] + 2.0 * hc2
    m12 = c[_M12] + hc2
    v1 = -c[_G1] * s1 - c[_G2] * s12 + 2.0 * hs2 * qd2 * qd1 + hs2 * qd2 * qd2 - c[_B1] * qd1
    v2 = -c[_G2] * s12 - hs2 * qd1 * qd1 - c[_B2] * qd2
    if c[_CF1] != 0.0:
        v1 -= c[_CF1] * np.arctan(100.0 * qd1)
    if c[_CF2] != 0.0:
        v2 -= c[_CF2] * np.arctan(100.0 * qd2)
    if c[_ACT] == 0.0:
        v1 += u
    else:
        v2 += u
    inv_det = 1.0 / (m11 * c[_M22] - m12 * m12)
    return s1, c1, s2, c2, s12, c12, v1, v2, m11, m12, inv_det


@njit(cache=True)
def accelerations(
    q1: float, q2: float, qd1: float, qd2: float, u: float, c: np.ndarray
) -> tuple[float, float]:
    """(q1'', q2'') [rad/s^2] = M^-1 (G + B u - C q' - F) for the active joint's torque u [Nm] (not
    clipped)."""
    _, _, _, _, _, _, v1, v2, m11, m12, inv_det = _forces(q1, q2, qd1, qd2, u, c)
    return (c[_M22] * v1 - m12 * v2) * inv_det, (m11 * v2 - m12 * v1) * inv_det


@njit(cache=True)
def rhs(x: np.ndarray, u: float, c: np.ndarray, out: np.ndarray) -> None:
    """out[:] = f(x, u) = [q', q''] for one state x (4,) and the active joint's torque u [Nm] (not
    clipped)."""
    a1, a2 = accelerations(x[0], x[1], x[2], x[3], u, c)
    out[0] = x[2]
    out[1] = x[3]
    out[2] = a1
    out[3] = a2


@njit(cache=True)
def acceleration_jacobian(q1: float, q2: float, qd1: float, qd2: float, u: float, c: np.ndarray):
    """Accelerations and their derivatives at one point: a tuple (a1, a2, J, ju) with J = (da1/dx,
    da2/dx), each a 4-tuple over x = (q1, q2, q1', q2'), and ju = (da1/du, da2/du). (The position rows of
    df/dx are [0 0 1 0; 0 0 0 1] and of df/du zero.)"""
    _, c1, s2, c2, _, c12, v1, v2, m11, m12, inv_det = _forces(q1, q2, qd1, qd2, u, c)
    h = c[_H]
    hc2 = h * c2
    hs2 = h * s2
    m22 = c[_M22]
    a1 = (m22 * v1 - m12 * v2) * inv_det
    a2 = (m11 * v2 - m12 * v1) * inv_det
    # partial derivatives of v = G + B u - C q' - F
    dv1_dq1 = -c[_G1] * c1 - c[_G2] * c12
    dv1_dq2 = -c[_G2] * c12 + 2.0 * hc2 * qd1 * qd2 + hc2 * qd2 * qd2
    dv2_dq1 = -c[_G2] * c12
    dv2_dq2 = -c[_G2] * c12 - hc2 * qd1 * qd1
    dv1_dqd1 = 2.0 * hs2 * qd2 - c[_B1]
    dv1_dqd2 = 2.0 * hs2 * qd1 + 2.0 * hs2 * qd2
    dv2_dqd1 = -2.0 * hs2 * qd1
    dv2_dqd2 = -c[_B2]
    if c[_CF1] != 0.0:
        w = 100.0 * qd1
        dv1_dqd1 -= c[_CF1] * 100.0 / (1.0 + w * w)
    if c[_CF2] != 0.0:
        w = 100.0 * qd2
        dv2_dqd2 -= c[_CF2] * 100.0 / (1.0 + w * w)
    i11 = m22 * inv_det
    i12 = -m12 * inv_det
    i22 = m11 * inv_det
    # d(M^-1 v)/dq2 = M^-1 (dv/dq2 - dM/dq2 q''), dM11/dq2 = -2 h s2, dM12/dq2 = -h s2, dM22/dq2 = 0
    w1 = dv1_dq2 + 2.0 * hs2 * a1 + hs2 * a2
    w2 = dv2_dq2 + hs2 * a1
    J1 = (
        i11 * dv1_dq1 + i12 * dv2_dq1,
        i11 * w1 + i12 * w2,
        i11 * dv1_dqd1 + i12 * dv2_dqd1,
        i11 * dv1_dqd2 + i12 * dv2_dqd2,
    )
    J2 = (
        i12 * dv1_dq1 + i22 * dv2_dq1,
        i12 * w1 + i22 * w2,
        i12 * dv1_dqd1 + i22 * dv2_dqd1,
        i12 * dv1_dqd2 + i22 * dv2_dqd2,
    )
    ju = (i11, i12) if c[_ACT] == 0.0 else (i12, i22)
    return a1, a2, (J1, J2), ju


@njit(cache=True)
def rk4_step(x: np.ndarray, u: float, c: np.ndarray, dt: float, out: np.ndarray) -> None:
    """out[:] = one RK4 step of dt [s] from x (4,) with the torque clip(u, -tl, tl) held (out may alias x)."""
    uc = clip_torque(u, c)
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    hdt = 0.5 * dt
    a1, a2 = accelerations(q1, q2, w1, w2, uc, c)
    p1, p2 = w1 + hdt * a1, w2 + hdt * a2
    b1, b2 = accelerations(q1 + hdt * w1, q2 + hdt * w2, p1, p2, uc, c)
    r1, r2 = w1 + hdt * b1, w2 + hdt * b2
    e1, e2 = accelerations(q1 + hdt * p1, q2 + hdt * p2, r1, r2, uc, c)
    t1, t2 = w1 + dt * e1, w2 + dt * e2
    g1, g2 = accelerations(q1 + dt * r1, q2 + dt * r2, t1, t2, uc, c)
    # x + dt (k1 + 2 (k2 + k3) + k4) / 6, summed in the simulator's order
    s0 = w1 + 2.0 * (p1 + r1)
    s1 = w2 + 2.0 * (p2 + r2)
    s2 = a1 + 2.0 * (b1 + e1)
    s3 = a2 + 2.0 * (b2 + e2)
    out[0] = q1 + dt * ((s0 + t1) / 6.0)
    out[1] = q2 + dt * ((s1 + t2) / 6.0)
    out[2] = w1 + dt * ((s2 + g1) / 6.0)
    out[3] = w2 + dt * ((s3 + g2) / 6.0)


@njit(cache=True)
def rk4_step_derivatives(
    x: np.ndarray,
    u: float,
    c: np.ndarray,
    dt: float,
    xn: np.ndarray,
    Fx: np.ndarray,
    Fu: np.ndarray,
    W: np.ndarray,
) -> None:
    """One :func:`rk4_step` (xn (4,), bit-identical to it; may not alias x) and its exact Jacobians
    Fx (4, 4) = dx_{k+1}/dx_k and Fu (4,) = dx_{k+1}/du_k.

    Chain rule through the stages k_s = f(x_s, u), x_s = x + a_s dt k_{s-1}, a = (0, 1/2, 1/2, 1):
    dk_s/dx = A(x_s) (I + a_s dt dk_{s-1}/dx), dk_s/du = A(x_s) a_s dt dk_{s-1}/du + B(x_s). Fu = 0 where the
    clip saturates (|u| > tl). ``W`` (14, 4) is scratch.
    """
    uc = clip_torque(u, c)
    gain_u = 1.0 if uc == u else 0.0
    D = W[0:4]  # dx_s/dx of the current stage point
    Kx = W[4:8]  # dk_s/dx
    d = W[8]  # dx_s/du
    ku = W[9]  # dk_s/du
    k = W[10:14]  # k[s] = slope of stage s
    for i in range(4):
        for j in range(4):
            Fx[i, j] = 0.0
            D[i, j] = 0.0
        D[i, i] = 1.0
        Fu[i] = 0.0
        d[i] = 0.0
    xs0, xs1, xs2, xs3 = x[0], x[1], x[2], x[3]
    for s in range(4):
        a1, a2, J, ju = acceleration_jacobian(xs0, xs1, xs2, xs3, uc, c)
        k[s, 0] = xs2
        k[s, 1] = xs3
        k[s, 2] = a1
        k[s, 3] = a2
        J1, J2 = J
        # dk/dx = A D with A = [[0 0 1 0], [0 0 0 1], J1, J2]
        for j in range(4):
            Kx[0, j] = D[2, j]
            Kx[1, j] = D[3, j]
            Kx[2, j] = J1[0] * D[0, j] + J1[1] * D[1, j] + J1[2] * D[2, j] + J1[3] * D[3, j]
            Kx[3, j] = J2[0] * D[0, j] + J2[1] * D[1, j] + J2[2] * D[2, j] + J2[3] * D[3, j]
        ku[0] = d[2]
        ku[1] = d[3]
        ku[2] = J1[0] * d[0] + J1[1] * d[1] + J1[2] * d[2] + J1[3] * d[3] + ju[0]
        ku[3] = J2[0] * d[0] + J2[1] * d[1] + J2[2] * d[2] + J2[3] * d[3] + ju[1]
        w = 1.0 if (s == 0 or s == 3) else 2.0
        for i in range(4):
            for j in range(4):
                Fx[i, j] += w * Kx[i, j]
            Fu[i] += w * ku[i]
        if s < 3:
            a = 0.5 * dt if s < 2 else dt
            xs0 = x[0] + a * k[s, 0]
            xs1 = x[1] + a * k[s, 1]
            xs2 = x[2] + a * a1
            xs3 = x[3] + a * a2
            for i in range(4):
                for j in range(4):
                    D[i, j] = a * Kx[i, j]
                D[i, i] += 1.0
                d[i] = a * ku[i]
    for i in range(4):
        # x + dt (k1 + 2 (k2 + k3) + k4) / 6 in the order of rk4_step
        xn[i] = x[i] + dt * (((k[0, i] + 2.0 * (k[1, i] + k[2, i])) + k[3, i]) / 6.0)
        for j in range(4):
            Fx[i, j] *= dt / 6.0
        Fx[i, i] += 1.0
        Fu[i] *= gain_u * dt / 6.0


@njit(cache=True)
def rollout(x0: np.ndarray, U: np.ndarray, c: np.ndarray, dt: float) -> np.ndarray:
    """States X (len(U) + 1, 4) from x0 (4,) under the torques U (n,) [Nm] (clipped in every step)."""
    n = U.shape[0]
    X = np.empty((n + 1, 4))
    X[0] = x0
    for i in range(n):
        rk4_step(X[i], U[i], c, dt, X[i + 1])
    return X
