"""Tolerances for the results that the arithmetic does not fix across machines (issue 31; docs/reproducibility.md).

A run of the same plant, disturbances and seed is byte-identical on one machine. On another CPU (other vector
units, another libm, numba's code for another target) its last bits may differ, and a chaotic run (a swing-up that
just makes it or just does not, a fall on stage v3, a policy balancing alone) amplifies them until it ends
otherwise. A count or mean score over a family of such runs is then a sample of the family's rate, and two
machines give two samples of it: a test compares them within a tolerance derived from the family's own spread,
never exactly.

The tolerance is ``Z`` standard errors of the difference of two independent estimates over the same ``n`` runs,
``Z * sqrt(2 var / n)``, where ``var`` is the variance of one run's outcome: ``p (1 - p)`` for a success fraction
(binomial), the sample variance for a mean score. This bounds the difference from above: the two machines run the
same plants with the same noise (paired runs), and only the chaotic runs can change. A fraction at 0 or 1 is taken
as ``(k + 1) / (n + 2)`` (Laplace's rule: one more success and one more failure), so that one run changing is
always within the tolerance.

:func:`assert_within` asserts the comparison and, where the values differ, says so in a warning (which pytest
lists): a difference within the tolerance is accepted, never silently.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

#: standard errors of the difference: a family that changed from one machine to another by chance alone fails a
#: test with a chance under 0.3 % (two-sided normal tail), far less with paired runs
Z = 3.0


def _laplace(fraction: float, n: int) -> float:
    return (fraction * n + 1.0) / (n + 2.0)


def fraction_tolerance(fraction: float, n: int, z: float = Z) -> float:
    """The tolerance of a success fraction over ``n`` runs (binomial): ``z * sqrt(2 p (1 - p) / n)``, ``p`` the
    fraction by Laplace's rule."""
    p = _laplace(fraction, n)
    return z * math.sqrt(2.0 * p * (1.0 - p) / n)


def mean_tolerance(std: float, n: int, z: float = Z) -> float:
    """The tolerance of a mean over ``n`` runs whose sample standard deviation is ``std`` (stage v3's uptime
    scores, swing-up counts): ``z * sqrt(2) * std / sqrt(n)``."""
    return z * math.sqrt(2.0 / n) * std


def score_tolerance(scores: Sequence[float], z: float = Z) -> float:
    """The tolerance of the mean of per-run scores where a failed run scores 0 (the RealAI scores of validation
    performance runs): a run's score is a success (binomial, ``p`` by Laplace's rule) times the score of a success
    (mean ``q``, sample variance ``s2``), whose variance is ``p (1 - p) q^2 + p s2``."""
    n = len(scores)
    won = [s for s in scores if s > 0.0]
    p = _laplace(len(won) / n, n)
    q = sum(won) / len(won) if won else 1.0  # no success yet: a success could score up to 1
    s2 = sum((s - q) ** 2 for s in won) / (len(won) - 1) if len(won) > 1 else 0.0
    return z * math.sqrt(2.0 * (p * (1.0 - p) * q * q + p * s2) / n)


def mean_of_tolerance(tolerances: Sequence[float]) -> float:
    """The tolerance of the mean of independent estimates with these tolerances (the mean of the six robustness
    families' success fractions): ``sqrt(sum t^2) / k``."""
    return math.sqrt(sum(t * t for t in tolerances)) / len(tolerances)


def assert_within(got: float, want: float, tol: float, what: str) -> None:
    """``|got - want| <= tol``; a difference (within the tolerance) is reported as a warning naming ``what``."""
    diff = abs(got - want)
    assert diff <= tol, f"{what}: {got!r} here, {want!r} expected: differs by {diff:.4g} > tolerance {tol:.4g}"
    if got != want:
        warnings.warn(f"{what}: {got!r} here, {want!r} expected; the difference {diff:.4g} is within the "
                      f"tolerance {tol:.4g} of a chaotic run family (tests/tolerance.py)", stacklevel=2)
