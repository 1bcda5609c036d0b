"""Model parameters of the double pendulum (reference ``model_parameters`` flat yml keys).

Keys (all SI units): ``m1 m2`` link masses [kg], ``l1 l2`` link lengths [m], ``r1 r2`` distance from the joint to the
link centre of mass [m], ``b1 b2`` viscous damping [Nm s/rad], ``cf1 cf2`` Coulomb friction [Nm], ``g`` gravity
[m/s^2], ``I1 I2`` link inertia about its **joint axis** [kg m^2], ``Ir`` motor (rotor) inertia [kg m^2], ``gr`` gear
ratio [-], ``tl1 tl2`` torque limits [Nm]; a limit of 0 marks a passive joint (``tl = [6, 0]`` is a pendubot).

Parameters are immutable; :func:`dataclasses.replace` makes a changed copy (validated again).
"""

from __future__ import annotations

import dataclasses
import re
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from simulator.errors import ParameterError, YAMLInputError, shown
from simulator.validate import is_number, regular_file
from simulator.yaml_loader import load_yaml

#: a plain decimal number (5e-1, -2.5E3, 7.): what YAML 1.1 leaves a string when it has an exponent but no dot
_DECIMAL = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
KEYS = ("m1", "m2", "l1", "l2", "r1", "r2", "b1", "b2", "cf1", "cf2", "g", "I1", "I2", "Ir", "gr", "tl1", "tl2")
_POSITIVE = ("m1", "m2", "l1", "l2", "r1", "r2", "I1", "I2", "gr")
_NON_NEGATIVE = ("Ir", "tl1", "tl2", "g")
_OPTIONAL = {"gr": 6.0}  # the reference plant's default; no reference file or controller passes gr


@dataclasses.dataclass(frozen=True)
class ModelParameters:
    """One double pendulum. Validated on construction; raises :class:`ParameterError` naming the bad key."""

    m1: float
    m2: float
    l1: float
    l2: float
    r1: float
    r2: float
    b1: float
    b2: float
    cf1: float
    cf2: float
    g: float
    I1: float
    I2: float
    Ir: float
    gr: float
    tl1: float
    tl2: float

    def __post_init__(self) -> None:
        for key in KEYS:
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter '{key}' must be a number, got {shown(value)}")
            if not is_number(value):  # (an int too large for a float included)
                raise ParameterError(f"parameter '{key}' must be finite, got {shown(value)}")
            object.__setattr__(self, key, float(value))
        for key in _POSITIVE:
            if getattr(self, key) <= 0.0:
                raise ParameterError(f"parameter '{key}' must be positive, got {getattr(self, key)!r}")
        for key in _NON_NEGATIVE:
            if getattr(self, key) < 0.0:
                raise ParameterError(f"parameter '{key}' must be non-negative, got {getattr(self, key)!r}")

    def check_physical(self, source: str = "parameters") -> None:
        """Refuse a plant no real pendulum has: a link's inertia about its joint below ``m r^2`` (the inertia of
        its mass at its centre; the robustness sweeps vary a nominal plant beyond this on purpose, a plant given
        by a user may not). Masses, lengths and inertias are positive already (construction)."""
        for j in (1, 2):
            m, r, inertia = (getattr(self, f"{k}{j}") for k in ("m", "r", "I"))
            if inertia < m * r * r * (1 - 1e-9):
                raise ParameterError(f"{source}: I{j} = {inertia:g} is below m{j} r{j}^2 = {m * r * r:g}: no link has "
                                     "less inertia about its joint than its mass at its centre of mass")

    # ------------------------------------------------------------------ derived views
    @property
    def torque_limit(self) -> tuple[float, float]:
        """(tl1, tl2) in Nm."""
        return (self.tl1, self.tl2)

    @property
    def actuation(self) -> tuple[float, float]:
        """Diagonal of the actuator selection matrix B, chosen from the torque limits as in the reference:
        tl1 == 0 -> acrobot diag(0, 1); tl2 == 0 -> pendubot diag(1, 0); otherwise both joints actuated."""
        if self.tl1 == 0.0:
            return (0.0, 1.0)
        if self.tl2 == 0.0:
            return (1.0, 0.0)
        return (1.0, 1.0)

    @property
    def robot(self) -> str:
        """'pendubot', 'acrobot' or 'full' (both joints actuated), from :attr:`actuation`."""
        return {(1.0, 0.0): "pendubot", (0.0, 1.0): "acrobot"}.get(self.actuation, "full")

    def replace(self, **changes: float) -> ModelParameters:
        """A validated copy with some keys changed."""
        unknown = sorted(set(changes) - set(KEYS))
        if unknown:
            raise ParameterError(f"unknown parameter '{unknown[0]}' (valid keys: {' '.join(KEYS)})")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """The reference's flat yml dictionary."""
        return {key: getattr(self, key) for key in KEYS}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: Any, source: str = "parameters") -> ModelParameters:
        """Build from a flat mapping with the reference keys. ``I1``/``I2`` may be null (then m r^2)."""
        if not isinstance(data, dict):
            raise ParameterError(f"{source}: expected a mapping of parameter keys, got {type(data).__name__}")
        unknown = sorted(str(k) for k in data if k not in KEYS)
        if unknown:
            raise ParameterError(f"{source}: unknown key {shown(unknown[0])} (valid keys: {' '.join(KEYS)})")
        values: dict[str, Any] = {}
        for key in KEYS:
            if key in data:
                values[key] = data[key]
            elif key in _OPTIONAL:
                values[key] = _OPTIONAL[key]
            else:
                raise ParameterError(f"{source}: key '{key}' is missing")
        for i in (1, 2):
            if values[f"I{i}"] is None:
                m, r = values[f"m{i}"], values[f"r{i}"]
                if isinstance(m, (int, float)) and isinstance(r, (int, float)):
                    values[f"I{i}"] = float(m) * float(r) ** 2
        try:
            return cls(**values)
        except ParameterError as err:
            raise ParameterError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path: str | Path) -> ModelParameters:
        """Load a reference-style ``model_parameters.yml``."""
        path = Path(path)
        if path.exists():
            regular_file(path, "a parameter file", ParameterError, 1 << 20)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise ParameterError(f"{path}: cannot read parameter file ({err.strerror or err})") from None
        except UnicodeDecodeError as err:
            raise ParameterError(f"{path}: not a UTF-8 text file (byte {err.start})") from None
        try:
            data = load_yaml(text)
        except YAMLInputError as err:
            raise ParameterError(f"{path}: not valid yaml ({err})") from None
        if isinstance(data, dict):  # YAML 1.1 reads an exponent without a dot (5e-1) as a string: a number here
            data = {k: float(v) if isinstance(v, str) and _DECIMAL.fullmatch(v.strip()) else v for k, v in data.items()}
        return cls.from_dict(data, source=str(path))

    def save(self, path: str | Path) -> None:
        """Write the reference's flat yml layout (full float precision)."""
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


def identified_parameters() -> ModelParameters:
    """Design C.1, model 1.0 identified parameters (with friction, damping and motor inertia; tl = [10, 10])."""
    text = resources.files("simulator").joinpath("data/design_C.1_model_1.0.yml").read_text()
    return ModelParameters.from_dict(load_yaml(text, "simulator/data/design_C.1_model_1.0.yml"),
                                     source="design_C.1_model_1.0.yml")

