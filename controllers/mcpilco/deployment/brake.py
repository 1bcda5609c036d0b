"""The energy brake at deployment: where the pendulum has more energy than the upright rest state plus a margin, the
actuated joint gets a torque that only takes energy out, so a spinning pendulum is slowed to what the swing-up
policy knows (the global v3 policy after a reset; the recovery policy of ``mcpilco``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers.mcpilco.deployment.kernels import brake_rows
from simulator import plant
from simulator.parameters import ModelParameters


class EnergyBrake:
    """The policy with an energy brake (``mcpilco_global``): where the total energy is more than ``margin`` J above
    the upright rest state's, the active joint gets ``-torque sign(q_a')`` instead of the policy's torque (power
    u q_a' < 0: energy only leaves), so a pendulum spinning after a v3 reset is slowed to the swing-up energy the
    policy knows. ``head_gate`` (None: off): the brake does not act where the policy's balance head
    (:mod:`controllers.mcpilco.policy.sum_of_gaussians`) has its gate g above this, so near the top the head's catch is not overridden
    by the brake (an arrival with some speed is above the margin); a policy without a head is braked as without it.
    Stateless (the hold controller calls it every 50 Hz sample)."""

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray], params: ModelParameters, active: int,
                 margin: float, torque: float, head_gate: float | None = None):
        self.policy, self.params, self.active = policy, params, int(active)
        self.margin, self.torque = float(margin), float(torque)
        # the level above which the policy's own head gate (NumpyPolicy.head_gate) keeps the brake off; None: the
        # brake acts wherever the energy is over
        self.gate = None if head_gate is None or getattr(policy, "head", None) is None else float(head_gate)
        self.e_top = float(plant.total_energy(np.array([[np.pi, 0.0, 0.0, 0.0]]), params)[0])
        c = plant.constants(params)
        self._c = np.array([c.m11, c.m12, c.m22, c.h, c.m1gr1, c.m2gl1, c.m2g * c.r2], dtype=float)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """The policy's torques, braked where the energy is over the margin (compiled:
        :func:`controllers.mcpilco.deployment.kernels.brake_rows`; the array form is :meth:`call_numpy`)."""
        X = np.ascontiguousarray(X, dtype=float)
        u = np.array(self.policy(X), dtype=float)
        free = self._head_open(X)
        kept = None if free is None else u[free]
        brake_rows(X, self._c, self.e_top, self.margin, self.torque, self.active, u)
        if free is not None:
            u[free] = kept
        return u

    def _head_open(self, X: np.ndarray) -> np.ndarray | None:
        """Rows where the head's gate is above ``head_gate`` (not braked), or None without that option."""
        if self.gate is None:
            return None
        return self.policy.head_gate(X) > self.gate

    def call_numpy(self, X: np.ndarray) -> np.ndarray:
        """The same torques with numpy array operations (the reference for the compiled path)."""
        u = np.array(self.policy(X), dtype=float)
        over = plant.total_energy(X, self.params) - self.e_top > self.margin
        free = self._head_open(np.asarray(X, dtype=float))
        if free is not None:
            over &= ~free
        if over.any():
            u[over] = -self.torque * np.sign(X[over, 2 + self.active])
        return u
