"""A stabiliser whose gain was learnt with the robot (``python -m controllers.mcpilco.train`` on a ``hw`` stage or a
user's stage file): u = -K (y - goal) with both joints' torques, clipped to the robot's limits per joint (the
passive joint's motor within the stage's limit for it). The deployment options ``stabiliser_K`` [2 x 4, row by
row], ``stabiliser_S`` [4 x 4] (the switch region's quadratic form) and ``stabiliser_limit`` [2] give it; the gain,
the form and the switch level ``rho`` come from the learnt model (controllers/mcpilco/learning/stabiliser.py)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.lqr import GOAL, LQRController


class LearntLQR(LQRController):
    """:class:`controllers.lqr.LQRController`'s step with a given gain ``K`` [2, 4], form ``S`` [4, 4] and torque
    limits ``limit`` [2] (no model to solve a Riccati equation on)."""

    def __init__(self, K: Sequence[float], S: Sequence[float], limit: Sequence[float], goal: Sequence[float] = GOAL,
                 cost_to_go_cut: float = 1000.0, failure_value: float = 0.0):
        self.params = None
        self.goal = np.asarray(goal, dtype=float).reshape(4)
        self.K = np.ascontiguousarray(np.asarray(K, dtype=float).reshape(2, 4))
        self.S = np.ascontiguousarray(np.asarray(S, dtype=float).reshape(4, 4))
        self.E = np.full(4, np.nan)  # a learnt model's closed loop: not the equations' eigenvalues
        self.cost_to_go_cut = float(cost_to_go_cut)
        self.failure_value = float(failure_value)
        self.torque_limit = np.asarray(limit, dtype=float).reshape(2)
