"""What an MC-PILCO deployment runs: one typed, frozen record of its options, every field documented.

A registered deployment (``mcpilco``, ``mcpilco_report``, ``mcpilco_hw``, ``mcpilco_global``) is a YAML file beside
this module with the final values per robot (``common``, then the robot's section); the registry merges them with
the user's ``--set KEY=VALUE`` overrides and :meth:`DeploymentOptions.from_mapping` turns the result into this
record, refusing an unknown key or a value of the wrong type or range with a one-line error. An option a file does
not give takes the default below, which is the option switched off (or the policy file's own value).

Units: s, Nm, rad, J; "the switch level" is ``rho_factor`` x the computed region of attraction of the LQR
(:func:`controllers.roa.region_of_attraction`, the level of V = (y - g)^T S (y - g)).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, Literal

from simulator.errors import (
    DeploymentOptionsError,
)
from simulator.validate import fill

#: the policy's hold between its 50 Hz commands: zero-order, or first-order (a ramp from the previous command)
HOLD_MODES = ("zoh", "ramp")


def _option(default: Any, doc: str, path: bool = False) -> Any:
    """A field with its documentation (its type is its annotation; ``path``: a policy file)."""
    return dataclasses.field(default=default, metadata={"doc": doc, "path": path})


@dataclasses.dataclass(frozen=True)
class DeploymentOptions:
    """The options of one MC-PILCO deployment (module docstring); ``policy`` is the only one without a default."""

    policy: str | None = _option(None, "the policy file (npz, its json beside it), relative to the project root "
                          "(a shipped file) or to the current folder", path=True)
    u_max: float | None = _option(None, "Nm: the policy's torque bound u_M; null: the one its json "
                                  "records (1.5 where it records none)")
    hold_steps: int = _option(10, "simulator steps per policy command (10 = 50 Hz at dt = 2 ms), counted per "
                              "run from its start")
    hold_mode: Literal["zoh", "ramp"] | None = _option(None, "the hold between commands: zoh, or ramp (first-order, from "
                                    "the previous command); null: the policy json's (zoh where it names none)")
    use_lqr: bool = _option(True, "switch to the LQR (controllers/lqr.yml's design on the nominal model, "
                            "or lqr_Q / lqr_R) inside the switch region; false: the policy alone")
    rho: float | None = _option(None, "the LQR's region level; null: the computed region of attraction")
    rho_factor: float = _option(1.0, "the switch level: the LQR takes over where V < rho_factor x rho")
    switch_back_distance: float | None = _option(None, "rad: back to the policy when the wrapped q1 is "
                                                 "farther than this from the top; null: never")
    switch_back_rho_factor: float | None = _option(None, "back to the policy when V leaves this x the "
                                                   "switch level; null: never")
    rate_limit: float | None = _option(None, "Nm per 2 ms step: the torque's rate limit "
                                       "(controllers/rate_limit.py); null: none")
    rate_limit_lqr_steps: int | None = _option(None, "the rate limit acts on the policy and on the first "
                                               "this many LQR steps after a switch; null: on every step")
    recovery_policy: str | None = _option(None, "a second policy file whose commands replace the policy's "
                                          "from recovery_after on; null: none", path=True)
    recovery_after: float | None = _option(None, "s: when the recovery policy takes over (null with a "
                                           "recovery policy: from the start)")
    recovery_brake_energy: float | None = _option(None, "J: the energy brake's margin on the recovery "
                                                  "policy; null: no brake")
    brake_energy: float | None = _option(None, "J: the energy brake's margin on the policy; null: no brake")
    brake_torque: float | None = _option(None, "Nm: the brakes' torque; null: the braked policy's u_max")
    brake_head_gate: float | None = _option(None, "in (0, 1]: the brakes do not act where the braked "
                                            "policy's balance head has its gate above this; null: they act "
                                            "wherever the energy is over the margin")
    velocity_from_positions: float | None = _option(None, "in [0, 1]: the velocities fed to the whole "
                                                    "controller are this x the measured ones + the rest from the "
                                                    "positions' difference quotient; null: as measured")
    lqr_Q: tuple[float, ...] | None = _option(None, "the stabiliser's Q diagonal (4); null: lqr.yml's")
    lqr_R: tuple[float, ...] | None = _option(None, "the stabiliser's R diagonal (2); null: lqr.yml's")
    lqr_lead: float | None = _option(None, "s: the LQR sees the state predicted this far ahead "
                                     "(deployment/lead.py); null: off")
    delay_compensation: int | None = _option(None, "simulator steps: a measurement delay up to this many "
                                             "is identified at the onset of the motion and predicted over "
                                             "(deployment/delay.py); null: off")
    stabiliser_K: tuple[float, ...] | None = _option(None, "a learnt stabiliser's gain K [2 x 4, row by row] "
                                                     "(u = -K (y - goal), both joints; deployment/learnt.py) in "
                                                     "place of the LQR of lqr.yml; null: that LQR")
    stabiliser_S: tuple[float, ...] | None = _option(None, "the learnt stabiliser's switch form S [4 x 4] (the "
                                                     "region V = e^T S e < rho_factor x rho); with stabiliser_K")
    stabiliser_limit: tuple[float, ...] | None = _option(None, "Nm: the learnt stabiliser's torque limits per "
                                                         "joint [2]; with stabiliser_K")
    deployment: str | None = _option(None, "a training run's folder (or its deployment.yml): every option "
                                     "from that file (its robot's section), the policy relative to it; the "
                                     "registered deployment's other options are not used; null: none")
    balance_head_level: float | None = _option(None, "both policies get, in place of their own head, "
                                               "the stabiliser's LQR gain (on the nominal model) as a balance head "
                                               "gated by exp(-1/2 V / (level rho)); null: their own heads")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str = "options") -> DeploymentOptions:
        """The options from a merged mapping (the YAML's values and the overrides); raises
        :class:`DeploymentOptionsError` on an unknown key, a wrong type or a value out of range."""
        opts = fill(cls, values, source, DeploymentOptionsError)
        if opts.policy is None:
            raise DeploymentOptionsError(f"{source}: no policy file (option 'policy')")
        opts._check_ranges(source)
        return opts

    def _check_ranges(self, source: str) -> None:
        def bad(name: str, want: str) -> None:
            raise DeploymentOptionsError(f"{source}: {name} must be {want}, got {getattr(self, name)!r}")

        if self.hold_steps < 1:
            bad("hold_steps", "at least 1")
        for name in ("u_max", "rho", "rate_limit", "lqr_lead", "balance_head_level", "brake_torque"):
            v = getattr(self, name)
            if v is not None and not v > 0.0:
                bad(name, "a positive number (or null)")
        for name in ("rho_factor", "switch_back_distance", "switch_back_rho_factor", "recovery_after",
                     "recovery_brake_energy", "brake_energy"):
            v = getattr(self, name)
            if v is not None and v < 0.0:
                bad(name, "at least 0 (or null)")
        if self.rate_limit_lqr_steps is not None and self.rate_limit_lqr_steps < 0:
            bad("rate_limit_lqr_steps", "at least 0 (or null)")
        if self.brake_head_gate is not None and not 0.0 < self.brake_head_gate <= 1.0:
            bad("brake_head_gate", "in (0, 1] (the balance head's gate level)")
        if self.velocity_from_positions is not None and not 0.0 <= self.velocity_from_positions <= 1.0:
            bad("velocity_from_positions", "in [0, 1] (the measured velocity's weight)")
        if self.delay_compensation is not None and not 1 <= self.delay_compensation <= 1000:
            bad("delay_compensation", "a whole number of steps in [1, 1000]")
        if self.lqr_Q is not None and (len(self.lqr_Q) != 4 or min(self.lqr_Q) < 0.0):
            bad("lqr_Q", "4 numbers >= 0")
        if self.lqr_R is not None and (len(self.lqr_R) != 2 or min(self.lqr_R) <= 0.0):
            bad("lqr_R", "2 positive numbers")
        learnt = (self.stabiliser_K, self.stabiliser_S, self.stabiliser_limit)
        if any(v is not None for v in learnt):
            if any(v is None for v in learnt):
                bad("stabiliser_K", "given with stabiliser_S and stabiliser_limit (all three or none)")
            if len(self.stabiliser_K) != 8:
                bad("stabiliser_K", "8 numbers (K [2 x 4])")
            if len(self.stabiliser_S) != 16:
                bad("stabiliser_S", "16 numbers (S [4 x 4])")
            if len(self.stabiliser_limit) != 2 or min(self.stabiliser_limit) < 0.0:
                bad("stabiliser_limit", "2 numbers >= 0")
            if self.rho is None:
                bad("rho", "the learnt stabiliser's switch level (a positive number)")

    @classmethod
    def option_types(cls) -> dict[str, str]:
        """``{option: type}`` in the registry's words (controllers/registry.py: float, int, bool, path, floats, or
        the literals joined by ``|``)."""
        hints = typing.get_type_hints(cls)
        out = {}
        for f in dataclasses.fields(cls):
            hint = [a for a in typing.get_args(hints[f.name]) if a is not type(None)] or [hints[f.name]]
            base = hint[0]
            if f.metadata["path"]:
                out[f.name] = "path"
            elif typing.get_origin(base) is Literal:
                out[f.name] = "|".join(typing.get_args(base))
            elif typing.get_origin(base) is tuple:
                out[f.name] = "floats"
            else:
                out[f.name] = base.__name__
        return out

    @classmethod
    def nullable(cls) -> tuple[str, ...]:
        """The options that take null."""
        hints = typing.get_type_hints(cls)
        return tuple(f.name for f in dataclasses.fields(cls)
                     if f.name != "policy" and type(None) in typing.get_args(hints[f.name]))

    def replace(self, **changes: Any) -> DeploymentOptions:
        """A copy with ``changes`` (checked like :meth:`from_mapping`)."""
        return DeploymentOptions.from_mapping({**dataclasses.asdict(self), **changes})
