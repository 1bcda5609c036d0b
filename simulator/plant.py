"""Double-pendulum plant: the manipulator equation M(q) q'' + C(q, q') q' - G(q) + F(q') - B u = 0.

Coordinates (reference "UnderactuatedLecture" convention): state x = [q1, q2, q1', q2'] in rad and rad/s; q1 is the
absolute angle of link 1 from the hanging-down direction, q2 the angle of link 2 relative to link 1. x = 0 hangs
straight down; the goal is [pi, 0, 0, 0]. Torques u = [u1, u2] in Nm.

Every function is vectorised over leading batch axes: states ``[..., 4]``, torques ``[..., 2]``; parameters may be
a :class:`~simulator.parameters.ModelParameters` or a :class:`PlantConstants` whose entries are arrays broadcasting
against the batch shape (one plant per run in the model sweeps, see :func:`constants`). The same formulas serve
numpy arrays and torch tensors (differentiable; used by MC-PILCO's prior mean): the array module is picked from
the type of the state.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from simulator.parameters import ModelParameters


class PlantConstants(NamedTuple):
    """Parameter combinations used by the dynamics; each a float or an array of per-run values ``[n]``."""

    m11: Any  # I1 + I2 + m2 l1^2 + gr^2 Ir + Ir   (constant part of M11)
    m12: Any  # I2 - gr Ir                          (constant part of M12)
    m22: Any  # I2 + gr^2 Ir
    h: Any  # m2 l1 r2
    g1: Any  # m1 g r1 + m2 g l1
    g2: Any  # m2 g r2
    b1: Any
    b2: Any
    cf1: Any
    cf2: Any
    act1: Any  # actuator selection diag(B)
    act2: Any
    l1: Any
    l2: Any
    # for energy
    m1gr1: Any
    m2g: Any
    m2gl1: Any
    r2: Any


def constants(params: ModelParameters | Sequence[ModelParameters] | PlantConstants) -> PlantConstants:
    """Constants of one plant (floats) or of several (numpy arrays ``[n]``, one entry per run)."""
    if isinstance(params, PlantConstants):
        return params
    if isinstance(params, ModelParameters):
        return _constants_one(params)
    rows = [_constants_one(p) for p in params]
    return PlantConstants(*(np.array(col, dtype=float) for col in zip(*rows)))


def _constants_one(p: ModelParameters) -> PlantConstants:
    act1, act2 = p.actuation
    return PlantConstants(
        m11=p.I1 + p.I2 + p.m2 * p.l1**2 + p.gr**2 * p.Ir + p.Ir,
        m12=p.I2 - p.gr * p.Ir,
        m22=p.I2 + p.gr**2 * p.Ir,
        h=p.m2 * p.l1 * p.r2,
        g1=p.m1 * p.g * p.r1 + p.m2 * p.g * p.l1,
        g2=p.m2 * p.g * p.r2,
        b1=p.b1,
        b2=p.b2,
        cf1=p.cf1,
        cf2=p.cf2,
        act1=act1,
        act2=act2,
        l1=p.l1,
        l2=p.l2,
        m1gr1=p.m1 * p.g * p.r1,
        m2g=p.m2 * p.g,
        m2gl1=p.m2 * p.g * p.l1,
        r2=p.r2,
    )


def _xp(x: Any) -> Any:
    """numpy or torch, from the type of ``x`` (torch is only imported when a tensor is passed)."""
    if type(x).__module__.startswith("torch"):
        import torch

        return torch
    return np


# ---------------------------------------------------------------------------------------------- component form
def accelerations(q1, q2, qd1, qd2, u1, u2, c: PlantConstants, xp=np):
    """Joint accelerations (q1'', q2'') [rad/s^2] from components; the hot path of the simulator.

    q'' = M^-1 (G + B u - C q' - F), with the 2x2 inverse written out. Arguments broadcast elementwise.
    """
    s2 = xp.sin(q2)
    c2 = xp.cos(q2)
    hc2 = c.h * c2
    hs2 = c.h * s2
    m11 = c.m11 + 2.0 * hc2
    m12 = c.m12 + hc2
    m22 = c.m22
    s12 = xp.sin(q1 + q2)
    # force = G + B u - C q' - F
    f1 = (
        -c.g1 * xp.sin(q1)
        - c.g2 * s12
        + c.act1 * u1
        + 2.0 * hs2 * qd2 * qd1
        + hs2 * qd2 * qd2
        - c.b1 * qd1
        - c.cf1 * xp.arctan(100.0 * qd1)
    )
    f2 = -c.g2 * s12 + c.act2 * u2 - hs2 * qd1 * qd1 - c.b2 * qd2 - c.cf2 * xp.arctan(100.0 * qd2)
    det = m11 * m22 - m12 * m12
    return (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det


# ---------------------------------------------------------------------------------------------- array API
def mass_matrix(x, params) -> Any:
    """M(q), shape [..., 2, 2] [kg m^2]. Symmetric positive definite."""
    c = constants(params)
    xp = _xp(x)
    hc2 = c.h * xp.cos(x[..., 1])
    m11 = c.m11 + 2.0 * hc2
    m12 = c.m12 + hc2
    m22 = c.m22 + 0.0 * hc2
    return xp.stack([xp.stack([m11, m12], -1), xp.stack([m12, m22], -1)], -2)


def coriolis_matrix(x, params) -> Any:
    """C(q, q'), shape [..., 2, 2]: C = [[-2 h s2 q2', -h s2 q2'], [h s2 q1', 0]], h = m2 l1 r2."""
    c = constants(params)
    xp = _xp(x)
    hs2 = c.h * xp.sin(x[..., 1])
    qd1, qd2 = x[..., 2], x[..., 3]
    zero = 0.0 * hs2 * qd1
    return xp.stack([xp.stack([-2.0 * hs2 * qd2, -hs2 * qd2], -1), xp.stack([hs2 * qd1, zero], -1)], -2)


def gravity_vector(x, params) -> Any:
    """G(q), shape [..., 2] [Nm] (enters as + G on the right-hand side)."""
    c = constants(params)
    xp = _xp(x)
    s12 = xp.sin(x[..., 0] + x[..., 1])
    return xp.stack([-c.g1 * xp.sin(x[..., 0]) - c.g2 * s12, -c.g2 * s12], -1)


def friction_vector(x, params) -> Any:
    """F(q') = b q' + cf arctan(100 q'), shape [..., 2] [Nm] (the reference's smoothed Coulomb friction)."""
    c = constants(params)
    xp = _xp(x)
    qd1, qd2 = x[..., 2], x[..., 3]
    return xp.stack(
        [c.b1 * qd1 + c.cf1 * xp.arctan(100.0 * qd1), c.b2 * qd2 + c.cf2 * xp.arctan(100.0 * qd2)], -1
    )


def forward_dynamics(x, u, params) -> Any:
    """Joint accelerations q'' [..., 2] for states x [..., 4] and torques u [..., 2]."""
    c = constants(params)
    xp = _xp(x)
    a1, a2 = accelerations(x[..., 0], x[..., 1], x[..., 2], x[..., 3], u[..., 0], u[..., 1], c, xp)
    return xp.stack([a1, a2], -1)


def rhs(x, u, params) -> Any:
    """State derivative f(x, u) = [q', q''], shape [..., 4]."""
    c = constants(params)
    xp = _xp(x)
    a1, a2 = accelerations(x[..., 0], x[..., 1], x[..., 2], x[..., 3], u[..., 0], u[..., 1], c, xp)
    return xp.stack([x[..., 2], x[..., 3], a1, a2], -1)


def forward_kinematics(x, params) -> tuple[Any, Any]:
    """(elbow, end effector) positions, each [..., 2] = (horizontal, vertical) [m]; origin at the shoulder, y up."""
    c = constants(params)
    xp = _xp(x)
    q1, q12 = x[..., 0], x[..., 0] + x[..., 1]
    elbow = xp.stack([c.l1 * xp.sin(q1), -c.l1 * xp.cos(q1)], -1)
    ee = xp.stack([elbow[..., 0] + c.l2 * xp.sin(q12), elbow[..., 1] - c.l2 * xp.cos(q12)], -1)
    return elbow, ee


def end_effector_height(x, params) -> Any:
    """h = -l1 cos q1 - l2 cos(q1 + q2) [m]; at most l1 + l2 (upright)."""
    c = constants(params)
    xp = _xp(x)
    return -c.l1 * xp.cos(x[..., 0]) - c.l2 * xp.cos(x[..., 0] + x[..., 1])


def kinetic_energy(x, params) -> Any:
    """E_kin = 1/2 q'^T M(q) q' [J] (the Python reference plant's definition; M includes the motor inertia)."""
    c = constants(params)
    xp = _xp(x)
    hc2 = c.h * xp.cos(x[..., 1])
    qd1, qd2 = x[..., 2], x[..., 3]
    return 0.5 * ((c.m11 + 2.0 * hc2) * qd1 * qd1 + 2.0 * (c.m12 + hc2) * qd1 * qd2 + c.m22 * qd2 * qd2)


def potential_energy(x, params) -> Any:
    """E_pot = -m1 g r1 cos q1 - m2 g (l1 cos q1 + r2 cos(q1 + q2)) [J], zero level at the shoulder."""
    c = constants(params)
    xp = _xp(x)
    return -c.m1gr1 * xp.cos(x[..., 0]) - c.m2gl1 * xp.cos(x[..., 0]) - c.m2g * c.r2 * xp.cos(x[..., 0] + x[..., 1])


def total_energy(x, params) -> Any:
    """E = E_kin + E_pot [J]."""
    return kinetic_energy(x, params) + potential_energy(x, params)


def linear_matrices(x, u, params) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians of f(x, u) = [q', q'']: A = df/dx [..., 4, 4] and B = df/du [..., 4, 2] (numpy).

    Exact also with motor inertia (dM/dq2 does not involve Ir). ``(I + dt A, dt B)`` is the reference's Euler
    discretisation (:func:`linear_matrices_discrete`).
    """
    c = constants(params)
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    q1, q2, qd1, qd2 = (x[..., i] for i in range(4))
    u1, u2 = u[..., 0], u[..., 1]
    s2, c2 = np.sin(q2), np.cos(q2)
    c12 = np.cos(q1 + q2)
    h = c.h
    m11 = c.m11 + 2.0 * h * c2
    m12 = c.m12 + h * c2
    m22 = c.m22 + 0.0 * c2
    det = m11 * m22 - m12 * m12
    i11, i12, i22 = m22 / det, -m12 / det, m11 / det  # M^-1
    a1, a2 = accelerations(q1, q2, qd1, qd2, u1, u2, c)
    # v = G + B u - C q' - F and its partial derivatives
    dv1_dq1 = -c.g1 * np.cos(q1) - c.g2 * c12
    dv1_dq2 = -c.g2 * c12 + 2.0 * h * c2 * qd1 * qd2 + h * c2 * qd2 * qd2
    dv2_dq1 = -c.g2 * c12
    dv2_dq2 = -c.g2 * c12 - h * c2 * qd1 * qd1
    dv1_dqd1 = 2.0 * h * s2 * qd2 - (c.b1 + c.cf1 * 100.0 / (1.0 + (100.0 * qd1) ** 2))
    dv1_dqd2 = 2.0 * h * s2 * qd1 + 2.0 * h * s2 * qd2
    dv2_dqd1 = -2.0 * h * s2 * qd1
    dv2_dqd2 = -(c.b2 + c.cf2 * 100.0 / (1.0 + (100.0 * qd2) ** 2)) + 0.0 * qd1
    # d(M^-1 v)/dq2 = M^-1 (dv/dq2 - dM/dq2 q''), dM11/dq2 = -2 h s2, dM12/dq2 = -h s2, dM22/dq2 = 0
    w1 = dv1_dq2 - (-2.0 * h * s2 * a1 - h * s2 * a2)
    w2 = dv2_dq2 - (-h * s2 * a1)
    shape = np.broadcast(q1, c.h).shape
    A = np.zeros(shape + (4, 4))
    A[..., 0, 2] = 1.0
    A[..., 1, 3] = 1.0
    A[..., 2, 0] = i11 * dv1_dq1 + i12 * dv2_dq1
    A[..., 3, 0] = i12 * dv1_dq1 + i22 * dv2_dq1
    A[..., 2, 1] = i11 * w1 + i12 * w2
    A[..., 3, 1] = i12 * w1 + i22 * w2
    A[..., 2, 2] = i11 * dv1_dqd1 + i12 * dv2_dqd1
    A[..., 3, 2] = i12 * dv1_dqd1 + i22 * dv2_dqd1
    A[..., 2, 3] = i11 * dv1_dqd2 + i12 * dv2_dqd2
    A[..., 3, 3] = i12 * dv1_dqd2 + i22 * dv2_dqd2
    B = np.zeros(shape + (4, 2))
    B[..., 2, 0] = i11 * c.act1
    B[..., 3, 0] = i12 * c.act1
    B[..., 2, 1] = i12 * c.act2
    B[..., 3, 1] = i22 * c.act2
    return A, B


def linear_matrices_discrete(x, u, params, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Euler discretisation (I + dt A, dt B) of :func:`linear_matrices`, as the reference uses for TVLQR."""
    A, B = linear_matrices(x, u, params)
    return np.eye(4) + dt * A, dt * B
