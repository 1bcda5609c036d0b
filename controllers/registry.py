"""Controllers by name, each with its defaults in a small YAML beside its module.

``make_controller("tvlqr", "pendubot")`` imports ``controllers.tvlqr``, reads ``controllers/tvlqr.yml`` (keys under
``common`` merged with the robot's own section) and calls the module's ``build(robot, params, config)``.
A user's own controller is given as ``path/to/file.py:NAME``: NAME is an object with ``get_control(t, x)`` or a
callable taking the robot name and returning one.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from simulator.errors import HarnessError
from simulator.parameters import ModelParameters

#: name -> (module, short description)
CONTROLLERS: dict[str, tuple[str, str]] = {
    "lqr": ("controllers.lqr", "LQR about the upright equilibrium (no swing-up)"),
    "tvlqr": ("controllers.tvlqr", "TVLQR along the project's iLQR swing-up trajectory + LQR"),
    "ilqr_riccati": ("controllers.riccati", "iLQR Riccati feedback gains along the swing-up trajectory + LQR"),
    "ilqr_mpc": ("controllers.ilqr.mpc", "iLQR MPC tracking the swing-up trajectory + LQR"),
    "mcpilco": ("controllers.mcpilco.deploy", "MC-PILCO, robust variant (randomised particles, score cost) + LQR"),
    "mcpilco_report": ("controllers.mcpilco.deploy_report", "MC-PILCO as in the report (GP model-based RL) + LQR"),
}
#: the published baselines the report compares against (shown next to a user's controller)
BASELINES = ("tvlqr", "ilqr_riccati", "ilqr_mpc", "mcpilco", "mcpilco_report")


class ControllerSpecError(HarnessError, ValueError):
    """Unknown controller name or an unusable ``file.py:NAME`` spec."""


def controller_config(name: str, robot: str) -> dict[str, Any]:
    """The defaults YAML of a registered controller, ``common`` merged with the ``robot`` section."""
    module = CONTROLLERS[name][0]
    package, _, leaf = module.rpartition(".")
    try:
        text = resources.files(package).joinpath(f"{leaf}.yml").read_text()
    except FileNotFoundError:
        return {}
    raw = yaml.safe_load(text) or {}
    return {**(raw.get("common") or {}), **(raw.get(robot) or {})}


def is_available(name: str) -> bool:
    """True if the registered controller's module exists (a baseline not implemented yet is not)."""
    return name in CONTROLLERS and importlib.util.find_spec(CONTROLLERS[name][0]) is not None


def make_controller(name: str, robot: str, params: ModelParameters | None = None, stage: str = "v2") -> Any:
    """Build a registered controller for ``robot`` with the stage's nominal plant (or ``params``)."""
    if name not in CONTROLLERS:
        raise ControllerSpecError(f"unknown controller '{name}' (valid: {', '.join(CONTROLLERS)}, or path/file.py:NAME)")
    if not is_available(name):
        raise ControllerSpecError(f"controller '{name}' is registered but not implemented yet")
    if params is None:
        from simulator.stage import load_stage

        params = load_stage(stage).robot_parameters(robot)
    module = importlib.import_module(CONTROLLERS[name][0])
    return module.build(robot, params, controller_config(name, robot))


def load_controller_spec(spec: str, robot: str, params: ModelParameters | None = None, stage: str = "v2") -> Any:
    """A registered name, or ``path/to/file.py:NAME`` (an object with get_control, or a factory of the robot)."""
    if ":" not in spec or not spec.split(":", 1)[0].endswith(".py"):
        return make_controller(spec, robot, params=params, stage=stage)
    path_text, attr = spec.rsplit(":", 1)
    path = Path(path_text)
    if not path.is_file():
        raise ControllerSpecError(f"controller file '{path}' does not exist")
    mod_name = f"_user_controller_{abs(hash(str(path.resolve())))}"
    module_spec = importlib.util.spec_from_file_location(mod_name, path)
    if module_spec is None or module_spec.loader is None:
        raise ControllerSpecError(f"cannot import controller file '{path}'")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[mod_name] = module
    try:
        module_spec.loader.exec_module(module)
    except Exception as err:  # noqa: BLE001 - a user's file: report, do not crash
        raise ControllerSpecError(f"importing '{path}' failed: {type(err).__name__}: {err}") from None
    if not hasattr(module, attr):
        raise ControllerSpecError(f"'{path}' has no object named '{attr}'")
    obj = getattr(module, attr)
    if not isinstance(obj, type) and _is_controller(obj):
        return obj
    if callable(obj):
        try:
            made = obj(robot)
        except Exception as err:  # noqa: BLE001
            raise ControllerSpecError(f"'{spec}' raised {type(err).__name__}: {err} when called with '{robot}'") from None
        if _is_controller(made):
            return made
        raise ControllerSpecError(f"'{spec}' returned {type(made).__name__}, which has no get_control(t, x)")
    raise ControllerSpecError(f"'{spec}' is neither a controller (get_control(t, x)) nor a factory of one")


def _is_controller(obj: Any) -> bool:
    from controllers.base import has_batch

    return callable(getattr(obj, "get_control", None)) or has_batch(obj)
