"""Stage definitions (data files in ``simulator/stages``), loaded by name: ``load_stage("v2")``.

A stage fixes the plant (identified model + overrides + per-robot torque limits), the simulation (integrator,
dt, horizon, start and goal), and the scoring rules (performance weights and normalisations, robustness sweeps).
"""

from __future__ import annotations

import dataclasses
import functools
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from simulator.errors import StageError
from simulator.parameters import ModelParameters


@dataclasses.dataclass(frozen=True)
class Stage:
    """A loaded stage. ``raw`` holds the whole file; typed fields the values every part needs."""

    name: str
    dt: float
    t0: float
    t_final: float
    x0: tuple[float, ...]
    goal: tuple[float, ...]
    integrator: str
    robots: tuple[str, ...]
    raw: dict[str, Any]
    source: str = "v2"  # what load_stage was given (a name or a yml path): enough to load it again elsewhere

    def robot_parameters(self, robot: str) -> ModelParameters:
        """The nominal plant of ``robot`` in this stage."""
        if robot not in self.robots:
            raise StageError(f"unknown robot '{robot}' (valid: {', '.join(self.robots)})")
        base = _model_file(self.raw["model"])
        values = base.to_dict() | dict(self.raw.get("overrides", {})) | dict(self.raw["robots"][robot])
        return ModelParameters.from_dict(values, source=f"stage {self.name} robot {robot}")

    @property
    def performance(self) -> dict[str, Any]:
        return self.raw["performance"]

    @property
    def robustness(self) -> dict[str, Any]:
        return self.raw["robustness"]

    def time_grid(self) -> np.ndarray:
        """Controller times of every step, accumulated in floating point exactly as the reference does
        (``t += dt`` while ``t < t_final``): 5000 steps for stage v2, last time 9.998000000000..."""
        return time_grid(self.t0, self.t_final, self.dt)


def time_grid(t0: float, t_final: float, dt: float) -> np.ndarray:
    """Times before each step, float-accumulated like the reference loop; the final time is ``times[-1] + dt``."""
    times = []
    t = float(t0)
    while t < t_final:
        times.append(t)
        t += dt
    times.append(t)  # the time after the last step
    return np.array(times)


def available_stages() -> list[str]:
    folder = resources.files("simulator").joinpath("stages")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".yml"))


@functools.cache
def _model_file(name: str) -> ModelParameters:
    text = resources.files("simulator").joinpath(f"data/{name}.yml").read_text()
    return ModelParameters.from_dict(yaml.safe_load(text), source=f"{name}.yml")


def load_stage(name_or_path: str | Path = "v2") -> Stage:
    """Load a stage by name (``v2``) or from a yml path."""
    path = Path(str(name_or_path))
    if path.suffix in (".yml", ".yaml") and path.exists():
        raw = yaml.safe_load(path.read_text())
    else:
        name = str(name_or_path)
        if name not in available_stages():
            raise StageError(f"unknown stage '{name}' (valid: {', '.join(available_stages())})")
        raw = _stage_file(name)
    source = str(path.resolve()) if path.suffix in (".yml", ".yaml") and path.exists() else str(name_or_path)
    return stage_from_dict(raw, source, label=str(name_or_path))


def stage_from_dict(raw: Any, source: str, label: str | None = None) -> Stage:
    """A :class:`Stage` from a stage file's content (e.g. sent to a remote worker); ``source`` as load_stage's."""
    try:
        return Stage(
            name=str(raw["name"]),
            dt=float(raw["dt"]),
            t0=float(raw.get("t0", 0.0)),
            t_final=float(raw["t_final"]),
            x0=tuple(float(v) for v in raw["x0"]),
            goal=tuple(float(v) for v in raw["goal"]),
            integrator=str(raw.get("integrator", "rk4")),
            robots=tuple(raw["robots"]),
            raw=raw,
            source=source,
        )
    except (KeyError, TypeError, ValueError) as err:
        raise StageError(f"stage file {label or source}: missing or malformed entry ({err})") from None


@functools.cache
def _stage_file(name: str) -> dict[str, Any]:
    return yaml.safe_load(resources.files("simulator").joinpath(f"stages/{name}.yml").read_text())
