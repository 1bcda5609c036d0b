"""The MC-PILCO deployment's compiled row loops (numba, :mod:`simulator.jit`), called by the deployment's controllers:

* the policy's hold (:class:`~controllers.mcpilco.deployment.hold.PolicyController`): :func:`hold_tick`,
  :func:`hold_output`, :func:`ramp_output`;
* the energy brake (:class:`~controllers.mcpilco.deployment.brake.EnergyBrake`): :func:`brake_rows`;
* the fused step (:class:`~controllers.mcpilco.deployment.fused.FusedDeployment`): :func:`switch_and_tick`,
  :func:`step_output`;
* the LQR's lead (:mod:`controllers.mcpilco.deployment.lead`): :func:`lead_rows`;
* the delay compensation (:mod:`controllers.mcpilco.deployment.delay`): :func:`delay_rows`, :func:`delay_record`.

Each is the arithmetic of the composed form's numpy code, operation for operation (tests/test_mcpilco_fused.py,
tests/test_kernels.py).
"""

from __future__ import annotations

import numpy as np

from controllers.lqr import _lqr_torques
from controllers.rate_limit import limit_step
from controllers.switching import region_value
from simulator.jit import njit
from simulator.kernels import _acc, _clip


@njit(cache=True)
def hold_tick(count, hold, use, new):
    """The 50 Hz clock of :class:`controllers.mcpilco.deployment.deploy.PolicyController`: new[r] = use[r] and
    count[r] % hold == 0, then count[r] += 1 where use[r]; returns whether any run needs a new action."""
    anynew = False
    for r in range(count.shape[0]):
        new[r] = use[r] and count[r] % hold == 0
        anynew = anynew or new[r]
        if use[r]:
            count[r] += 1
    return anynew


@njit(cache=True)
def hold_output(held, use, joint, out):
    """out [n, 2]: the held torque on ``joint`` where use[r], 0.0 elsewhere."""
    for r in range(held.shape[0]):
        out[r, 0] = 0.0
        out[r, 1] = 0.0
        out[r, joint] = held[r] if use[r] else 0.0


@njit(cache=True)
def ramp_output(prev, held, count, hold, use, joint, out):
    """out [n, 2] of the first-order hold: on ``joint`` where use[r], (1 - a) prev[r] + a held[r] with
    a = (j + 1) / hold and j = (count[r] - 1) % hold the sub-step of the period (count already advanced by
    :func:`hold_tick`; a = 1 gives held[r] exactly); 0.0 elsewhere."""
    for r in range(held.shape[0]):
        out[r, 0] = 0.0
        out[r, 1] = 0.0
        if use[r]:
            j = (count[r] - 1) % hold
            a = (j + 1) / hold
            out[r, joint] = (1.0 - a) * prev[r] + a * held[r]


@njit(cache=True)
def brake_rows(X, c, e_top, margin, torque, joint, u):
    """:class:`controllers.mcpilco.deployment.deploy.EnergyBrake` after the policy: u[r] = -torque * sign(X[r, 2 + joint])
    where E(X[r]) - e_top > margin, with E = ``plant.kinetic_energy + plant.potential_energy`` written out in their
    order of operations. ``c``: [m11, m12, m22, h, m1gr1, m2gl1, m2g * r2] of the plant."""
    m11, m12, m22, h, m1gr1, m2gl1, m2gr2 = c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    for r in range(X.shape[0]):
        q1, q2, qd1, qd2 = X[r, 0], X[r, 1], X[r, 2], X[r, 3]
        hc2 = h * np.cos(q2)
        kin = 0.5 * ((m11 + 2.0 * hc2) * qd1 * qd1 + 2.0 * (m12 + hc2) * qd1 * qd2 + m22 * qd2 * qd2)
        c1 = np.cos(q1)
        pot = -m1gr1 * c1 - m2gl1 * c1 - m2gr2 * np.cos(q1 + q2)
        if (kin + pot) - e_top > margin:
            v = X[r, 2 + joint]
            s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else (0.0 if v == 0.0 else v))  # np.sign, NaN kept
            u[r] = -torque * s


@njit(cache=True)
def switch_and_tick(X, use, has_lqr, on2, times, t, S, goal, rho, back_dist, back_level, count, hold, ramp,
                    held, prev, new):
    """Flags, switch times, clock: the composed ``SwitchingController.get_control_batch`` before its calls and
    ``PolicyController``'s ``hold_tick`` (new = used, off the LQR and count % hold == 0; count += 1 there).
    ``back_dist`` / ``back_level`` < 0: that switch back is off. Returns whether any row needs a new command."""
    two_pi = 2.0 * np.pi
    anynew = False
    for r in range(X.shape[0]):
        new[r] = False
        if not use[r]:
            continue
        if has_lqr:
            if not on2[r]:
                if region_value(X[r, 0], X[r, 1], X[r, 2], X[r, 3], S, goal) < rho:
                    if np.isnan(times[r]):
                        times[r] = t
                    on2[r] = True
            else:
                back = False
                if back_dist >= 0.0:
                    back = abs(np.mod(X[r, 0], two_pi) - np.pi) > back_dist
                if back_level >= 0.0:
                    back = back or not region_value(X[r, 0], X[r, 1], X[r, 2], X[r, 3], S, goal) < back_level
                if back:
                    on2[r] = False
            if on2[r]:
                continue
        if count[r] % hold == 0:
            new[r] = True
            anynew = True
            if ramp:
                prev[r] = held[r]
        count[r] += 1
    return anynew


@njit(cache=True)
def lead_rows(X, rows, v_prev, has_prev, h, lead, out):
    """:func:`controllers.mcpilco.deployment.lead.lead_states`' rows: on ``rows`` the state ``lead`` s ahead (a from the
    velocities of the previous call, ``h`` s before, where that row was on it; else 0), elsewhere X; then the rows'
    velocities become ``v_prev`` and ``rows`` becomes ``has_prev``."""
    half = 0.5 * lead
    for r in range(X.shape[0]):
        for j in range(4):
            out[r, j] = X[r, j]
        if rows[r]:
            for j in range(2):
                v = X[r, 2 + j]
                a = 0.0
                if h > 0.0 and has_prev[r]:
                    a = (v - v_prev[r, j]) / h
                out[r, j] = X[r, j] + (lead * v + half * lead * a)
                out[r, 2 + j] = v + lead * a
                v_prev[r, j] = v
        has_prev[r] = rows[r]


@njit(cache=True, inline="always")
def _acc_arctan(q1, q2, qd1, qd2, u1, u2, C):
    """The plant's accelerations (``simulator.kernels._acc``, one plant in column 0 of C) with the Coulomb products
    from numba's arctan (for cf = 0 the signed zeros of the simulator's frictionless step)."""
    fr1 = C[8, 0] * np.arctan(100.0 * qd1)
    fr2 = C[9, 0] * np.arctan(100.0 * qd2)
    return _acc(q1, q2, qd1, qd2, u1, u2, C, 0, fr1, fr2)


@njit(cache=True)
def delay_rows(X, use, h, q0, steps, first_u, k, n_hist, kmax, hist, C, out):
    """:mod:`controllers.mcpilco.deployment.delay`'s step before the controller: per used row the delay's identification
    (``k`` < 0: not yet; the first change of the measured positions from the row's first ones, ``steps`` calls in,
    after its first non-zero torque at call ``first_u``: k = steps - 1 - first_u, 0 beyond ``kmax`` or without a
    torque before), then ``out`` = X, or on rows with k > 0 and k recorded torques (``n_hist``) X integrated k RK4
    steps of ``h`` s with the torques of the last k calls (``hist``, a ring of kmax + 1 per row) on the plant C."""
    H = hist.shape[1]
    for r in range(X.shape[0]):
        for j in range(4):
            out[r, j] = X[r, j]
        if not use[r]:
            continue
        s = steps[r]
        if s == 0:
            q0[r, 0] = X[r, 0]
            q0[r, 1] = X[r, 1]
        elif k[r] < 0:
            m = first_u[r]
            if X[r, 0] != q0[r, 0] or X[r, 1] != q0[r, 1]:
                kk = 0 if m < 0 else s - 1 - m
                k[r] = kk if kk <= kmax else 0
            elif m >= 0 and s - 1 - m > kmax:
                k[r] = 0  # no motion within kmax steps of the first torque: no delay it identifies
        kk = k[r]
        if kk <= 0 or n_hist[r] < kk or not h > 0.0:
            continue
        x0, x1, x2, x3 = X[r, 0], X[r, 1], X[r, 2], X[r, 3]
        half = 0.5 * h
        for i in range(kk):
            idx = (s - kk + i) % H
            u1 = hist[r, idx, 0]
            u2 = hist[r, idx, 1]
            a1, a2 = _acc_arctan(x0, x1, x2, x3, u1, u2, C)
            k10, k11, k12, k13 = x2, x3, a1, a2
            y0, y1, y2, y3 = x0 + half * k10, x1 + half * k11, x2 + half * k12, x3 + half * k13
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            k20, k21, k22, k23 = y2, y3, a1, a2
            y0, y1, y2, y3 = x0 + half * k20, x1 + half * k21, x2 + half * k22, x3 + half * k23
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            k30, k31, k32, k33 = y2, y3, a1, a2
            y0, y1, y2, y3 = x0 + h * k30, x1 + h * k31, x2 + h * k32, x3 + h * k33
            a1, a2 = _acc_arctan(y0, y1, y2, y3, u1, u2, C)
            x0 = x0 + h * ((k10 + 2.0 * (k20 + k30) + y2) / 6.0)
            x1 = x1 + h * ((k11 + 2.0 * (k21 + k31) + y3) / 6.0)
            x2 = x2 + h * ((k12 + 2.0 * (k22 + k32) + a1) / 6.0)
            x3 = x3 + h * ((k13 + 2.0 * (k23 + k33) + a2) / 6.0)
        out[r, 0] = x0
        out[r, 1] = x1
        out[r, 2] = x2
        out[r, 3] = x3


@njit(cache=True)
def delay_record(u, use, tl, steps, first_u, n_hist, hist):
    """:mod:`controllers.mcpilco.deployment.delay`'s step after the controller: per used row the torque the plant applies
    (u clipped to +-tl; the passive joint's limit is 0) into the ring ``hist`` at its call ``steps``, the first
    non-zero one's call into ``first_u``, ``n_hist`` and ``steps`` + 1; a row not used (paused) restarts its
    history (n_hist = 0)."""
    H = hist.shape[1]
    for r in range(u.shape[0]):
        if not use[r]:
            n_hist[r] = 0
            continue
        s = steps[r]
        idx = s % H
        for j in range(2):
            hist[r, idx, j] = _clip(u[r, j], -tl[j], tl[j])  # the simulator's clip (B.2.3)
        if first_u[r] < 0 and (hist[r, idx, 0] != 0.0 or hist[r, idx, 1] != 0.0):
            first_u[r] = s
        if n_hist[r] < H:
            n_hist[r] += 1
        steps[r] = s + 1


@njit(cache=True)
def step_output(X, use, has_lqr, on2, held, prev, count, hold, ramp, joint, goal, K, S, cut, failure_value, tl,
                has_rate, step, second_steps, last, on2_steps, out):
    """Torques [n, 2]: the hold's command (``hold_output`` / ``ramp_output``) off the LQR, the LQR's
    (``lqr._lqr_rows``) on it, then the rate limit (``rate_limit._limit_rows``; ``second_steps`` < 0: on every
    step)."""
    for r in range(X.shape[0]):
        u0 = 0.0
        u1 = 0.0
        if has_lqr and on2[r]:
            u0, u1 = _lqr_torques(X[r, 0], X[r, 1], X[r, 2], X[r, 3], goal, K, S, cut, failure_value, tl)
        elif use[r]:
            if ramp:
                j = (count[r] - 1) % hold
                a = (j + 1) / hold
                v = (1.0 - a) * prev[r] + a * held[r]
            else:
                v = held[r]
            if joint == 0:
                u0 = v
            else:
                u1 = v
        if not has_rate:
            out[r, 0] = u0
            out[r, 1] = u1
            continue
        free = False
        if second_steps >= 0:
            if use[r]:
                on2_steps[r] = on2_steps[r] + 1 if on2[r] else 0
            free = on2_steps[r] > second_steps
        for j in range(2):
            raw = u0 if j == 0 else u1
            if use[r] and free:
                last[r, j] = raw
            elif use[r]:
                last[r, j] = limit_step(raw, last[r, j], step)
            out[r, j] = last[r, j]
