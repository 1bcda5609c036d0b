"""The MC-PILCO deployment assembled from its options (:mod:`.options`): the registry's module for ``mcpilco``,
``mcpilco_report``, ``mcpilco_hw`` and ``mcpilco_global``, whose options are one YAML each beside this module.

What runs, in the order a measured state meets it (each part present where its option is set):

1. the delay compensation (:mod:`.delay`, ``delay_compensation``) and the velocities from the positions
   (:mod:`controllers.velocity_estimate`, ``velocity_from_positions``): the state the controller sees;
2. the switch (:class:`~.fused.FusedDeployment`): the LQR of ``controllers/lqr.yml`` (or ``lqr_Q`` / ``lqr_R``),
   designed on the nominal model, inside the switch level ``rho_factor`` x its computed region of attraction, fed
   the state ``lqr_lead`` s ahead (:mod:`.lead`); back to the policy outside ``switch_back_distance`` /
   ``switch_back_rho_factor``;
3. off the LQR, the policy's 50 Hz hold (:mod:`.hold`): the policy, or from ``recovery_after`` s on the recovery
   policy, each behind its energy brake (:mod:`.brake`) and, with ``balance_head_level``, with the stabiliser's
   LQR gain as its balance head (:func:`gated_head`);
4. the rate limit on the torque (:mod:`controllers.rate_limit`, ``rate_limit``, ``rate_limit_lqr_steps``).

:func:`build` steps 2-4 in two compiled calls; :func:`build_composed` composes the same controller of the general
parts (the reference form; the torques agree bit for bit, tests/test_mcpilco_fused.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from controllers.lqr import LQRController
from controllers.mcpilco.deployment.brake import EnergyBrake
from controllers.mcpilco.deployment.delay import DelayCompensation
from controllers.mcpilco.deployment.fused import FusedDeployment
from controllers.mcpilco.deployment.hold import PolicyController
from controllers.mcpilco.deployment.lead import LeadLQR
from controllers.mcpilco.deployment.learnt import LearntLQR
from controllers.mcpilco.deployment.options import HOLD_MODES, DeploymentOptions
from controllers.mcpilco.policy.files import load_policy
from controllers.mcpilco.policy.sum_of_gaussians import NumpyPolicy
from controllers.rate_limit import RateLimited
from controllers.registry import controller_config
from controllers.roa import region_of_attraction
from controllers.switching import SwitchingController, in_region
from controllers.velocity_estimate import VelocityFromPositions
from simulator.errors import DeploymentOptionsError, HarnessError, YAMLInputError
from simulator.parameters import ModelParameters
from simulator.yaml_loader import load_yaml

PROJECT_ROOT = Path(__file__).resolve().parents[3]
#: the options' types and which take null, for the registry's ``--set`` checks (controllers/registry.py)
OPTION_TYPES = DeploymentOptions.option_types()
NULLABLE_OPTIONS = DeploymentOptions.nullable()


def _policy_dir() -> Path:
    """The shipped policies: the ``trained_policies`` package (installed with the wheel, or the checkout's)."""
    try:
        return Path(str(resources.files("trained_policies")))
    except ModuleNotFoundError:  # an editable install made before trained_policies/ became a package
        return PROJECT_ROOT / "trained_policies"


POLICY_DIR = _policy_dir()


def options(config: DeploymentOptions | Mapping[str, Any], robot: str | None = None) -> DeploymentOptions:
    """The deployment's options: ``config`` as it is, or a merged mapping (the registered YAML and the overrides)
    checked into :class:`~controllers.mcpilco.deployment.options.DeploymentOptions`; with ``deployment`` set, the
    options of that training run's ``deployment.yml`` for ``robot`` (:func:`deployment_file_options`)."""
    if isinstance(config, DeploymentOptions):
        opts = config
    else:
        opts = DeploymentOptions.from_mapping(config, "MC-PILCO deployment")
    if opts.deployment is None:
        return opts
    return deployment_file_options(opts.deployment, robot)


def deployment_file(given: str) -> Path:
    """The ``deployment.yml`` of option ``deployment``: the file, or the one in the folder given."""
    path = Path(given).expanduser().resolve()
    return path / "deployment.yml" if path.is_dir() else path


def deployment_file_options(given: str, robot: str | None) -> DeploymentOptions:
    """The options a training run wrote (``DIR/deployment.yml``: a section per robot, as a registered YAML): its
    ``robot``'s section (None: its only one), policy files relative to the file. A missing or bad file, another
    robot's deployment: :class:`DeploymentOptionsError` (one line)."""
    path = deployment_file(given)
    if not path.is_file():
        raise DeploymentOptionsError(f"deployment '{given}': no deployment.yml there (the folder a training run "
                                     "wrote with --out)")
    try:
        raw = load_yaml(path.read_text(encoding="utf-8"), str(path))
    except (OSError, UnicodeDecodeError, YAMLInputError) as err:
        raise DeploymentOptionsError(f"deployment '{given}': {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict) or not raw or not all(isinstance(v, dict) for v in raw.values()):
        raise DeploymentOptionsError(f"deployment '{path}': expected a mapping of robots to their options")
    if robot is None and len(raw) == 1:
        robot = next(iter(raw))
    if robot not in raw:
        raise DeploymentOptionsError(f"deployment '{path}' is for {', '.join(map(str, raw))}, not {robot}")
    section = dict(raw[robot])
    if section.get("deployment") is not None:
        raise DeploymentOptionsError(f"deployment '{path}': a deployment file cannot name another deployment")
    for key in ("policy", "recovery_policy"):
        if isinstance(section.get(key), str) and not Path(section[key]).expanduser().is_absolute():
            section[key] = str(path.parent / section[key])
    return DeploymentOptions.from_mapping(section, str(path))


def resolve(given: str) -> Path:
    """A policy file option: absolute, relative to the current folder (a user's file), or a shipped file relative
    to the project root."""
    path = Path(given).expanduser()
    if path.is_absolute() or path.exists():
        return path.resolve()
    return PROJECT_ROOT / path


def policy_path(robot: str, config: DeploymentOptions | Mapping[str, Any]) -> Path:
    """The configured policy file."""
    return resolve(options(config, robot).policy)


def recovery_path(config: DeploymentOptions | Mapping[str, Any]) -> Path | None:
    """The configured recovery policy file, or None."""
    given = options(config).recovery_policy
    return None if given is None else resolve(given)


def data_files(robot: str, config: DeploymentOptions | Mapping[str, Any]) -> list[Path]:
    """The files this controller reads besides the code: the policy npz and its json (checkpoint fingerprint), and
    the recovery policy's."""
    given = None if isinstance(config, DeploymentOptions) else config.get("deployment")
    opts = options(config, robot)
    paths = [policy_path(robot, opts), recovery_path(opts)]
    extra = [] if given is None else [deployment_file(given)]
    return [q for p in paths if p is not None for q in (p, p.with_suffix(".json"))] + extra


def stabiliser_design(robot: str, opts: DeploymentOptions) -> tuple[list[float], list[float]]:
    """The deployment's stabiliser design: its Q and R (``lqr_Q`` / ``lqr_R``, null: ``controllers/lqr.yml``'s)."""
    lcfg = controller_config("lqr", robot)
    Q = lcfg["Q"] if opts.lqr_Q is None else list(opts.lqr_Q)
    R = lcfg["R"] if opts.lqr_R is None else list(opts.lqr_R)
    return Q, R


def gated_head(robot: str, params: ModelParameters,
               config: DeploymentOptions | Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """``balance_head_level`` (null: None): the balance head both policies get in place of their own, as
    (gain k [4], gate precision W [4, 4]) for
    :meth:`~controllers.mcpilco.policy.sum_of_gaussians.NumpyPolicy.with_gated_head`. It is the stabiliser's design
    (Q, R as the LQR's) on the prior-mean model, the nominal plant's equations linearised at the top in continuous
    time: k = -K of the actuated joint, and the gate exp(-1/2 e^T W e) with W = S / (level rho), S the Riccati
    matrix and rho its computed region of attraction (:func:`controllers.roa.region_of_attraction`), so the gate is
    exp(-1/2) on the boundary of ``level`` x that region. Computed from the equations alone, no data."""
    opts = options(config, robot)
    if opts.balance_head_level is None:
        return None
    Q, R = stabiliser_design(robot, opts)
    lqr = LQRController(params, Q=Q, R=R, goal=(np.pi, 0.0, 0.0, 0.0))
    active = 0 if params.actuation[0] == 1.0 else 1
    rho = float(region_of_attraction(robot, params=params, Q=Q, R=R))
    return -np.asarray(lqr.K, dtype=float)[active], np.asarray(lqr.S, dtype=float) / (opts.balance_head_level * rho)


def _parts(robot: str, params: ModelParameters, config: DeploymentOptions | Mapping[str, Any]) -> dict[str, Any]:
    """The deployment's pieces for ``robot``: the policy controller ``first``, the LQR ``lqr`` (None with
    ``use_lqr: false``), the switch level ``rho``, the switch backs ``back`` (rad) and ``back_rho`` (x rho), the
    rate limit ``rate`` and its ``lqr_steps``, the velocity blend, the policy's json ``meta``."""
    opts = options(config, robot)
    arrays, meta = load_policy(policy_path(robot, opts))
    u_max = float(opts.u_max or meta.get("u_max") or 1.5)
    active = 0 if params.actuation[0] == 1.0 else 1
    head = gated_head(robot, params, opts)
    fn = NumpyPolicy.from_arrays(arrays, u_max)
    if head is not None:
        fn = fn.with_gated_head(*head)
    gate = opts.brake_head_gate
    if opts.brake_energy is not None:
        fn = EnergyBrake(fn, params, active, opts.brake_energy, float(opts.brake_torque or u_max), gate)
    mode = str(opts.hold_mode or meta.get("hold_mode") or "zoh")
    if mode not in HOLD_MODES:
        raise HarnessError(f"hold_mode must be one of {', '.join(HOLD_MODES)}, got {mode!r} (the policy's json)")
    later, later_from, recovery = None, np.inf, recovery_path(opts)
    if recovery is not None:
        r_arrays, r_meta = load_policy(recovery)
        r_max = float(r_meta.get("u_max") or 1.5)
        later = NumpyPolicy.from_arrays(r_arrays, r_max)
        if head is not None:
            later = later.with_gated_head(*head)
        if opts.recovery_brake_energy is not None:
            later = EnergyBrake(later, params, active, opts.recovery_brake_energy, float(opts.brake_torque or r_max),
                                gate)
        later_from = opts.recovery_after if opts.recovery_after is not None else 0.0
    first = PolicyController(fn, active, opts.hold_steps, mode, later, later_from)
    parts: dict[str, Any] = {"first": first, "lqr": None, "rho": None, "back": None, "back_rho": None, "meta": meta,
                             "velocity_blend": opts.velocity_from_positions, "rate": opts.rate_limit,
                             "lqr_steps": opts.rate_limit_lqr_steps}
    if not opts.use_lqr:
        parts["lqr_steps"] = None  # use_lqr: false, the policy alone: the limit acts on every step
        return parts
    lcfg = controller_config("lqr", robot)
    if opts.stabiliser_K is not None:  # learnt with the robot: its gain, form and level as trained
        parts["lqr"] = LearntLQR(opts.stabiliser_K, opts.stabiliser_S, opts.stabiliser_limit,
                                 goal=lcfg.get("goal", (np.pi, 0.0, 0.0, 0.0)),
                                 cost_to_go_cut=lcfg.get("cost_to_go_cut", 1000.0),
                                 failure_value=lcfg.get("failure_value", 0.0))
        parts["rho"] = float(opts.rho) * opts.rho_factor
        parts["back"], parts["back_rho"] = opts.switch_back_distance, opts.switch_back_rho_factor
        return parts
    Q, R = stabiliser_design(robot, opts)  # the deployment's own stabiliser, if given
    parts["lqr"] = LQRController(
        params,
        Q=Q,
        R=R,
        goal=lcfg.get("goal", (np.pi, 0.0, 0.0, 0.0)),
        cost_to_go_cut=lcfg.get("cost_to_go_cut", 1000.0),
        failure_value=lcfg.get("failure_value", 0.0),
    )
    parts["rho"] = float(opts.rho or region_of_attraction(robot, params=params, Q=Q, R=R)) * opts.rho_factor
    if opts.lqr_lead is not None:  # the same ROA and switch: only the LQR's input leads
        parts["lqr"] = LeadLQR(parts["lqr"], opts.lqr_lead)
    parts["back"] = opts.switch_back_distance
    parts["back_rho"] = opts.switch_back_rho_factor
    return parts


def build(robot: str, params: ModelParameters, config: DeploymentOptions | Mapping[str, Any]) -> Any:
    """Policy + LQR switching controller for ``robot`` (the options of a registered deployment's YAML), stepped in
    two compiled calls (:class:`~controllers.mcpilco.deployment.fused.FusedDeployment`; bit for bit
    :func:`build_composed`'s torques)."""
    opts = options(config, robot)
    p = _parts(robot, params, opts)
    back_level = None if p["back_rho"] is None else p["back_rho"] * p["rho"]
    ctrl = FusedDeployment(p["first"], p["lqr"], p["rho"], p["back"], back_level, p["rate"], p["lqr_steps"])
    ctrl.policy_meta = p["meta"]
    return _delay_compensated(_velocity_estimate(ctrl, p["velocity_blend"]), params, opts)


def build_composed(robot: str, params: ModelParameters, config: DeploymentOptions | Mapping[str, Any]) -> Any:
    """The same controller composed of general parts (the reference form of :func:`build`): the policy controller,
    switched to the LQR by :class:`controllers.switching.SwitchingController` inside the region ``rho``, behind
    :class:`controllers.rate_limit.RateLimited`."""
    opts = options(config, robot)
    p = _parts(robot, params, opts)
    first, lqr, rho = p["first"], p["lqr"], p["rho"]
    if lqr is None:
        return _delay_compensated(_velocity_estimate(_rate_limited(first, p["rate"], None), p["velocity_blend"]),
                                  params, opts)
    to_first = None
    back, back_rho = p["back"], p["back_rho"]
    if back is not None or back_rho is not None:
        inside = None if back_rho is None else in_region(lqr.S, back_rho * rho, lqr.goal)

        def to_first(t: float, X: np.ndarray) -> np.ndarray:
            out = np.zeros(len(X), dtype=bool)
            if back is not None:
                out |= np.abs(np.mod(X[:, 0], 2.0 * np.pi) - np.pi) > back
            if inside is not None:
                out |= ~inside(t, X)
            return out

    ctrl = SwitchingController(first, lqr, in_region(lqr.S, rho, lqr.goal), to_first)
    ctrl.policy_meta = p["meta"]
    ctrl.rho = rho
    return _delay_compensated(_velocity_estimate(_rate_limited(ctrl, p["rate"], p["lqr_steps"]),
                                                 p["velocity_blend"]), params, opts)


def _delay_compensated(ctrl: Any, params: ModelParameters, opts: DeploymentOptions) -> Any:
    """``ctrl`` behind the delay's identification and prediction (:mod:`controllers.mcpilco.deployment.delay`), up to
    ``delay_compensation`` steps (None: off)."""
    if opts.delay_compensation is None:
        return ctrl
    return DelayCompensation(ctrl, params, opts.delay_compensation)


def _velocity_estimate(ctrl: Any, blend: float | None) -> Any:
    """``ctrl`` fed with velocities from the positions (:mod:`controllers.velocity_estimate`; None: as measured)."""
    if blend is None:
        return ctrl
    return VelocityFromPositions(ctrl, blend)


def _rate_limited(ctrl: Any, step: float | None, lqr_steps: int | None) -> Any:
    """``ctrl`` behind the torque rate limit ``step`` (Nm per simulator step; None: none), on the policy and the
    first ``lqr_steps`` steps on the LQR (None: always)."""
    if step is None:
        return ctrl
    return RateLimited(ctrl, step, lqr_steps)
