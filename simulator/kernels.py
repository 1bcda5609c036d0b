"""Compiled (numba) per-step kernels of :func:`simulator.simulate.simulate_batch`: measurement, applied torque and
the RK4 step of the plant for a whole batch of runs in a few calls per step.

Bit-identical to the numpy engine (the formulas of :mod:`simulator.plant` and :mod:`simulator.integrators`,
evaluated elementwise in the same order; checked by ``tests/test_kernels.py``): numba compiles without fast-math,
so no reassociation or fused multiply-add, and its ``sin``/``cos`` are the C library's, which agree with numpy's
bit for bit. numpy's ``arctan``, however, uses SIMD kernels on some CPUs (AVX-512) that differ from the C
library's in the last bit for some arguments. The Coulomb term ``cf * arctan(100 q')`` is therefore handled so
that the result never depends on which ``arctan`` is used:

* a run with ``cf1 = cf2 = 0`` (every stage-v2 run but the Coulomb sweeps) needs no arctan at all:
  ``0 * arctan(y)`` is a zero with the sign of ``y`` (NaN for NaN), which :func:`_zero_times_atan` gives exactly;
* a batch in which some run has a Coulomb coefficient is integrated stage by stage (:func:`rk4_stage`), with
  numpy's own ``arctan`` evaluated between the stages.

Layout: x (n, 4), u (n, 2); records and inputs time-major (one step's values of all runs contiguous): X (N+1, n, 4),
U (N, n, 2), noise Zm (N, n, 4), Zu (N, n, 2), pulses P (L, n, 2); :func:`runs_first` turns a record
into the run-major (n, steps, d) layout of :class:`~simulator.simulate.BatchResult`. The plant is a (12, n) array of per-run constants (:data:`C_ROWS`).
"""

from __future__ import annotations

import numpy as np

from simulator import plant
from simulator.jit import njit

#: rows of the packed per-run plant array (the :class:`simulator.plant.PlantConstants` the dynamics use)
C_ROWS = ("m11", "m12", "m22", "h", "g1", "g2", "b1", "b2", "cf1", "cf2", "act1", "act2")
_M11, _M12, _M22, _H, _G1, _G2, _B1, _B2, _CF1, _CF2, _ACT1, _ACT2 = range(len(C_ROWS))


def pack_constants(c: plant.PlantConstants, n: int) -> np.ndarray:
    """(12, n) float array of the per-run constants (scalars broadcast to n runs)."""
    out = np.empty((len(C_ROWS), n))
    for k, name in enumerate(C_ROWS):
        out[k] = getattr(c, name)
    return out


def has_coulomb(C: np.ndarray) -> bool:
    """True if some run of the packed plant has a non-zero Coulomb coefficient (stage-by-stage RK4 needed)."""
    return bool(np.any(C[_CF1] != 0.0) or np.any(C[_CF2] != 0.0))


@njit(cache=True, inline="always")
def _zero_times_atan(y):
    """``0.0 * arctan(y)`` without evaluating arctan: +-0 with the sign of y, NaN for NaN (arctan(+-inf) is
    finite, so +-inf also gives +-0)."""
    if np.isnan(y):
        return y
    if y > 0.0 or (y == 0.0 and np.copysign(1.0, y) > 0.0):
        return 0.0
    return -0.0


@njit(cache=True, inline="always")
def _acc(q1, q2, qd1, qd2, u1, u2, C, i, fr1, fr2):
    """(q1'', q2'') of run i, :func:`simulator.plant.accelerations` term by term; ``fr1``, ``fr2`` are the
    products ``cf_j * arctan(100 q_j')`` already evaluated."""
    s2 = np.sin(q2)
    c2 = np.cos(q2)
    hc2 = C[_H, i] * c2
    hs2 = C[_H, i] * s2
    m11 = C[_M11, i] + 2.0 * hc2
    m12 = C[_M12, i] + hc2
    m22 = C[_M22, i]
    s12 = np.sin(q1 + q2)
    f1 = (
        -C[_G1, i] * np.sin(q1)
        - C[_G2, i] * s12
        + C[_ACT1, i] * u1
        + 2.0 * hs2 * qd2 * qd1
        + hs2 * qd2 * qd2
        - C[_B1, i] * qd1
        - fr1
    )
    f2 = -C[_G2, i] * s12 + C[_ACT2, i] * u2 - hs2 * qd1 * qd1 - C[_B2, i] * qd2 - fr2
    det = m11 * m22 - m12 * m12
    return (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det


@njit(cache=True, inline="always")
def _acc_frictionless(q1, q2, qd1, qd2, u1, u2, C, i):
    """:func:`_acc` for a run with cf1 = cf2 = 0 (the Coulomb products are signed zeros)."""
    fr1 = C[_CF1, i] * _zero_times_atan(100.0 * qd1)
    fr2 = C[_CF2, i] * _zero_times_atan(100.0 * qd2)
    return _acc(q1, q2, qd1, qd2, u1, u2, C, i, fr1, fr2)


@njit(cache=True)
def rk4_frictionless(x, u, C, dt, X, k):
    """One RK4 step of every run (all with cf1 = cf2 = 0): x (n, 4) updated in place and written to X[:, k];
    torque u (n, 2) held. Same arithmetic as :func:`simulator.integrators.rk4_step` on
    :func:`simulator.simulate.rhs_rows`."""
    h = 0.5 * dt
    for i in range(x.shape[0]):
        u1 = u[i, 0]
        u2 = u[i, 1]
        x0, x1, x2, x3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        a1, a2 = _acc_frictionless(x0, x1, x2, x3, u1, u2, C, i)
        k1 = (x2, x3, a1, a2)
        y0, y1, y2, y3 = x0 + h * k1[0], x1 + h * k1[1], x2 + h * k1[2], x3 + h * k1[3]
        a1, a2 = _acc_frictionless(y0, y1, y2, y3, u1, u2, C, i)
        k2 = (y2, y3, a1, a2)
        y0, y1, y2, y3 = x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3]
        a1, a2 = _acc_frictionless(y0, y1, y2, y3, u1, u2, C, i)
        k3 = (y2, y3, a1, a2)
        y0, y1, y2, y3 = x0 + dt * k3[0], x1 + dt * k3[1], x2 + dt * k3[2], x3 + dt * k3[3]
        a1, a2 = _acc_frictionless(y0, y1, y2, y3, u1, u2, C, i)
        k4 = (y2, y3, a1, a2)
        n0 = x0 + dt * ((k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]) / 6.0)
        n1 = x1 + dt * ((k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]) / 6.0)
        n2 = x2 + dt * ((k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]) / 6.0)
        n3 = x3 + dt * ((k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]) / 6.0)
        x[i, 0] = n0
        x[i, 1] = n1
        x[i, 2] = n2
        x[i, 3] = n3
        X[k, i, 0] = n0
        X[k, i, 1] = n1
        X[k, i, 2] = n2
        X[k, i, 3] = n3


@njit(cache=True)
def rk4_stage(s, x, xs, u, C, dt, atan, K, y, X, k):
    """Stage s (0..3) of the stage-by-stage RK4: K[s] (n, 4) = f(xs, u) with ``atan`` (n, 2) = numpy's
    arctan(y), y = 100 xs[:, 2:] (written by the previous stage); then xs <- the next stage's state and
    y <- 100 xs[:, 2:], or after stage 3 the new state into x, X[:, k] and y."""
    h = 0.5 * dt
    for i in range(x.shape[0]):
        fr1 = C[_CF1, i] * atan[i, 0]
        fr2 = C[_CF2, i] * atan[i, 1]
        a1, a2 = _acc(xs[i, 0], xs[i, 1], xs[i, 2], xs[i, 3], u[i, 0], u[i, 1], C, i, fr1, fr2)
        K[s, i, 0] = xs[i, 2]
        K[s, i, 1] = xs[i, 3]
        K[s, i, 2] = a1
        K[s, i, 3] = a2
        if s < 2:
            for j in range(4):
                xs[i, j] = x[i, j] + h * K[s, i, j]
        elif s == 2:
            for j in range(4):
                xs[i, j] = x[i, j] + dt * K[s, i, j]
        else:
            for j in range(4):
                v = x[i, j] + dt * ((K[0, i, j] + 2.0 * (K[1, i, j] + K[2, i, j]) + K[3, i, j]) / 6.0)
                x[i, j] = v
                X[k, i, j] = v
                xs[i, j] = v
        y[i, 0] = 100.0 * xs[i, 2]
        y[i, 1] = 100.0 * xs[i, 3]


class CoulombRK4:
    """One RK4 step of every run when some run has Coulomb friction: four compiled stages, numpy's arctan
    between them (module docstring); buffers kept between steps. Call as ``step(x, u, C, dt, X, k)``."""

    def __init__(self, x: np.ndarray):
        self.xs = x.copy()
        self.K = np.empty((4,) + x.shape)
        self.y = np.ascontiguousarray(100.0 * x[:, 2:])
        self.atan = np.empty_like(self.y)
        self._stage = None

    def __call__(self, x: np.ndarray, u: np.ndarray, C: np.ndarray, dt: float, X: np.ndarray, k: int) -> None:
        xs, K, y, atan = self.xs, self.K, self.y, self.atan  # xs == x and y == 100 x[:, 2:] between steps
        stage = self._stage
        if stage is None:  # the caller passes the same buffers every step (simulate._run_compiled)
            from simulator.jit import specialise

            stage = self._stage = specialise(rk4_stage, 0, x, xs, u, C, dt, atan, K, y, X, k)
        for s in range(4):
            np.arctan(y, out=atan)
            stage(s, x, xs, u, C, dt, atan, K, y, X, k)


@njit(cache=True)
def measure(k, x, X, delay, vel_only, any_delay, any_meas, meas_sigma, Zm, Xm, out):
    """Measured states of step k (benchmark.md B.2.1): the true state, or the true state ``delay[i]`` steps back
    (x0 before; ``vel_only[i]``: only the velocities delayed), then ``+ meas_sigma * Zm[:, k]``. Written to
    Xm[:, k] and out (n, 4)."""
    for i in range(x.shape[0]):
        idx = max(k - delay[i], 0)
        for j in range(4):
            if any_delay and not (vel_only[i] and j < 2):
                v = X[idx, i, j]
            else:
                v = x[i, j]
            if any_meas:
                v = v + meas_sigma[i, j] * Zm[k, i, j]
            Xm[k, i, j] = v
            out[i, j] = v


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    """numpy's clip of one float: max then min, NaN propagated, ties (signed zeros) resolved as numpy does."""
    if np.isnan(v):
        return v
    t = v if v > lo else lo  # noqa: FURB136 - max()/min() differ from numpy on signed zeros
    if np.isnan(t):
        return t
    return t if t < hi else hi  # noqa: FURB136


@njit(cache=True)
def applied_torque(k, u, Uc, u_last, resp_k, any_unoise, u_sigma, Zu, tl, has_pulses, P, pidx, U):
    """Applied torque of step k (B.2.3): responsiveness ``last + k (u - last)``, ``+ u_sigma * Zu[:, k]``, clip
    to +-tl, ``+ P[:, :, pidx]`` (pidx < L). u (n, 2) the controller's torques (recorded in Uc[:, k]); the result
    replaces u_last and is recorded in U[:, k]."""
    L = P.shape[0]
    for i in range(u.shape[0]):
        for j in range(2):
            uc = u[i, j]
            Uc[k, i, j] = uc
            last = u_last[i, j]
            nu = last + resp_k[i] * (uc - last)
            if any_unoise:
                nu = nu + u_sigma[i, j] * Zu[k, i, j]
            nu = _clip(nu, -tl[i, j], tl[i, j])
            if has_pulses and pidx < L:
                nu = nu + P[pidx, i, j]
            u_last[i, j] = nu
            U[k, i, j] = nu


@njit(cache=True)
def runs_first(a):
    """(steps, n, d) time-major records -> a new C-ordered (n, steps, d) array, copied in blocks of 32 runs (a
    plain transposed copy reads one memory page per run and step)."""
    steps, n, d = a.shape
    out = np.empty((n, steps, d))
    for ib in range(0, n, 32):
        ie = min(ib + 32, n)
        for k in range(steps):
            for i in range(ib, ie):
                for j in range(d):
                    out[i, k, j] = a[k, i, j]
    return out
