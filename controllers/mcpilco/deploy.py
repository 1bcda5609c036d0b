"""Deployment of a trained MC-PILCO policy: the numpy policy with a zero-order hold, switched to the project's LQR
inside a switch region (baselines.md D.8, our own ROA). Registry names: ``mcpilco`` (the robust variant,
``deploy.yml``), ``mcpilco_report`` (the report-faithful variant, ``deploy_report.py`` / ``deploy_report.yml``) and
``mcpilco_global`` (the global v3 policy, ``deploy_global.py`` / ``deploy_global.yml``);
each variant's policy lives in ``trained_policies/<robot>/<variant>/``.

* :class:`PolicyController`: batch controller; per run a call counter (reset by ``reset_batch``), the held
  torque and (``hold_mode: ramp``, first-order hold) the previous command the ramp starts from. A new action is
  computed when the run's counter is a multiple of ``hold`` (10 simulator steps = 50 Hz,
  counted from the start of each run); the counter only advances on calls where the run uses the policy, so it
  freezes while the LQR is active (the reference's behaviour). No state is shared between runs or batches.
* :func:`build`: policy file (``trained_policies/<robot>/<variant>/policy.npz`` or a path given as ``policy``), the LQR of
  ``controllers/lqr.yml``, rho from :func:`controllers.roa.region_of_attraction` (times ``rho_factor``: the switch
  level relative to the computed ROA), and the switch back to the
  policy when the wrapped q1 is more than ``switch_back_distance`` rad from the top and/or when the state leaves
  the region ``switch_back_rho_factor`` x the switch level (null: never; used by ``mcpilco_global``); from
  ``recovery_after`` s on, new policy actions come from ``recovery_policy`` (null: none; e.g. the global v3 policy,
  which swings up from anywhere, behind its own energy brake ``recovery_brake_energy``), so a run whose first swing-up
  missed the switch region, or which the LQR lost, gets another try within the 10 s; the whole
  controller behind the torque rate limit ``rate_limit`` (:mod:`controllers.rate_limit`; null: none). ``lqr_Q`` /
  ``lqr_R`` (null: ``lqr.yml``'s) give the deployment its own stabiliser, with its own computed ROA (cached in
  ``controllers/data/roa_<robot>_<S hash>.json`` by ``python -m controllers.roa --robot R --R ...``).
  ``velocity_from_positions`` (null: off) feeds the whole controller velocities from the measured positions'
  difference quotient, blended with the measured velocities by this weight (:mod:`controllers.velocity_estimate`).
  ``lqr_lead`` (s; null: off) feeds the LQR alone the state predicted that far ahead
  (:mod:`controllers.mcpilco.lead`); the policy and the switch tests keep the measured state.
  ``delay_compensation`` (simulator steps; null: off) identifies a measurement delay of up to that many steps from
  the onset of the motion and feeds the whole controller the state predicted over it on the nominal plant
  (:mod:`controllers.mcpilco.delay`).
  ``balance_head_level`` (null: off) gives both policies, in place of their own balance heads, the stabiliser's
  design as a head: the LQR gain of ``lqr_Q`` / ``lqr_R`` on the nominal equations, gated by its Riccati ellipse at
  this many times its computed region of attraction (:func:`gated_head`), so that the policies alone hold the top.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from controllers.base import BatchController
from controllers.mcpilco.io import load_policy
from simulator.errors import HarnessError
from simulator.parameters import ModelParameters


def _kernels() -> Any:
    """The compiled kernels (numba), imported by the first controller, not with this module: the harness reads
    :func:`data_files` in a process that leaves the simulation to its workers."""
    from controllers.mcpilco import kernels

    return kernels


def _policy_dir() -> Path:
    """The shipped policies: the ``trained_policies`` package (installed with the wheel, or the checkout's)."""
    from importlib import resources

    try:
        return Path(str(resources.files("trained_policies")))
    except ModuleNotFoundError:  # an editable install made before trained_policies/ became a package
        return Path(__file__).resolve().parents[2] / "trained_policies"


POLICY_DIR = _policy_dir()
HOLD_MODES = ("zoh", "ramp")  # zero-order hold / first-order hold (ramp) of the policy's commands


class PolicyController(BatchController):
    """Hold of ``fn`` (states [m, 4] -> active torques [m]) on joint ``active`` (0 or 1). ``mode`` ``zoh``: the
    new command is applied for the ``hold`` steps; ``ramp`` (first-order hold): at sub-step j = 0 .. hold-1 of a
    control period the applied command is ``(1 - a) prev + a new``, a = (j + 1) / hold (:func:`controllers.mcpilco.kernels.ramp_output`), with
    ``prev`` the run's previous command (0 at the start of each run), so it reaches the new command exactly at the
    period's last step. While a run is on the LQR its counter and both commands stay frozen, as in ``zoh``."""

    supports_active = True
    pause_kind = "masked"

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], active: int, hold: int = 10, mode: str = "zoh",
                 later: Callable[[np.ndarray], np.ndarray] | None = None, later_from: float = np.inf):
        if mode not in HOLD_MODES:
            raise ValueError(f"hold mode must be one of {', '.join(HOLD_MODES)}, got {mode!r}")
        self.fn = fn
        self.active_joint = int(active)
        self.hold = int(hold)
        self.mode = mode
        # the recovery policy: from time ``later_from`` [s] on, new actions come from ``later`` (same batch for all
        # runs: t is shared), so a run the first policy did not bring into the switch region gets another try
        self.later, self.later_from = later, float(later_from)
        self.reset_batch(1)

    def reset_batch(self, n: int) -> None:
        self.count = np.zeros(n, dtype=np.int64)
        self.held = np.zeros(n)
        self.prev = np.zeros(n)  # ramp: the command of the previous control period

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        n = len(X)
        if len(self.count) != n:
            raise ValueError(f"batch of {n} runs but reset_batch was called for {len(self.count)}")
        use = np.ones(n, dtype=bool) if active is None else np.ascontiguousarray(active, dtype=bool)
        new = np.empty(n, dtype=bool)
        k = _kernels()
        if k.hold_tick(self.count, self.hold, use, new):  # new = use & (count % hold == 0); count[use] += 1
            if self.mode == "ramp":
                self.prev[new] = self.held[new]
            fn = self.later if self.later is not None and t >= self.later_from else self.fn
            self.held[new] = fn(X[new])
        out = np.empty((n, 2))
        if self.mode == "ramp":  # (1 - a) prev + a held, a = ((count - 1) % hold + 1) / hold, where used, else 0
            k.ramp_output(self.prev, self.held, self.count, self.hold, use, self.active_joint, out)
        else:
            k.hold_output(self.held, use, self.active_joint, out)  # held where used, else 0; the other joint 0
        return out


class EnergyBrake:
    """The policy with an energy brake (``mcpilco_global``): where the total energy is more than ``margin`` J above
    the upright rest state's, the active joint gets ``-torque sign(q_a')`` instead of the policy's torque (power
    u q_a' < 0: energy only leaves), so a pendulum spinning after a v3 reset is slowed to the swing-up energy the
    policy knows. ``head_gate`` (None: off): the brake does not act where the policy's balance head
    (:mod:`controllers.mcpilco.policy`) has its gate g above this, so near the top the head's catch is not overridden
    by the brake (an arrival with some speed is above the margin); a policy without a head is braked as without it.
    Stateless (the hold controller calls it every 50 Hz sample)."""

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray], params: ModelParameters, active: int,
                 margin: float, torque: float, head_gate: float | None = None):
        from simulator import plant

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
        :func:`controllers.mcpilco.kernels.brake_rows`; the array form is :meth:`call_numpy`)."""
        X = np.ascontiguousarray(X, dtype=float)
        u = np.array(self.policy(X), dtype=float)
        free = self._head_open(X)
        kept = None if free is None else u[free]
        _kernels().brake_rows(X, self._c, self.e_top, self.margin, self.torque, self.active, u)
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
        from simulator import plant

        u = np.array(self.policy(X), dtype=float)
        over = plant.total_energy(X, self.params) - self.e_top > self.margin
        free = self._head_open(np.asarray(X, dtype=float))
        if free is not None:
            over &= ~free
        if over.any():
            u[over] = -self.torque * np.sign(X[over, 2 + self.active])
        return u


def policy_path(robot: str, config: dict[str, Any]) -> Path:
    """The configured policy file: ``config['policy']`` (absolute, relative to the current folder, or a
    shipped file relative to the package root) or the
    trained policy of ``robot`` and ``config['variant']`` (``robust`` when absent)."""
    given = config.get("policy")
    if not given:
        return POLICY_DIR / robot / str(config.get("variant") or "robust") / "policy.npz"
    path = Path(given).expanduser()
    if path.is_absolute() or path.exists():  # a user's file, relative to the current folder
        return path.resolve()
    return Path(__file__).resolve().parents[2] / path  # a shipped file (deploy.yml), relative to the package root


def recovery_path(config: dict[str, Any]) -> Path | None:
    """The configured recovery policy file (``config['recovery_policy']``, resolved like ``policy``) or None."""
    given = config.get("recovery_policy")
    return None if not given else policy_path("", {"policy": given})


def data_files(robot: str, config: dict[str, Any]) -> list[Path]:
    """The files this controller reads besides the code: the policy npz and its json (checkpoint fingerprint), and
    the recovery policy's."""
    paths = [policy_path(robot, config), recovery_path(config)]
    return [q for p in paths if p is not None for q in (p, p.with_suffix(".json"))]


def _stabiliser_design(robot: str, config: dict[str, Any]) -> tuple[Any, Any]:
    """The deployment's stabiliser design: its Q and R (``lqr_Q`` / ``lqr_R``, null: ``controllers/lqr.yml``'s)."""
    from controllers.registry import controller_config

    lcfg = controller_config("lqr", robot)
    Q = lcfg["Q"] if config.get("lqr_Q") is None else config["lqr_Q"]
    R = lcfg["R"] if config.get("lqr_R") is None else config["lqr_R"]
    return Q, R


def gated_head(robot: str, params: ModelParameters, config: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """``balance_head_level`` (null: None): the balance head both policies get in place of their own, as
    (gain k [4], gate precision W [4, 4]) for :meth:`controllers.mcpilco.policy.NumpyPolicy.with_gated_head`. It is
    the stabiliser's design (Q, R as the LQR's) on the prior-mean model, the nominal plant's equations linearised at
    the top in continuous time: k = -K of the actuated joint, and the gate exp(-1/2 e^T W e) with W = S / (level rho),
    S the Riccati matrix and rho its computed region of attraction (:func:`controllers.roa.region_of_attraction`), so
    the gate is exp(-1/2) on the boundary of ``level`` x that region. Computed from the equations alone, no data."""
    level = config.get("balance_head_level")
    if level is None:
        return None
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < float(level) < float("inf"):
        raise HarnessError(f"balance_head_level must be a positive number (x the stabiliser's region), got {level!r}")
    from controllers.lqr import LQRController
    from controllers.roa import region_of_attraction

    Q, R = _stabiliser_design(robot, config)
    lqr = LQRController(params, Q=Q, R=R, goal=(np.pi, 0.0, 0.0, 0.0))
    active = 0 if params.actuation[0] == 1.0 else 1
    rho = float(region_of_attraction(robot, params=params, Q=Q, R=R))
    return -np.asarray(lqr.K, dtype=float)[active], np.asarray(lqr.S, dtype=float) / (float(level) * rho)


def _parts(robot: str, params: ModelParameters, config: dict[str, Any]) -> dict[str, Any]:
    """The deployment's pieces for ``robot`` (config from ``deploy.yml``): the policy controller ``first``, the LQR
    ``lqr`` (None with ``use_lqr: false``), the switch level ``rho``, the switch backs ``back`` (rad) and
    ``back_rho`` (x rho), the rate limit ``rate`` and its ``lqr_steps``, the policy's json ``meta``."""
    from controllers.lqr import LQRController
    from controllers.mcpilco.policy import NumpyPolicy
    from controllers.registry import controller_config
    from controllers.roa import region_of_attraction

    arrays, meta = load_policy(policy_path(robot, config))
    u_max = float(config.get("u_max") or meta.get("u_max") or 1.5)
    active = 0 if params.actuation[0] == 1.0 else 1
    head = gated_head(robot, params, config)
    fn = NumpyPolicy.from_arrays(arrays, u_max)
    if head is not None:
        fn = fn.with_gated_head(*head)
    gate = config.get("brake_head_gate")
    if gate is not None and not 0.0 < float(gate) <= 1.0:
        raise HarnessError(f"brake_head_gate must be in (0, 1] (the balance head's gate level), got {gate}")
    gate = None if gate is None else float(gate)
    if config.get("brake_energy") is not None:
        fn = EnergyBrake(fn, params, active, float(config["brake_energy"]), float(config.get("brake_torque") or u_max),
                         gate)
    mode = str(config.get("hold_mode") or meta.get("hold_mode") or "zoh")
    if mode not in HOLD_MODES:
        raise HarnessError(f"hold_mode must be one of {', '.join(HOLD_MODES)}, got {mode!r}")
    later, later_from, recovery = None, np.inf, recovery_path(config)
    if recovery is not None:
        r_arrays, r_meta = load_policy(recovery)
        r_max = float(r_meta.get("u_max") or 1.5)
        later = NumpyPolicy.from_arrays(r_arrays, r_max)
        if head is not None:
            later = later.with_gated_head(*head)
        if config.get("recovery_brake_energy") is not None:
            later = EnergyBrake(later, params, active, float(config["recovery_brake_energy"]),
                                float(config.get("brake_torque") or r_max), gate)
        later_from = float(config.get("recovery_after") if config.get("recovery_after") is not None else 0.0)
    first = PolicyController(fn, active, int(config.get("hold_steps", 10)), mode, later, later_from)
    step = config.get("rate_limit")
    lqr_steps = config.get("rate_limit_lqr_steps")
    blend = config.get("velocity_from_positions")
    if blend is not None and not 0.0 <= float(blend) <= 1.0:
        raise HarnessError(f"velocity_from_positions must be in [0, 1] (the measured velocity's weight), got {blend}")
    parts: dict[str, Any] = {"first": first, "lqr": None, "rho": None, "back": None, "back_rho": None, "meta": meta,
                             "velocity_blend": None if blend is None else float(blend),
                             "rate": None if step is None else float(step),
                             "lqr_steps": None if lqr_steps is None else int(lqr_steps)}
    if not config.get("use_lqr", True):
        parts["lqr_steps"] = None  # use_lqr: false, the policy alone: the limit acts on every step
        return parts
    lcfg = controller_config("lqr", robot)
    Q, R = _stabiliser_design(robot, config)  # the deployment's own stabiliser, if given
    parts["lqr"] = LQRController(
        params,
        Q=Q,
        R=R,
        goal=lcfg.get("goal", (np.pi, 0.0, 0.0, 0.0)),
        cost_to_go_cut=lcfg.get("cost_to_go_cut", 1000.0),
        failure_value=lcfg.get("failure_value", 0.0),
    )
    parts["rho"] = float(config.get("rho") or region_of_attraction(robot, params=params, Q=Q, R=R)) * float(
        config.get("rho_factor", 1.0))
    lead = config.get("lqr_lead")
    if lead is not None:
        from controllers.mcpilco.lead import LeadLQR

        try:  # the same ROA and switch: only the LQR's input leads
            parts["lqr"] = LeadLQR(parts["lqr"], float(lead))
        except ValueError as err:
            raise HarnessError(f"lqr_lead: {err} (or null)") from None
    back, back_rho = config.get("switch_back_distance"), config.get("switch_back_rho_factor")
    parts["back"] = None if back is None else float(back)
    parts["back_rho"] = None if back_rho is None else float(back_rho)
    return parts


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Policy + LQR switching controller for ``robot`` (config from ``deploy.yml``), stepped in two compiled calls
    (:class:`controllers.mcpilco.fused.FusedDeployment`; bit for bit :func:`build_composed`'s torques)."""
    from controllers.mcpilco.fused import FusedDeployment

    p = _parts(robot, params, config)
    back_level = None if p["back_rho"] is None else p["back_rho"] * p["rho"]
    ctrl = FusedDeployment(p["first"], p["lqr"], p["rho"], p["back"], back_level, p["rate"], p["lqr_steps"])
    ctrl.policy_meta = p["meta"]
    return _delay_compensated(_velocity_estimate(ctrl, p["velocity_blend"]), params, config)


def build_composed(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """The same controller composed of general parts (the reference form of :func:`build`): the policy controller,
    switched to the LQR by :class:`controllers.switching.SwitchingController` inside the region ``rho``, behind
    :class:`controllers.rate_limit.RateLimited`."""
    from controllers.switching import SwitchingController, in_region

    p = _parts(robot, params, config)
    first, lqr, rho = p["first"], p["lqr"], p["rho"]
    if lqr is None:
        return _delay_compensated(_velocity_estimate(_rate_limited(first, p["rate"], None), p["velocity_blend"]),
                                  params, config)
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
                                                 p["velocity_blend"]), params, config)


def _delay_compensated(ctrl: Any, params: ModelParameters, config: dict[str, Any]) -> Any:
    """``ctrl`` behind the delay's identification and prediction (:mod:`controllers.mcpilco.delay`), up to
    ``delay_compensation`` steps (None: off)."""
    steps = config.get("delay_compensation")
    if steps is None:
        return ctrl
    from controllers.mcpilco.delay import DelayCompensation

    try:
        return DelayCompensation(ctrl, params, steps)
    except (TypeError, ValueError) as err:
        raise HarnessError(f"delay_compensation: {err} (or null)") from None


def _velocity_estimate(ctrl: Any, blend: float | None) -> Any:
    """``ctrl`` fed with velocities from the positions (:mod:`controllers.velocity_estimate`; None: as measured)."""
    if blend is None:
        return ctrl
    from controllers.velocity_estimate import VelocityFromPositions

    return VelocityFromPositions(ctrl, blend)


def _rate_limited(ctrl: Any, step: float | None, lqr_steps: int | None) -> Any:
    """``ctrl`` behind the torque rate limit ``step`` (Nm per simulator step; None: none), on the policy and the
    first ``lqr_steps`` steps on the LQR (None: always)."""
    if step is None:
        return ctrl
    from controllers.rate_limit import RateLimited

    return RateLimited(ctrl, step, lqr_steps)
