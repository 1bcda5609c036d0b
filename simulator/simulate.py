"""Simulation of one run or of a batch of independent runs, in the reference's exact step order.

One ``controller_step(dt)`` (benchmark.md B.2), for every run at once:

1. measurement: the true state, or the true state ``int(delay/dt)`` steps back (delay looks up the record of
   *true* states; x0 before enough steps exist); then measurement noise ``x + sigma * z``;
2. ``u = controller(t, x_meas)`` with t the time *before* the step;
3. applied torque: responsiveness ``last + k (u - last)`` (``last`` = previous applied torque, pulses included, 0 at
   the first step), torque noise, clip to ``+-tl`` (passive joint to 0), then the pulse ``profile[:, int(t/dt)]``;
4. RK4 step of the plant with the applied torque held; the actuation matrix B removes any passive-joint torque.

Time accumulates as ``t += dt`` while ``t < t_final`` (5000 steps for stage v2). Runs are stepped together as arrays
of shape (4, n): per-run plants (model sweeps), disturbances and random streams all vectorise, and a batch of one
gives bit-identical results to the same run inside any batch.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from simulator import plant
from simulator.controller import CONTROLLER_FAULTS, fault_text, has_batch
from simulator.disturbances import NOMINAL, Disturbances, draw_noise
from simulator.integrators import INTEGRATORS
from simulator.parameters import ModelParameters
from simulator.stage import Stage, load_stage, time_grid
from simulator.trajectory import Trajectory


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Integration settings: step [s], start and end time [s], start state, integrator name."""

    dt: float = 0.002
    t0: float = 0.0
    t_final: float = 10.0
    x0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    integrator: str = "rk4"

    @classmethod
    def from_stage(cls, stage: Stage | str = "v2") -> SimConfig:
        stage = load_stage(stage) if isinstance(stage, str) else stage
        return cls(dt=stage.dt, t0=stage.t0, t_final=stage.t_final, x0=tuple(stage.x0), integrator=stage.integrator)


@dataclasses.dataclass
class BatchResult:
    """Records of n runs: T [N+1]; X [n, N+1, 4] true states; U [n, N, 2] applied torques; X_meas [n, N, 4];
    U_con [n, N, 2] raw controller outputs; ``failure[i]`` is None or the reason run i failed (controller fault)."""

    T: np.ndarray
    X: np.ndarray
    U: np.ndarray
    X_meas: np.ndarray
    U_con: np.ndarray
    failure: list[str | None]

    def __len__(self) -> int:
        return self.X.shape[0]

    def trajectory(self, i: int) -> Trajectory:
        return Trajectory(T=self.T, X=self.X[i], U=self.U[i], X_meas=self.X_meas[i], U_con=self.U_con[i])


def rhs_rows(x: np.ndarray, u: np.ndarray, c: plant.PlantConstants) -> np.ndarray:
    """f(x, u) for row-layout arrays: x (4, n), u (2, n) -> (4, n)."""
    a1, a2 = plant.accelerations(x[0], x[1], x[2], x[3], u[0], u[1], c)
    return np.stack([x[2], x[3], a1, a2])


#: the dtype kinds a controller's torques may have: float, signed and unsigned int (not bool, complex, strings)
TORQUE_KINDS = "fiu"


class _ControllerDriver:
    """Calls a batch controller once per step, or one copy of a plain controller per run; turns faults (raised
    exceptions, wrong shapes, NaN/inf) into per-run failures whose torque is then zero."""

    def __init__(self, controller: Any, n: int):
        self.n = n
        self.failure: list[str | None] = [None] * n
        self.failed = np.zeros(n, dtype=bool)
        self.batch = has_batch(controller)
        self.active = list(range(n))
        self.instances: list[Any] = []
        if self.batch:
            self.controller = controller
            rows = getattr(controller, "pop_row_faults", None)
            self.row_faults = rows if callable(rows) else None
            try:
                controller.reset_batch(n)
            except CONTROLLER_FAULTS as err:  # a faulty controller fails its runs, not the harness
                for i in range(n):
                    self._fail(i, 0.0, f"reset_batch raised {fault_text(err)}")
            return
        if not callable(getattr(controller, "get_control", None)):
            raise TypeError("controller has no get_control(t, x) method")
        self.instances = [controller] if n == 1 else [copy.deepcopy(controller) for _ in range(n)]
        self.calls = [inst.get_control for inst in self.instances]  # bound once, not looked up per step
        for i, inst in enumerate(self.instances):
            reset = getattr(inst, "reset", None)
            if callable(reset):
                try:
                    reset()
                except CONTROLLER_FAULTS as err:
                    self._fail(i, 0.0, f"reset raised {fault_text(err)}")

    def _fail(self, i: int, t: float, reason: str, stamped: bool = False) -> None:
        if self.failure[i] is None:
            self.failure[i] = reason if stamped else f"t={t:.3f} s: {reason}"
            self.failed[i] = True
            if i in self.active:
                self.active.remove(i)

    def __call__(self, t: float, xm_rows: np.ndarray) -> np.ndarray:
        """xm_rows: (n, 4) measured states -> (n, 2) torques (a new C-contiguous float array)."""
        n = self.n
        if self.batch:
            if not self.active:
                return np.zeros((n, 2))
            try:
                raw = np.asarray(self.controller.get_control_batch(t, xm_rows))
                if raw.shape != (n, 2):
                    raise ValueError(f"get_control_batch returned shape {raw.shape}, expected ({n}, 2)")
                if raw.dtype.kind not in TORQUE_KINDS:
                    raise TypeError(f"get_control_batch returned torques of type {raw.dtype} (expected real numbers)")
                out = np.array(raw, dtype=float, order="C")
            except CONTROLLER_FAULTS as err:  # a faulty controller fails its runs, not the harness
                for i in list(self.active):
                    self._fail(i, t, fault_text(err))
                return np.zeros((n, 2))
            if self.row_faults is not None:  # a sandboxed controller: the runs that failed in its process
                for i, text in self.row_faults().items():
                    self._fail(i, t, text, stamped=True)
        else:
            out = np.zeros((n, 2))
            calls = self.calls
            ndarray = np.ndarray
            for i in self.active:
                try:
                    u = calls[i](t, xm_rows[i])
                    if type(u) is not ndarray:
                        u = np.asarray(u)
                    if u.shape != (2,):
                        raise ValueError(f"get_control returned shape {u.shape}, expected (2,)")
                    if u.dtype.kind not in TORQUE_KINDS:
                        raise TypeError(f"get_control returned torques of type {u.dtype} (expected real numbers)")
                    out[i] = u
                except CONTROLLER_FAULTS as err:
                    self._fail(i, t, fault_text(err))
        if not np.isfinite(out).all():
            bad = ~np.isfinite(out).all(axis=1)
            for i in np.flatnonzero(bad):
                if self.failure[i] is None:
                    self._fail(int(i), t, f"non-finite torque {out[i].tolist()}")
            out[bad] = 0.0
        if len(self.active) < n:
            out[self.failed] = 0.0
        return out


def simulate_batch(
    controller: Any,
    params: ModelParameters | Sequence[ModelParameters],
    disturbances: Sequence[Disturbances] | None = None,
    rngs: Sequence[np.random.Generator | None] | None = None,
    config: SimConfig | None = None,
    n: int | None = None,
    progress: Callable[[int], None] | None = None,
    engine: str = "numba",
    measured: bool = True,
) -> BatchResult:
    """Simulate n independent runs stepped together.

    ``params``: one plant for all runs, or one per run. ``disturbances``/``rngs``: one per run (None = nominal, no
    randomness needed). ``n`` defaults to the longest of these sequences. ``progress(k)`` is called every 250 steps.
    ``engine``: ``"numba"`` (compiled per-step kernels, :mod:`simulator.kernels`; other integrators than RK4 fall
    back to numpy) or ``"numpy"`` (the plant's array formulas); both give bit-identical results.
    ``measured=False``: ``X_meas`` and ``U_con`` come back empty, (n, 0, 4) and (n, 0, 2) (a robustness chunk's
    summary needs only the true states and applied torques; their run-major copies are most of the work after the
    step loop); ``X`` and ``U`` are the same.
    """
    config = config or SimConfig()
    seqs = [s for s in (params if not isinstance(params, ModelParameters) else None, disturbances, rngs) if s is not None]
    n = n or max((len(s) for s in seqs), default=1)
    plist = [params] * n if isinstance(params, ModelParameters) else list(params)
    dlist = list(disturbances) if disturbances is not None else [NOMINAL] * n
    glist = list(rngs) if rngs is not None else [None] * n
    if not (len(plist) == len(dlist) == len(glist) == n):
        raise ValueError(f"params, disturbances and rngs must have one entry per run ({n})")
    step_fn = INTEGRATORS.get(config.integrator)
    if step_fn is None:
        raise ValueError(f"unknown integrator '{config.integrator}' (valid: {', '.join(INTEGRATORS)})")

    dt = config.dt
    T = time_grid(config.t0, config.t_final, dt)
    N = len(T) - 1
    c = plant.constants(plist)
    tl = np.array([p.torque_limit for p in plist]).T  # (2, n)

    # --- per-run disturbance arrays (row layout: component, run)
    meas_sigma = np.zeros((4, n))
    u_sigma = np.zeros((2, n))
    resp_k = np.ones(n)
    delay = np.zeros(n, dtype=int)
    delay_vel_only = np.zeros(n, dtype=bool)
    pulses = [None] * n
    for i, d in enumerate(dlist):
        if d.measurement_noise is not None:
            meas_sigma[:, i] = d.measurement_noise.sigmas()
        if d.torque_noise is not None:
            u_sigma[:, i] = d.torque_noise.sigmas(plist[i].torque_limit)
        if d.responsiveness is not None:
            resp_k[i] = d.responsiveness.k
        if d.delay is not None:
            delay[i] = d.delay.steps(dt)
            delay_vel_only[i] = d.delay.mode == "vel"
        if d.pulses is not None:
            pulses[i] = d.pulses.profile
    any_meas, any_unoise = bool(meas_sigma.any()), bool(u_sigma.any())
    driver = _ControllerDriver(controller, n)
    if engine == "numba" and config.integrator in ("rk4", "runge_kutta"):
        return _run_compiled(driver, c, tl, meas_sigma, u_sigma, resp_k, delay, delay_vel_only, pulses, glist,
                             any_meas, any_unoise, T, config, progress, measured)
    if engine not in ("numba", "numpy"):
        raise ValueError(f"unknown engine '{engine}' (valid: numba, numpy)")
    Zm = np.zeros((N, 4, n)) if any_meas else None
    Zu = np.zeros((N, 2, n)) if any_unoise else None
    for i in range(n):
        zm, zu = draw_noise(glist[i], N, bool(meas_sigma[:, i].any()), bool(u_sigma[:, i].any()))
        if zm is not None:
            Zm[:, :, i] = zm
        if zu is not None:
            Zu[:, :, i] = zu
    P = None
    if any(p is not None for p in pulses):
        L = max(p.shape[1] for p in pulses if p is not None)
        P = np.zeros((L, 2, n))
        for i, p in enumerate(pulses):
            if p is not None:
                P[: p.shape[1], :, i] = p.T
    any_delay = bool(delay.any())
    runs = np.arange(n)

    # --- records (row layout, transposed at the end)
    Xr = np.empty((N + 1, 4, n))
    Ur = np.empty((N, 2, n))
    Xm = np.empty((N, 4, n))
    Uc = np.empty((N, 2, n))
    x = np.empty((4, n))
    x[:] = np.asarray(config.x0, dtype=float)[:, None]
    Xr[0] = x
    u_last = np.zeros((2, n))

    def f(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return rhs_rows(xx, uu, c)

    for k in range(N):
        t = float(T[k])
        if any_delay:
            idx = np.maximum(k - delay, 0)
            xd = Xr[idx, :, runs].T  # (4, n)
            xm = np.where(delay_vel_only[None, :] & (np.arange(4) < 2)[:, None], x, xd)
        else:
            xm = x.copy()
        if any_meas:
            xm = xm + meas_sigma * Zm[k]
        Xm[k] = xm
        u = driver(t, Xm[k].T).T  # (n, 4) view of the record: column j contiguous
        Uc[k] = u
        nu = u_last + resp_k * (u - u_last)
        if any_unoise:
            nu = nu + u_sigma * Zu[k]
        nu = np.clip(nu, -tl, tl)
        if P is not None:
            pidx = int(t / dt)
            if pidx < P.shape[0]:
                nu = nu + P[pidx]
        x = step_fn(f, x, nu, dt)
        Xr[k + 1] = x
        Ur[k] = nu
        u_last = nu
        if progress is not None and (k + 1) % 250 == 0:
            progress(k + 1)

    def cols(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a.transpose(2, 0, 1))

    if not measured:
        Xm, Uc = np.empty((0, 4, n)), np.empty((0, 2, n))
    return BatchResult(T=T, X=cols(Xr), U=cols(Ur), X_meas=cols(Xm), U_con=cols(Uc), failure=driver.failure)


def _run_compiled(driver, c, tl, meas_sigma, u_sigma, resp_k, delay, delay_vel_only, pulses, glist, any_meas,
                  any_unoise, T, config, progress, measured=True) -> BatchResult:
    """The step loop of :func:`simulate_batch` with the compiled kernels (:mod:`simulator.kernels`): per step one
    measurement call, the controller, one applied-torque call and one RK4 call (four stage calls when a run has
    Coulomb friction). Records are written time-major in place (one step's records of all runs are contiguous:
    run-major records touch one memory page per run and step, and batches of a few hundred runs thrash the TLB);
    results are bit-identical to the numpy engine."""
    from simulator import kernels
    from simulator.jit import specialise

    n = driver.n
    dt = config.dt
    N = len(T) - 1
    C = kernels.pack_constants(c, n)
    coulomb = kernels.has_coulomb(C)
    Zm = np.zeros((N, n, 4) if any_meas else (0, n, 4))
    Zu = np.zeros((N, n, 2) if any_unoise else (0, n, 2))
    for i in range(n):
        zm, zu = draw_noise(glist[i], N, bool(meas_sigma[:, i].any()), bool(u_sigma[:, i].any()))
        if zm is not None:
            Zm[:, i] = zm
        if zu is not None:
            Zu[:, i] = zu
    has_pulses = any(p is not None for p in pulses)
    L = max((p.shape[1] for p in pulses if p is not None), default=0)
    P = np.zeros((L, n, 2))
    for i, p in enumerate(pulses):
        if p is not None:
            P[: p.shape[1], i, :] = p.T
    any_delay = bool(delay.any())
    delay = np.ascontiguousarray(delay, dtype=np.int64)
    vel_only = np.ascontiguousarray(delay_vel_only, dtype=np.bool_)
    meas_sigma = np.ascontiguousarray(meas_sigma.T)
    u_sigma = np.ascontiguousarray(u_sigma.T)
    tl = np.ascontiguousarray(tl.T, dtype=float)
    resp_k = np.ascontiguousarray(resp_k, dtype=float)

    X = np.empty((N + 1, n, 4))
    U = np.empty((N, n, 2))
    Xm = np.empty((N, n, 4))
    Uc = np.empty((N, n, 2))
    x = np.empty((n, 4))
    x[:] = np.asarray(config.x0, dtype=float)[None, :]
    X[0] = x
    u_last = np.zeros((n, 2))
    rk4 = kernels.CoulombRK4(x) if coulomb else specialise(kernels.rk4_frictionless, x, u_last, C, dt, X, 1)
    # every step passes the same buffers, a new (n, 4) / (n, 2) float array and Python ints: the types of step 0
    measure = specialise(kernels.measure, 0, x, X, delay, vel_only, any_delay, any_meas, meas_sigma, Zm, Xm, x)
    applied = specialise(kernels.applied_torque, 0, u_last, Uc, u_last, resp_k, any_unoise, u_sigma, Zu, tl,
                         has_pulses, P, 0, U)
    for k in range(N):
        t = float(T[k])
        xm = np.empty((n, 4))
        measure(k, x, X, delay, vel_only, any_delay, any_meas, meas_sigma, Zm, Xm, xm)
        u = driver(t, xm)
        applied(k, u, Uc, u_last, resp_k, any_unoise, u_sigma, Zu, tl, has_pulses, P, int(t / dt), U)
        rk4(x, u_last, C, dt, X, k + 1)
        if progress is not None and (k + 1) % 250 == 0:
            progress(k + 1)
    # returned run-major (n, steps, dim) in C order: the same bytes as before into every later reduction
    runs_first = kernels.runs_first
    if not measured:
        Xm, Uc = np.empty((0, n, 4)), np.empty((0, n, 2))
    return BatchResult(T=T, X=runs_first(X), U=runs_first(U), X_meas=runs_first(Xm), U_con=runs_first(Uc),
                       failure=driver.failure)


def simulate(
    controller: Any,
    params: ModelParameters,
    disturbances: Disturbances | None = None,
    rng: np.random.Generator | None = None,
    config: SimConfig | None = None,
) -> Trajectory:
    """Simulate one run; identical to that run inside :func:`simulate_batch`. Raises if the controller faults."""
    result = simulate_batch(controller, params, [disturbances or NOMINAL], [rng], config=config)
    if result.failure[0] is not None:
        raise RuntimeError(f"controller failed: {result.failure[0]}")
    return result.trajectory(0)
