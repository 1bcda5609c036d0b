"""A registered controller behind the plain protocol only (``get_control(t, x)`` and ``reset()``, no batch methods),
for the plain-controller measurements of ``benchmarks/bench_scoring.py``:

    python -m scoring.run --controller benchmarks/plain_controller.py:plain_mcpilco --robot pendubot
"""

from __future__ import annotations

from typing import Any

import numpy as np


class PlainController:
    """``name`` (a registered controller) for ``robot``, called one state at a time."""

    def __init__(self, name: str, robot: str):
        from controllers.registry import make_controller

        self.inner: Any = make_controller(name, robot)

    def reset(self) -> None:
        self.inner.reset()

    def get_control(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.inner.get_control(t, x)


def plain_mcpilco(robot: str) -> PlainController:
    """MC-PILCO + LQR (``mcpilco``) as a plain controller."""
    return PlainController("mcpilco", robot)
