"""Fixed-step integrators as pure functions of a right-hand side ``f(x, u) -> dx/dt``.

The torque ``u`` is held constant over the step (zero-order hold). Works on any array shape ``f`` accepts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

Rhs = Callable[[Any, Any], Any]


def rk4_step(f: Rhs, x: Any, u: Any, dt: float) -> Any:
    """Classical 4th-order Runge-Kutta: x + dt (k1 + 2 k2 + 2 k3 + k4) / 6."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt * ((k1 + 2.0 * (k2 + k3) + k4) / 6.0)


def euler_step(f: Rhs, x: Any, u: Any, dt: float) -> Any:
    """Explicit Euler: x + dt f(x, u)."""
    return x + dt * f(x, u)


INTEGRATORS: dict[str, Callable[[Rhs, Any, Any, float], Any]] = {
    "rk4": rk4_step,
    "runge_kutta": rk4_step,
    "euler": euler_step,
}
