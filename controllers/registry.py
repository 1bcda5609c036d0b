"""Controllers by name, each with its defaults in a small YAML beside its module.

``make_controller("tvlqr", "pendubot")`` imports ``controllers.tvlqr``, reads ``controllers/tvlqr.yml`` (keys under
``common`` merged with the robot's own section) and calls the module's ``build(robot, params, config)``.
A user's own controller is given as ``path/to/file.py:NAME``: NAME is an object with ``get_control(t, x)`` or a
callable taking the robot name and returning one.

Options: each YAML declares the type of every option beside the defaults, in a ``types:`` mapping (a null default
still has a type), e.g. ``policy: path``, ``rho_factor: float``, ``Qf: floats|lqr``. Base types: ``float``,
``int``, ``bool``, ``str``, ``path`` (an existing file; relative to the current folder when given by the user),
``floats`` (a list of numbers), ``mapping``; any other word of a ``|`` union is a literal value. Overrides
(``--set KEY=VALUE`` on the command line, ``overrides={...}`` in Python) are checked against these types.
"""

from __future__ import annotations

import copy
import importlib
import importlib.util
import sys
import warnings
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from simulator.controller import CONTROLLER_FAULTS, fault_text
from simulator.errors import ControllerSpecError, HarnessError, YAMLInputError, shown
from simulator.parameters import ModelParameters
from simulator.validate import coerce as _coerce
from simulator.yaml_loader import load_yaml

#: name -> (module, short description)
CONTROLLERS: dict[str, tuple[str, str]] = {
    "lqr": ("controllers.lqr", "LQR about the upright equilibrium (no swing-up)"),
    "tvlqr": ("controllers.tvlqr", "TVLQR along the project's iLQR swing-up trajectory + LQR"),
    "ilqr_riccati": ("controllers.riccati", "iLQR Riccati feedback gains along the swing-up trajectory + LQR"),
    "ilqr_mpc": ("controllers.ilqr.mpc", "iLQR MPC tracking the swing-up trajectory + LQR"),
    "mcpilco": ("controllers.mcpilco.deployment.deploy", "MC-PILCO v2 deployment: learnt swing-up and recovery policies + LQR designed on the nominal model"),
    "mcpilco_report": ("controllers.mcpilco.deployment.deploy", "MC-PILCO as in the report (GP model-based RL) + LQR"),
    "mcpilco_hw": ("controllers.mcpilco.deployment.deploy", "MC-PILCO retrained on the hardware-like plant (stage hw) + LQR"),
    "mcpilco_global": ("controllers.mcpilco.deployment.deploy", "MC-PILCO global policy (stage v3: swing-up from anywhere) + LQR"),
}
#: what an MC-PILCO deployment runs: the deployment and policy code, the wrappers it uses and the shipped policies
_MCPILCO_INPUTS = ("controllers/mcpilco/__init__.py", "controllers/mcpilco/deployment",
                   "controllers/mcpilco/policy", "controllers/rate_limit.py", "controllers/velocity_estimate.py",
                   "trained_policies")
#: name -> the files and folders (relative to the project root) a registered controller's results depend on
#: besides the harness's shared code (its module, YAML, data; the leaderboard fingerprints them to reuse results)
INPUTS: dict[str, tuple[str, ...]] = {
    "lqr": (),  # controllers/lqr.py, lqr.yml, roa.py and controllers/data are shared by every "+ LQR" entry
    "tvlqr": ("controllers/tvlqr.py", "controllers/tvlqr.yml", "controllers/riccati.py", "controllers/ilqr"),
    "ilqr_riccati": ("controllers/riccati.py", "controllers/riccati.yml", "controllers/ilqr"),
    "ilqr_mpc": ("controllers/ilqr",),
    **{name: _MCPILCO_INPUTS for name in ("mcpilco", "mcpilco_report", "mcpilco_hw", "mcpilco_global")},
}
#: the published baselines the report compares against (shown next to a user's controller)
BASELINES = ("tvlqr", "ilqr_riccati", "ilqr_mpc", "mcpilco", "mcpilco_report")


def _defaults_yaml(name: str) -> dict[str, Any]:
    """The controller's defaults: ``<module>.yml`` beside its module, else ``<name>.yml`` there (one module that
    serves several registered names, each with its own file: MC-PILCO's deployments)."""
    module = CONTROLLERS[name][0]
    package, _, leaf = module.rpartition(".")
    for stem in dict.fromkeys((leaf, name)):
        try:
            text = resources.files(package).joinpath(f"{stem}.yml").read_text()
        except FileNotFoundError:
            continue
        return load_yaml(text, f"{package.replace('.', '/')}/{stem}.yml") or {}
    return {}


def controller_config(name: str, robot: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The defaults YAML of a registered controller, ``common`` merged with the ``robot`` section, then the
    (already checked, see :func:`check_overrides`) ``overrides``."""
    raw = _defaults_yaml(name)
    return {**(raw.get("common") or {}), **(raw.get(robot) or {}), **dict(overrides or {})}


# ------------------------------------------------------------------------------------------------ option types
def option_types(name: str) -> dict[str, str]:
    """``{option: type}`` declared in the controller's YAML (``types:``), or by its module (``OPTION_TYPES``: a
    controller whose options are a typed record, MC-PILCO's deployments)."""
    declared = _defaults_yaml(name).get("types")
    if declared is None:
        declared = getattr(importlib.import_module(CONTROLLERS[name][0]), "OPTION_TYPES", {})
    return {str(k): str(v) for k, v in declared.items()}


def _nullable(name: str) -> set[str]:
    """The options that take null: those null in some section of the YAML, or the module's ``NULLABLE_OPTIONS``."""
    raw = _defaults_yaml(name)
    found = {k for sec in ("common", "pendubot", "acrobot") for k, v in (raw.get(sec) or {}).items() if v is None}
    return found | set(getattr(importlib.import_module(CONTROLLERS[name][0]), "NULLABLE_OPTIONS", ()))


def _parse_text(text: str, type_spec: str) -> tuple[Any, str | None]:
    """A ``--set`` value as YAML (``1`` a number, ``[1, 2]`` or ``1,2`` a list, ``{a: 1}`` a mapping): (the value,
    None), or (the text, why the YAML loader refused it)."""
    try:
        parsed = load_yaml(text)
    except YAMLInputError as err:
        return text, str(err)
    if "floats" in type_spec and isinstance(parsed, str) and "," in text:
        try:
            parsed = load_yaml(f"[{text}]")
        except YAMLInputError:
            pass
    return parsed, None


def check_overrides(name: str, overrides: Mapping[str, Any] | Iterable[str] | None) -> dict[str, Any]:
    """Validated option values of controller ``name``: a mapping (Python API) or ``KEY=VALUE`` strings (CLI, the
    value parsed as YAML unless the type is a string or path). Raises :class:`ControllerSpecError` (one line)."""
    if not overrides:
        return {}
    if name not in CONTROLLERS and not is_file_spec(name):
        make_controller(name, "pendubot")  # raises: unknown controller
    if name not in CONTROLLERS:
        raise ControllerSpecError(f"--set is for registered controllers ({', '.join(CONTROLLERS)}), not '{name}'")
    types = option_types(name)
    nullable = _nullable(name)  # null is a value of an option that is null in some section (e.g. common, not a robot)
    items: list[tuple[str, Any, bool]] = []
    if isinstance(overrides, Mapping):
        items = [(str(k), v, False) for k, v in overrides.items()]
    else:
        for text in overrides:
            key, sep, value = str(text).partition("=")
            if not sep or not key.strip():
                raise ControllerSpecError(f"--set {shown(text)}: expected KEY=VALUE")
            items.append((key.strip(), value, True))
    out: dict[str, Any] = {}
    for key, value, from_text in items:
        if key not in types:
            raise ControllerSpecError(f"--set {shown(key, 40)}: unknown option of '{name}' (valid: "
                                      f"{', '.join(sorted(types))})")
        type_spec = types[key]
        if value is None or (from_text and value.strip().lower() in ("null", "none", "~")):
            if key not in nullable:
                raise ControllerSpecError(f"--set {key}: expected {type_spec.replace('|', ' or ')}, got null")
            out[key] = None
            continue
        refused = None
        if from_text:
            parsed, refused = _parse_text(value, type_spec)
            try:
                out[key] = _coerce(parsed, type_spec)
                continue
            except ValueError:
                pass  # a string-like type may still take the raw text (a path named '1', a literal)
        try:
            out[key] = _coerce(value, type_spec)
        except ValueError as err:
            why = f"not valid yaml ({refused})" if refused is not None else str(err)
            raise ControllerSpecError(f"--set {key}: {why}") from None
    return out


def input_files(name: str) -> list[str]:
    """The inputs a registered controller declares (:data:`INPUTS`; default its module and YAML)."""
    if name not in CONTROLLERS:
        raise ControllerSpecError(f"unknown controller '{name}' (valid: {', '.join(CONTROLLERS)})")
    if name in INPUTS:
        return list(INPUTS[name])
    module = CONTROLLERS[name][0].replace(".", "/")
    return [f"{module}.py", f"{module}.yml"]


def is_available(name: str) -> bool:
    """True if the registered controller's module exists (a baseline not implemented yet is not)."""
    return name in CONTROLLERS and importlib.util.find_spec(CONTROLLERS[name][0]) is not None


def make_controller(name: str, robot: str, params: ModelParameters | None = None, stage: str = "v2",
                    overrides: Mapping[str, Any] | Iterable[str] | None = None) -> Any:
    """Build a registered controller for ``robot`` with the stage's nominal plant (or ``params``) and its YAML
    defaults changed by ``overrides`` (see :func:`check_overrides`). A plant for which the controller cannot be
    built (e.g. an unsolvable LQR) raises :class:`ControllerSpecError`."""
    if name not in CONTROLLERS:
        raise ControllerSpecError(f"unknown controller '{name}' (valid: {', '.join(CONTROLLERS)}, or path/file.py:NAME)")
    if not is_available(name):
        raise ControllerSpecError(f"controller '{name}' is registered but not implemented yet")
    if params is None:
        from simulator.stage import load_stage

        params = load_stage(stage).robot_parameters(robot)
    config = controller_config(name, robot, check_overrides(name, overrides))
    module = importlib.import_module(CONTROLLERS[name][0])
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):  # a failed build is reported in one line
            warnings.simplefilter("ignore", RuntimeWarning)
            return module.build(robot, params, config)
    except HarnessError:
        raise
    except Exception as err:  # noqa: BLE001 - e.g. an LQR without a solution for this plant: a one-line error
        text = f"{type(err).__name__}: {err}".splitlines()[0]
        if isinstance(err, np.linalg.LinAlgError):
            raise ControllerSpecError(f"controller '{name}' cannot be built for this {robot} plant: no finite LQR "
                                      f"solution ({text})") from None
        raise ControllerSpecError(f"controller '{name}' cannot be built ({text})") from None


def data_files(spec: str, robot: str, overrides: Mapping[str, Any] | Iterable[str] | None = None) -> list[Path]:
    """The data files a controller declares it reads (hashed into the checkpoint fingerprint): a registered
    module's ``data_files(robot, config)``, or a user file's module-level ``DATA_FILES`` (paths relative to it)."""
    if is_file_spec(spec):
        module = _import_user_file(Path(spec.rsplit(":", 1)[0]))
        folder = Path(spec.rsplit(":", 1)[0]).resolve().parent
        declared = getattr(module, "DATA_FILES", ()) or ()
        if isinstance(declared, (str, Path)) or not all(isinstance(f, (str, Path)) for f in declared):
            raise ControllerSpecError(f"'{spec}': DATA_FILES must be a list of file paths")
        return [(folder / f).resolve() for f in declared]
    if not is_available(spec):
        return []
    module = importlib.import_module(CONTROLLERS[spec][0])
    fn = getattr(module, "data_files", None)
    if fn is None:
        return []
    return [Path(f) for f in fn(robot, controller_config(spec, robot, check_overrides(spec, overrides)))]


def is_file_spec(spec: str) -> bool:
    """True for ``path/to/file.py:NAME`` (a user's file), False for a registered name."""
    return ":" in spec and spec.split(":", 1)[0].endswith(".py")


_USER_MODULES: dict[str, Any] = {}  # resolved path + mtime + size -> module (a file is executed once per process)


def _import_user_file(path: Path) -> Any:
    """Import a user's controller file once per process; any fault at import (``sys.exit`` included) is a
    one-line :class:`ControllerSpecError`."""
    if not path.is_file():
        raise ControllerSpecError(f"controller file '{path}' does not exist")
    stat = path.stat()
    key = f"{path.resolve()}:{stat.st_mtime_ns}:{stat.st_size}"
    if key in _USER_MODULES:
        return _USER_MODULES[key]
    mod_name = f"_user_controller_{abs(hash(key))}"
    module_spec = importlib.util.spec_from_file_location(mod_name, path)
    if module_spec is None or module_spec.loader is None:
        raise ControllerSpecError(f"cannot import controller file '{path}'")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[mod_name] = module
    try:
        module_spec.loader.exec_module(module)
    except CONTROLLER_FAULTS as err:  # a user's file: report, do not crash (sys.exit at import included)
        sys.modules.pop(mod_name, None)
        raise ControllerSpecError(f"importing '{path}' failed: {fault_text(err)}") from None
    _USER_MODULES[key] = module
    return module


def load_controller_spec(spec: str, robot: str, params: ModelParameters | None = None, stage: str = "v2",
                         overrides: Mapping[str, Any] | Iterable[str] | None = None) -> Any:
    """A registered name, or ``path/to/file.py:NAME`` (an object with get_control, or a factory of the robot).

    A plain (unbatched) controller is deep-copied once per run by the simulator; one that cannot be copied is
    built once per run by its factory where the spec names one, and is otherwise a one-line error."""
    if not is_file_spec(spec):
        return make_controller(spec, robot, params=params, stage=stage, overrides=overrides)
    check_overrides(spec, overrides)  # a user's file takes none: raises if any are given
    path_text, attr = spec.rsplit(":", 1)
    path = Path(path_text)
    module = _import_user_file(path)
    if not hasattr(module, attr):
        raise ControllerSpecError(f"'{path}' has no object named '{attr}'")
    obj = getattr(module, attr)
    if not isinstance(obj, type) and _is_controller(obj):
        obj = _adapt(spec, obj)
        _check_copyable(spec, obj, factory=False)
        return obj
    if callable(obj):
        made = _call_factory(spec, obj, robot)
        if not _check_copyable(spec, made, factory=True):
            return FactoryPerRun(spec, obj, robot, made)
        return made
    raise ControllerSpecError(f"'{spec}' is neither a controller (get_control(t, x), or the reference's "
                              "get_control_output(x, t)) nor a factory of one")


def _call_factory(spec: str, factory: Any, robot: str) -> Any:
    try:
        made = factory(robot)
    except CONTROLLER_FAULTS as err:
        raise ControllerSpecError(f"'{spec}' raised {fault_text(err)} when called with '{robot}'") from None
    if not _is_controller(made):
        raise ControllerSpecError(f"'{spec}' returned {type(made).__name__}, which has neither get_control(t, x) "
                                  "nor the reference's get_control_output(x, t)")
    return _adapt(spec, made)


def _adapt(spec: str, obj: Any) -> Any:
    """``obj`` in this protocol (a reference-style controller wrapped), or a one-line error."""
    from simulator.controller import NotAController, as_controller

    try:
        return as_controller(obj, f"'{spec}'")
    except NotAController as err:
        raise ControllerSpecError(str(err)) from None


def _check_copyable(spec: str, obj: Any, factory: bool) -> bool:
    """True if ``obj`` can be given one copy per run (batch controllers need none). A plain controller that
    cannot be deep-copied: False for a factory's product, else :class:`ControllerSpecError`."""
    from simulator.controller import has_batch

    if has_batch(obj):
        return True
    try:
        copy.deepcopy(obj)
    except CONTROLLER_FAULTS as err:
        if factory:
            return False
        raise ControllerSpecError(
            f"'{spec}' cannot be deep-copied ({fault_text(err)}), and every run needs its own copy: give a factory "
            "of the robot name instead (def make(robot): return MyController()), or a batch controller"
        ) from None
    return True


class FactoryPerRun:
    """A plain controller that cannot be deep-copied, made by its factory: every copy the simulator takes (one per
    run) is a fresh instance from the factory."""

    def __init__(self, spec: str, factory: Any, robot: str, instance: Any = None):
        self._spec, self._factory, self._robot = spec, factory, robot
        self._inner = _call_factory(spec, factory, robot) if instance is None else instance
        self.get_control = self._inner.get_control
        reset = getattr(self._inner, "reset", None)
        if callable(reset):
            self.reset = reset

    def __deepcopy__(self, memo: dict) -> FactoryPerRun:
        return FactoryPerRun(self._spec, self._factory, self._robot)


def _is_controller(obj: Any) -> bool:
    from simulator.controller import is_controller

    return is_controller(obj)
