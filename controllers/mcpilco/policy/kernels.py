"""Compiled pieces of the numpy policy's evaluation (:class:`controllers.mcpilco.policy.sum_of_gaussians.NumpyPolicy`),
bit-identical
to its array form and row-independent (each row's result is computed the same way whatever the batch size):

* :func:`squared_distances`: d2[r, b] = sum_j (s[r, j] - cs[b, j])^2 over the six features, accumulated j = 0..5
  from the first term, with the features s = [q', cos q, sin q] / l of each state;
* :func:`weighted_row_sums`: ``np.sum(E * w, axis=1)`` for E [m, Nb], by numpy's own pairwise summation of a
  contiguous row (blocks of 8 partial sums up to 128 elements, halves at multiples of 8 above) started from 0.0.

The exponential and the tanh stay with numpy: on CPUs with AVX-512 numpy's SIMD exp/tanh differ from the C
library's in the last bit for some arguments.
"""

from __future__ import annotations

import numpy as np

from simulator.jit import njit


@njit(cache=True)
def squared_distances(X, inv_ls, csT, out):
    """X [m, 4] states, inv_ls [6] inverse length-scales, csT [6, Nb] centres / l (feature-major) -> out [m, Nb]."""
    nb = csT.shape[1]
    s = np.empty(6)
    for r in range(X.shape[0]):
        s[0] = X[r, 2] * inv_ls[0]
        s[1] = X[r, 3] * inv_ls[1]
        s[2] = np.cos(X[r, 0]) * inv_ls[2]
        s[3] = np.cos(X[r, 1]) * inv_ls[3]
        s[4] = np.sin(X[r, 0]) * inv_ls[4]
        s[5] = np.sin(X[r, 1]) * inv_ls[5]
        for b in range(nb):
            d = s[0] - csT[0, b]
            out[r, b] = d * d
        for j in range(1, 6):
            sj = s[j]
            for b in range(nb):
                d = sj - csT[j, b]
                out[r, b] = out[r, b] + d * d


@njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise sum of a block of n <= 128 contiguous elements a[lo : lo + n]."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - (n % 8)
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a, lo, n):
    """numpy's pairwise sum of a[lo : lo + n]: blocks of <= 128, above that the two halves split at a multiple
    of 8 and added; the recursion is unrolled into an explicit stack (numba cannot cache recursive functions)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    fl = np.empty(64, np.int64)  # frames: start, length, stage (0 new, 1 left done, 2 both done)
    fn = np.empty(64, np.int64)
    fs = np.empty(64, np.int64)
    vals = np.empty(64)
    nv = 0
    top = 0
    fl[0], fn[0], fs[0] = lo, n, 0
    while top >= 0:
        start, m = fl[top], fn[top]
        if m <= 128:
            vals[nv] = _block_sum(a, start, m)
            nv += 1
            top -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        if fs[top] == 0:
            fs[top] = 1
            top += 1
            fl[top], fn[top], fs[top] = start, n2, 0
        elif fs[top] == 1:
            fs[top] = 2
            top += 1
            fl[top], fn[top], fs[top] = start + n2, m - n2, 0
        else:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return vals[0]


@njit(cache=True)
def weighted_row_sums(E, w, out):
    """out[r] = np.sum(E[r] * w) exactly as numpy's ``np.sum(E * w, axis=1)`` computes it."""
    nb = E.shape[1]
    tmp = np.empty(nb)
    for r in range(E.shape[0]):
        for b in range(nb):
            tmp[b] = E[r, b] * w[b]
        out[r] = 0.0 + _pairwise(tmp, 0, nb)


@njit(cache=True)
def head_angles(X, ys, xs):
    """The arguments of the balance head's two arctan2 (numpy's, :func:`policy.head_error_numpy`):
    ys = [-sin q1, sin q2], xs = [-cos q1, cos q2], each [2, m]."""
    for r in range(X.shape[0]):
        ys[0, r] = -np.sin(X[r, 0])
        xs[0, r] = -np.cos(X[r, 0])
        ys[1, r] = np.sin(X[r, 1])
        xs[1, r] = np.cos(X[r, 1])


@njit(cache=True)
def head_gate_exponent(e0, e1, X, inv_w, out):
    """out[r] = -0.5 q with q = sum_i (e_i / sigma_i)^2 (``inv_w`` = exp(-log sigma)), summed i = 0..3."""
    for r in range(X.shape[0]):
        z0 = e0[r] * inv_w[0]
        z1 = e1[r] * inv_w[1]
        z2 = X[r, 2] * inv_w[2]
        z3 = X[r, 3] * inv_w[3]
        out[r] = -0.5 * (z0 * z0 + z1 * z1 + z2 * z2 + z3 * z3)


@njit(cache=True)
def head_blend(a, g, e0, e1, X, gain, u_max, out):
    """out[r] = ((1 - g) a + g k.e) / u_max, the argument of the policy's tanh."""
    for r in range(X.shape[0]):
        lin = e0[r] * gain[0] + e1[r] * gain[1] + X[r, 2] * gain[2] + X[r, 3] * gain[3]
        out[r] = ((1.0 - g[r]) * a[r] + g[r] * lin) / u_max
