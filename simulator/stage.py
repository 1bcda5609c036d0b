"""Stage definitions: one YAML file is the whole definition of a stage (``simulator/stages/{v2,v3,hw}.yml``, or a
user's copy given by path). ``load_stage("v2")`` / ``load_stage("my_stage.yml")``.

A stage fixes the plant (identified model + overrides + per-robot torque limits), the simulation (integrator,
dt, horizon, start and goal), and the scoring rules of its ``kind``:

* ``v2``: performance weights and normalisations, the six robustness sweeps (benchmark.md C);
* ``v3``: the global-policy test of stages.md V3 (60 s runs, random resets by a PID, uptime score), section ``v3``;
* ``hw``: the hardware-like stage of stages.md HW (identified plant, experiments with pulses on both joints,
  noise and delay), section ``hw``.

Every file is validated when it is loaded: a missing or unknown key, a value of the wrong type, a non-positive
step, an unknown kind or integrator raise :class:`StageError` with one line naming the file and the key. A loaded
stage carries the sha256 of its file's bytes (``Stage.sha256``) so results can name exactly what they ran.

A file is parsed and validated once per process: a packaged stage by name, a user's file by its resolved path and
the sha256 of its bytes (which are read again on every load, so an edited file is parsed again). Every loaded
:class:`Stage` gets its own copy of the contents (``raw``): changing it cannot change what the next load returns.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from simulator.errors import ParameterError, StageError, YAMLInputError, one_line, shown
from simulator.parameters import KEYS, ModelParameters
from simulator.validate import Checker, regular_file
from simulator.yaml_loader import load_yaml

KINDS = ("v2", "v3", "hw")
ROBOTS = ("pendubot", "acrobot")


@dataclasses.dataclass(frozen=True)
class Stage:
    """A loaded stage. ``raw`` holds the whole (validated) file; typed fields the values every part needs."""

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
    kind: str = "v2"
    sha256: str = ""  # of the stage file's bytes

    def _parameters(self, robot: str, extra: Mapping[str, Any] | None) -> ModelParameters:
        if robot not in self.robots:
            raise StageError(f"unknown robot '{robot}' (valid: {', '.join(self.robots)})")
        base = _model_file(self.raw["model"])
        values = base.to_dict() | dict(self.raw.get("overrides", {})) | dict(extra or {}) | dict(self.raw["robots"][robot])
        return ModelParameters.from_dict(values, source=f"the {robot} plant of stage {self.name}")

    def robot_parameters(self, robot: str) -> ModelParameters:
        """The nominal plant of ``robot`` in this stage (the scoring model; its torque limits make the robot)."""
        return self._parameters(robot, None)

    def controller_parameters(self, robot: str) -> ModelParameters:
        """The plant the controllers are built for: the stage's robot, or for a ``hw`` stage the design model
        (``hw.controller_overrides`` applied to the stage's model), since a controller does not know the robot."""
        if self.kind == "hw":
            return self._parameters(robot, self.raw["hw"].get("controller_overrides"))
        return self.robot_parameters(robot)

    def _section(self, key: str, kinds: tuple[str, ...]) -> dict[str, Any]:
        if self.kind not in kinds or key not in self.raw:
            raise StageError(f"stage '{self.name}' is of kind {self.kind}: it has no '{key}' section "
                             f"(that needs a stage of kind {' or '.join(kinds)})")
        return self.raw[key]

    @property
    def performance(self) -> dict[str, Any]:
        return self._section("performance", ("v2", "hw"))

    @property
    def robustness(self) -> dict[str, Any]:
        return self._section("robustness", ("v2",))

    @property
    def v3(self) -> dict[str, Any]:
        return self._section("v3", ("v3",))

    @property
    def hw(self) -> dict[str, Any]:
        return self._section("hw", ("hw",))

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
    """Names of the packaged stages: v2, v3, hw first, then any others alphabetically."""
    folder = resources.files("simulator").joinpath("stages")
    names = [p.name[:-4] for p in folder.iterdir() if p.name.endswith(".yml")]
    return sorted(names, key=lambda n: (KINDS.index(n) if n in KINDS else len(KINDS), n))


def available_models() -> list[str]:
    folder = resources.files("simulator").joinpath("data")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".yml"))


@functools.cache
def _model_file(name: str) -> ModelParameters:
    text = resources.files("simulator").joinpath(f"data/{name}.yml").read_text()
    return ModelParameters.from_dict(load_yaml(text, f"simulator/data/{name}.yml"), source=f"{name}.yml")


# ------------------------------------------------------------------------------------------------ validation
def _check_performance(c: Checker, perf: Any) -> None:
    from_names = ("swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost", "max_torque",
                  "integrated_torque")
    c.mapping(perf, "performance", ("weights", "normalisations"), ("height_fraction", "score_version"))
    if "height_fraction" in perf:
        c.number(perf["height_fraction"], "performance.height_fraction", positive=True, high=1.0)
    if "score_version" in perf:
        c.text(perf["score_version"], "performance.score_version", ("v1", "v2"))
    c.mapping(perf["weights"], "performance.weights", (), from_names)
    c.mapping(perf["normalisations"], "performance.normalisations", (), from_names)
    for k, v in perf["weights"].items():
        c.number(v, f"performance.weights.{k}", low=0.0)
        if float(v) != 0.0 and k not in perf["normalisations"]:
            c.fail(f"performance.normalisations.{k}", "is missing (its weight is not zero)")
    for k, v in perf["normalisations"].items():
        c.number(v, f"performance.normalisations.{k}", positive=True)


#: the stated maxima of a stage file's counts (docs/trust.md): levels of a sweep (and pulses per joint, resets per
#: run), repetitions (and perturbation profiles, v3 repetitions, hw experiments), steps of one run
MAX_LEVELS = 1000
MAX_REPETITIONS = 1000
MAX_STEPS = 50_000


def _check_sweep(c: Checker, data: Any, key: str, extra: tuple[str, ...] = (), reps: bool = False) -> None:
    c.mapping(data, key, ("lo", "hi", "n") + (("repetitions",) if reps else ()) + extra)
    c.number(data["lo"], f"{key}.lo")
    c.number(data["hi"], f"{key}.hi")
    c.number(data["n"], f"{key}.n", positive=True, integer=True, high=MAX_LEVELS)
    if reps:
        c.number(data["repetitions"], f"{key}.repetitions", positive=True, integer=True, high=MAX_REPETITIONS)


def _check_pulses(c: Checker, data: Any, key: str, required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    c.mapping(data, key, required, optional)
    c.number(data["n_per_joint"], f"{key}.n_per_joint", positive=True, integer=True, high=MAX_LEVELS)
    c.number(data["min_t_dist"], f"{key}.min_t_dist", low=0.0)
    c.interval(data["sigma"], f"{key}.sigma", positive=True)
    c.interval(data["amplitude"], f"{key}.amplitude", low=0.0)


def _check_robustness(c: Checker, rob: Any) -> None:
    c.mapping(rob, "robustness", ("success_epsilon", "cost", "model", "measurement_noise", "torque_noise",
                                  "responsiveness", "delay", "perturbation"), ("noise_success_fraction",))
    c.numbers(rob["success_epsilon"], "robustness.success_epsilon", 4, positive=True)
    cost = c.mapping(rob["cost"], "robustness.cost", ("Q", "R", "Qf"))
    for k, n in (("Q", 4), ("R", 2), ("Qf", 4)):
        c.numbers(cost[k], f"robustness.cost.{k}", n, low=0.0)
    if "noise_success_fraction" in rob:
        f = c.number(rob["noise_success_fraction"], "robustness.noise_success_fraction", low=0.0)
        if f >= 1.0:
            c.fail("robustness.noise_success_fraction", f"must be below 1, got {f!r}")
    model = c.mapping(rob["model"], "robustness.model", ("n_values", "parameters"))
    c.number(model["n_values"], "robustness.model.n_values", positive=True, integer=True)
    if not isinstance(model["parameters"], list) or not model["parameters"]:
        c.fail("robustness.model.parameters", f"must be a non-empty list, got {shown(model['parameters'])}")
    swept = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2", "r1", "r2", "m1", "l1", "l2", "g")
    for i, p in enumerate(model["parameters"]):
        key = f"robustness.model.parameters[{i}]"
        c.mapping(p, key, ("name", "kind", "lo", "hi"))
        c.text(p["name"], f"{key}.name", swept)
        c.text(p["kind"], f"{key}.kind", ("linspace", "relative"))
        c.number(p["lo"], f"{key}.lo")
        c.number(p["hi"], f"{key}.hi")
    _check_sweep(c, rob["measurement_noise"], "robustness.measurement_noise", ("mode",), reps=True)
    c.text(rob["measurement_noise"]["mode"], "robustness.measurement_noise.mode", ("vel", "posvel"))
    _check_sweep(c, rob["torque_noise"], "robustness.torque_noise", reps=True)
    _check_sweep(c, rob["responsiveness"], "robustness.responsiveness")
    _check_sweep(c, rob["delay"], "robustness.delay", ("mode",))
    c.text(rob["delay"]["mode"], "robustness.delay.mode", ("vel", "posvel"))
    _check_pulses(c, rob["perturbation"], "robustness.perturbation",
                  ("n_profiles", "n_per_joint", "min_t_dist", "sigma", "amplitude"), ("passive_joint_effect",))
    c.number(rob["perturbation"]["n_profiles"], "robustness.perturbation.n_profiles", low=0.0, integer=True,
             high=MAX_REPETITIONS)
    if "passive_joint_effect" in rob["perturbation"]:
        c.flag(rob["perturbation"]["passive_joint_effect"], "robustness.perturbation.passive_joint_effect")


def _check_v3(c: Checker, v3: Any) -> None:
    c.mapping(v3, "v3", ("plant_torque_limit", "controller_passive_limit", "n_resets", "reset_length",
                         "reset_jitter", "n_targets_factor", "pid", "repetitions", "height_fraction",
                         "swingup_deadtime"))
    c.numbers(v3["plant_torque_limit"], "v3.plant_torque_limit", 2, low=0.0)
    c.number(v3["controller_passive_limit"], "v3.controller_passive_limit", low=0.0)
    c.number(v3["n_resets"], "v3.n_resets", low=0.0, integer=True, high=MAX_LEVELS)
    c.number(v3["reset_length"], "v3.reset_length", positive=True)
    c.number(v3["reset_jitter"], "v3.reset_jitter", low=0.0)
    c.number(v3["n_targets_factor"], "v3.n_targets_factor", positive=True, integer=True)
    pid = c.mapping(v3["pid"], "v3.pid", ("kp", "ki", "kd", "dt", "torque_limit", "gravity_compensation"))
    for k in ("kp", "ki", "kd"):
        c.number(pid[k], f"v3.pid.{k}")
    c.number(pid["dt"], "v3.pid.dt", positive=True)
    c.numbers(pid["torque_limit"], "v3.pid.torque_limit", 2, low=0.0)
    c.flag(pid["gravity_compensation"], "v3.pid.gravity_compensation")
    c.number(v3["repetitions"], "v3.repetitions", positive=True, integer=True, high=MAX_REPETITIONS)
    c.number(v3["height_fraction"], "v3.height_fraction", positive=True, high=1.0)
    c.number(v3["swingup_deadtime"], "v3.swingup_deadtime", low=0.0)


def _check_hw(c: Checker, hw: Any) -> None:
    c.mapping(hw, "hw", ("n_experiments", "controller_passive_limit", "pulses", "measurement_noise", "delay",
                         "responsiveness"), ("controller_overrides",))
    c.number(hw["n_experiments"], "hw.n_experiments", positive=True, integer=True, high=MAX_REPETITIONS)
    c.number(hw["controller_passive_limit"], "hw.controller_passive_limit", low=0.0)
    _check_pulses(c, hw["pulses"], "hw.pulses", ("n_per_joint", "min_t_dist", "sigma", "amplitude", "on_both_joints"), ())
    c.flag(hw["pulses"]["on_both_joints"], "hw.pulses.on_both_joints")
    mn = c.mapping(hw["measurement_noise"], "hw.measurement_noise", ("mode", "sigma"))
    c.text(mn["mode"], "hw.measurement_noise.mode", ("vel", "posvel"))
    c.number(mn["sigma"], "hw.measurement_noise.sigma", low=0.0)
    dl = c.mapping(hw["delay"], "hw.delay", ("mode", "seconds"))
    c.text(dl["mode"], "hw.delay.mode", ("vel", "posvel"))
    c.number(dl["seconds"], "hw.delay.seconds", low=0.0)
    rs = c.mapping(hw["responsiveness"], "hw.responsiveness", ("k",))
    c.number(rs["k"], "hw.responsiveness.k")
    if "controller_overrides" in hw:
        c.numbers_by_key(hw["controller_overrides"], "hw.controller_overrides", KEYS, "model parameter")


_KIND_SECTIONS: dict[str, tuple[tuple[str, ...], Callable[[Checker, dict], None]]] = {
    "v2": (("performance", "robustness"), lambda c, raw: (_check_performance(c, raw["performance"]),
                                                         _check_robustness(c, raw["robustness"]))),
    "v3": (("v3",), lambda c, raw: _check_v3(c, raw["v3"])),
    "hw": (("performance", "hw"), lambda c, raw: (_check_performance(c, raw["performance"]), _check_hw(c, raw["hw"]))),
}
_COMMON = ("name", "kind", "model", "robots", "dt", "t_final", "x0", "goal")
_COMMON_OPTIONAL = ("description", "overrides", "integrator", "t0")


def validate(raw: Any, where: str) -> dict[str, Any]:
    """Check a stage file's contents (module docstring); returns it unchanged or raises :class:`StageError`."""
    from simulator.integrators import INTEGRATORS

    c = Checker(f"stage file {where}", StageError)
    if not isinstance(raw, dict):
        raise StageError(one_line(f"stage file {where}: expected a mapping of stage keys, got {shown(raw)}"))
    kind = c.text(raw.get("kind"), "kind", KINDS) if "kind" in raw else c.fail("kind", "is missing")
    sections, check_sections = _KIND_SECTIONS[kind]
    c.mapping(raw, "", _COMMON + sections, _COMMON_OPTIONAL)
    c.text(raw["name"], "name")
    if "description" in raw:
        c.text(raw["description"], "description")
    c.text(raw["model"], "model", tuple(available_models()))
    if "overrides" in raw:
        c.numbers_by_key(raw["overrides"], "overrides", KEYS, "model parameter")
    robots = c.mapping(raw["robots"], "robots", (), ROBOTS)
    if not robots:
        c.fail("robots", "must name at least one robot (pendubot, acrobot)")
    for robot, limits in robots.items():
        c.mapping(limits, f"robots.{robot}", ("tl1", "tl2"))
        c.number(limits["tl1"], f"robots.{robot}.tl1", low=0.0)
        c.number(limits["tl2"], f"robots.{robot}.tl2", low=0.0)
    if "integrator" in raw:
        c.text(raw["integrator"], "integrator", tuple(INTEGRATORS))
    c.number(raw["dt"], "dt", positive=True)
    t0 = c.number(raw.get("t0", 0.0), "t0")
    t_final = c.number(raw["t_final"], "t_final")
    if t_final <= t0:
        c.fail("t_final", f"must be after t0 ({t0:g} s), got {t_final!r}")
    steps = (t_final - t0) / float(raw["dt"])
    if steps > MAX_STEPS:  # a chunk of 210 runs keeps about 100 bytes per run and step: 1 GB at the maximum
        c.fail("dt", f"makes {steps:.3g} steps per run ({t_final - t0:g} s at {raw['dt']!r} s), more than the "
                     f"{MAX_STEPS} allowed (a chunk of runs would need about {steps * 210 * 100 / 1e9:.3g} GB)")
    c.numbers(raw["x0"], "x0", 4)
    c.numbers(raw["goal"], "goal", 4)
    check_sections(c, raw)
    stage = _build(raw, where, "", "")
    for robot in robots:  # the plants must be valid parameter sets (checked, not handed out: not through
        try:  # robot_parameters, which simulator.robot.sealed_plant guards)
            stage._parameters(robot, None)
            stage.controller_parameters(robot)
        except ParameterError as err:
            raise StageError(one_line(f"stage file {where}: {err}")) from None
    return raw


def _build(raw: dict[str, Any], source: str, sha: str, where: str) -> Stage:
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
        kind=str(raw["kind"]),
        sha256=sha,
    )


def _parse(data: bytes, where: str, packaged: str | None = None) -> Any:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StageError(one_line(f"stage file {where}: not a UTF-8 text file (byte {err.start})")) from None
    try:
        return load_yaml(text, packaged)
    except YAMLInputError as err:
        raise StageError(one_line(f"stage file {where}: not valid yaml ({err})")) from None


def is_stage_path(name_or_path: str | Path) -> bool:
    """True if ``name_or_path`` names a file (ends in .yml/.yaml or contains a path separator)."""
    text = str(name_or_path)
    return text.endswith((".yml", ".yaml")) or "/" in text or "\\" in text


def load_stage(name_or_path: str | Path = "v2") -> Stage:
    """Load and validate a stage by name (``v2``, ``v3``, ``hw``) or from a yml path (a user's stage file)."""
    if is_stage_path(name_or_path):
        path = Path(str(name_or_path)).expanduser()
        if path.exists():
            regular_file(path, "a stage file", StageError, 1 << 20)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise StageError(one_line(f"stage file {path} does not exist")) from None
        except OSError as err:
            raise StageError(one_line(f"stage file {path}: cannot read it ({err.strerror or err})")) from None
        return _load_bytes(data, str(path.resolve()), str(path))
    name = str(name_or_path)
    if name not in available_stages():
        raise StageError(one_line(f"unknown stage '{name}' (valid: {', '.join(available_stages())}, "
                                  "or a path to a stage .yml file)"))
    raw, sha = _builtin(name)
    return _build(copy.deepcopy(raw), name, sha, f"{name}.yml")


def load_stage_of_kind(stage: Stage | str | Path, kind: str) -> Stage:
    """``stage`` (a Stage, name or path) loaded, or a one-line StageError if it is not of ``kind``."""
    st = stage if isinstance(stage, Stage) else load_stage(stage)
    if st.kind != kind:
        raise StageError(one_line(f"stage '{st.name}' is of kind {st.kind}, not {kind}"))
    return st


def stage_from_dict(raw: Any, source: str, label: str | None = None, sha256: str = "") -> Stage:
    """A validated :class:`Stage` from a stage file's content (e.g. sent to a remote worker, with the file's
    ``sha256``); ``source`` as :func:`load_stage` records it."""
    where = label or source
    return _build(validate(raw, where), source, sha256, where)


@functools.cache
def _builtin(name: str) -> tuple[dict[str, Any], str]:
    """A packaged stage file, validated once per process: (contents, sha256)."""
    data = resources.files("simulator").joinpath(f"stages/{name}.yml").read_bytes()
    return validate(_parse(data, f"{name}.yml", packaged=f"simulator/stages/{name}.yml"), f"{name}.yml"), hashlib.sha256(data).hexdigest()


#: the validated contents of the users' stage files loaded in this process, by (resolved path, sha256 of the bytes);
#: at most _FILES_KEPT of them (when full it starts over: one dict operation, safe beside other threads), each handed
#: out as a copy
_FILES: dict[tuple[str, str], dict[str, Any]] = {}
_FILES_KEPT = 32


def _load_bytes(data: bytes, source: str, where: str) -> Stage:
    sha = hashlib.sha256(data).hexdigest()
    raw = _FILES.get((source, sha))
    if raw is None:
        raw = validate(_parse(data, where), where)  # an invalid file raises here: errors are never cached
        if len(_FILES) >= _FILES_KEPT:
            _FILES.clear()
        _FILES[(source, sha)] = raw
    return _build(copy.deepcopy(raw), source, sha, where)
