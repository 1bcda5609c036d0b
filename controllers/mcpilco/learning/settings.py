"""The settings of MC-PILCO's training recipes, in one place: ``recipes.yml`` beside this module, every key declared
here with its type and meaning (:class:`Recipe`, :class:`~controllers.mcpilco.model.speed_integration.ModelConfig`,
:class:`~controllers.mcpilco.learning.optimise.OptConfig`,
:class:`~controllers.mcpilco.learning.starts.StartMixture`).

A recipe's values: the file's ``base`` entry, then the recipe's ``common`` entry, then its robot's entry, then the
caller's overrides (the training command's flags and ``--settings`` file), each replacing keys of the one before
(a nested mapping key by key). The merged mapping is checked against the declared types (unknown keys, wrong
types: a one-line :class:`SettingsError`); nothing has a default outside the file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from controllers.mcpilco.learning import randomise
from controllers.mcpilco.learning.optimise import OptConfig
from controllers.mcpilco.learning.stabiliser import StabiliserConfig
from controllers.mcpilco.learning.starts import StartMixture
from controllers.mcpilco.model.speed_integration import ModelConfig
from simulator.errors import (
    SettingsError,
    YAMLInputError,
)
from simulator.validate import RecordError, fill, to_plain
from simulator.yaml_loader import load_yaml

RECIPES_FILE = Path(__file__).with_name("recipes.yml")
PARTICLES = Path(__file__).with_name("particles")
RECIPES = ("report", "robust", "global", "hw")
ROBOTS = ("pendubot", "acrobot")


@dataclasses.dataclass(frozen=True)
class Recipe:
    """One training run's settings (values: ``recipes.yml``). Times in s, torques in Nm."""

    name: str  # the recipe: report, robust, global or hw
    robot: str  # pendubot or acrobot
    stage: Literal["v2", "v3", "hw"]  # the kind of stage whose plant the trials run on (stages.py)
    u_max: float  # the policy's torque bound u_M
    n_basis: int  # Gaussian bases of a random policy
    explore_seconds: float  # random torques on the plant before the first model (0: none)
    init_seconds: float  # the initial policy's own run on the plant before the first model (0: none)
    trial_seconds: float  # each trial's run of the optimised policy
    n_trials: int  # model fit -> policy optimisation -> trial, this many times
    steps: tuple[int, ...]  # optimisation steps per trial (the last entry repeats)
    n_starts: int  # before the first trial: the random (or initial) policy and n_starts - 1 random ones optimised
    #                in the model, the best kept
    start_steps: int  # optimisation steps of each of those starts
    curriculum_trials: int  # the first trials with every disturbance probability halved and no score-cost terms
    choice: Literal["real_cost", "model_check"]  # which trial's policy is kept (selection.py)
    robot_budget_s: float  # stage hw or a stage file: the robot time of the whole run [s] (the robot's clock)
    stabiliser: StabiliserConfig | None  # stage hw: the stabiliser learnt with the robot (stabiliser.py); null: none
    check_particles: int  # particles of the in-model check (choice model_check)
    randomise: str | None  # the particle distribution: a file of particles/ (or a path); null: nominal particles
    starts: StartMixture | None  # stage v3: the particles' and the trials' start mixture; null: from rest
    region_rho_factor: float | None  # stage v3: the deployment's switch region x this, absorbing in the particle
    #                                   cost; null: off
    region_softness: float  # 0: a hard mask of that region; s > 0: a sigmoid mask of width s x its level
    flush_subnormals: bool  # torch flushes subnormal floats (the hw recipe's files were trained without)
    balance_head: dict | None  # a balance head (head.py's settings, from --balance-head); null: none
    along_policy_part: bool  # the particles' 'along' starts from the last trial's states before its switch to the
    #                          stabiliser only (the policy's part); false: from all its states
    model: ModelConfig
    opt: OptConfig

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready values (the particle distribution as its validated content)."""
        out = to_plain(self)
        out["randomise"] = self.particle_distribution()
        return out

    def particle_distribution(self) -> dict[str, Any] | None:
        """The validated particle distribution (:mod:`.randomise`) of ``randomise``, or None."""
        if self.randomise is None:
            return None
        path = particles_file(self.randomise)
        try:
            return randomise.validate_config(load_yaml(path.read_text(encoding="utf-8")) or {}, str(path))
        except (OSError, UnicodeDecodeError, YAMLInputError) as err:
            raise SettingsError(f"{path}: {str(err).splitlines()[0]}") from None


def particles_file(name: str) -> Path:
    """A particle distribution file: a path that exists, else a file of ``particles/``."""
    path = Path(name).expanduser()
    return path if path.is_absolute() or path.exists() else PARTICLES / name


def merge(*parts: Mapping[str, Any] | None) -> dict[str, Any]:
    """The parts' keys in order, a later one replacing an earlier one (mappings key by key)."""
    out: dict[str, Any] = {}
    for part in parts:
        for key, value in (part or {}).items():
            if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
                out[key] = merge(out[key], value)
            else:
                out[key] = value
    return out


def _raw(path: Path = RECIPES_FILE) -> dict[str, Any]:
    return load_yaml(path.read_text(encoding="utf-8"))


def recipe_values(name: str, robot: str, *overrides: Mapping[str, Any] | None, path: Path = RECIPES_FILE) -> dict:
    """The merged values of recipe ``name`` for ``robot`` (module docstring), not yet checked."""
    raw = _raw(path)
    if name not in raw or name == "base":
        raise SettingsError(f"no recipe {name!r} (valid: {', '.join(k for k in raw if k != 'base')})")
    entry = raw[name] or {}
    return merge(raw["base"], entry.get("common"), entry.get(robot), {"name": name, "robot": robot}, *overrides)


def recipe(name: str, robot: str, *overrides: Mapping[str, Any] | None, path: Path = RECIPES_FILE) -> Recipe:
    """Recipe ``name`` for ``robot`` with ``overrides`` (mappings of recipe keys), checked."""
    values = recipe_values(name, robot, *overrides, path=path)
    try:
        out = fill(Recipe, values, f"recipe {name}", SettingsError)
    except RecordError as err:  # a nested record's message
        raise SettingsError(str(err)) from None
    _check(out)
    return out


def overrides_file(path: Path, robot: str) -> dict[str, Any]:
    """A ``--settings`` file: a mapping with ``common`` and / or a robot's entry (the layout of a recipe in
    ``recipes.yml``), merged for ``robot``; raises :class:`SettingsError` (one line)."""
    try:
        raw = load_yaml(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, YAMLInputError) as err:
        raise SettingsError(f"settings '{path}': {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict) or not set(raw) <= {"common", *ROBOTS}:
        raise SettingsError(f"settings '{path}': expected a mapping with 'common' and / or the robots' entries")
    if not all(isinstance(v, dict) for v in raw.values() if v is not None):
        raise SettingsError(f"settings '{path}': 'common' and each robot entry must be mappings")
    out = merge(raw.get("common"), raw.get(robot))
    fill(Recipe, out, f"settings '{path}'", SettingsError, partial=True)  # keys and types
    return out


def base_model(**changes: Any) -> ModelConfig:
    """The base recipe's model settings with ``changes`` (tests, notebooks)."""
    return fill(ModelConfig, {**_raw()["base"]["model"], **changes}, "model", SettingsError)


def base_opt(**changes: Any) -> OptConfig:
    """The base recipe's optimiser settings with ``changes`` (tests, notebooks)."""
    return fill(OptConfig, {**_raw()["base"]["opt"], **changes}, "opt", SettingsError)


def _check(r: Recipe) -> None:
    def bad(key: str, want: str) -> None:
        raise SettingsError(f"recipe {r.name}: {key} must be {want}")

    if r.robot not in ROBOTS:
        bad("robot", f"one of {', '.join(ROBOTS)}")
    if not 0.0 < r.u_max <= 6.0:
        bad("u_max", "in (0, 6] Nm (the stages' torque limit)")
    if r.n_trials < 1 or not r.steps or min(r.steps) < 1 or r.n_starts < 1:
        bad("n_trials, steps and n_starts", "at least 1")
    if r.trial_seconds <= 0.0 or r.explore_seconds < 0.0 or r.init_seconds < 0.0:
        bad("trial_seconds (> 0), explore_seconds and init_seconds (>= 0)", "in range")
    if r.opt.hold_mode not in ("zoh", "ramp"):
        bad("opt.hold_mode", "zoh or ramp")
    if not 2 <= r.opt.horizon <= 1000:
        bad("opt.horizon", "in [2, 1000] states")
    if r.stage == "v3" and r.starts is None:
        bad("starts", "a start mixture on stage v3")
    if r.starts is not None:
        fr = (r.starts.hanging, r.starts.pose, r.starts.reset)
        if any(not 0.0 <= f <= 1.0 for f in fr) or abs(sum(fr) - 1.0) > 1e-9:
            bad("starts", f"fractions hanging + pose + reset summing to 1, got {list(fr)}")
        if len(r.starts.reset_sigma) != 4 or min(r.starts.reset_sigma) < 0.0:
            bad("starts.reset_sigma", "4 numbers >= 0")
    if r.region_rho_factor is not None and not r.region_rho_factor > 0.0:
        bad("region_rho_factor", f"positive or null, got {r.region_rho_factor}")
    if r.region_rho_factor is not None and r.stage != "v3":
        bad("region_rho_factor", f"null on stage {r.stage} (the absorbing switch region is stage v3's)")
    if r.region_softness < 0.0:
        bad("region_softness", f">= 0, got {r.region_softness}")
    if not r.robot_budget_s > 0.0:
        bad("robot_budget_s", f"a positive number of seconds, got {r.robot_budget_s}")
    if r.stabiliser is not None and (len(r.stabiliser.Q) != 4 or len(r.stabiliser.R) != 2
                                     or len(r.stabiliser.dx) != 4 or not r.stabiliser.levels
                                     or r.stabiliser.n_starts < 1 or min(r.stabiliser.R) <= 0.0):
        bad("stabiliser", "Q (4), R (2, positive), dx (4), levels (at least one) and n_starts (>= 1)")
    if r.stabiliser is not None and r.stabiliser.choose_held and r.stabiliser.held_seconds is None:
        bad("stabiliser.choose_held", "false without held_seconds (the trials that held are held_seconds' evidence)")
    if r.randomise is not None and not particles_file(r.randomise).is_file():
        bad("randomise", f"a file of {PARTICLES} or a path, got {r.randomise!r}")
