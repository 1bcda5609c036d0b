"""The evaluation as a library: :func:`evaluate` a controller, :func:`score_trajectory` a trajectory.

    import scoring
    ev = scoring.evaluate("mcpilco", "pendubot", seeds=range(3))
    ev.performance["realai_score"], ev.mean["overall"], ev.std["overall"]
    ev.runs                      # pandas DataFrame, one row per robustness run
    ev.save("results/mine")      # the files python -m scoring.run writes

``python -m scoring.run`` is a thin layer over these two functions. The library reads only the stage, the plant and
the controller with its data files; comparing with stored or published results is not its business.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from scoring.evaluation import (
    PERF_KEYS,
    ROB_KEYS,
    Evaluation,
    controller_label,
    plot_nominal,
    scores_head,
    seed_statistics,
)
from scoring.machine import machine
from scoring.outputs import FINAL_OUTPUTS, RUN_MARKER, clear_stale_outputs, json_safe, open_out
from scoring.seeds import parse_seeds, seed_list
from simulator.common import HarnessError, ParameterError
from simulator.errors import shown

CRITERIA = ("all", "performance", "robustness")


# ------------------------------------------------------------------------------------------------ inputs
def load_params(robot: str, params: Any, stage: Any) -> Any:
    """The nominal plant: the stage's robot, or ``params`` (a path or ModelParameters; must fit the actuation)."""
    from simulator.parameters import ModelParameters

    default = stage.robot_parameters(robot)  # raises with the valid robot names
    if params is None:
        return default
    loaded = params if isinstance(params, ModelParameters) else ModelParameters.load(params)
    if loaded.actuation != default.actuation:
        raise ParameterError(
            f"{params if not isinstance(params, ModelParameters) else 'params'}: torque limits tl1={loaded.tl1:g}, "
            f"tl2={loaded.tl2:g} make {_article(loaded.robot)}, not {_article(robot)} (the {robot} has "
            f"tl1={default.tl1:g}, tl2={default.tl2:g})")
    return loaded


def _article(robot: str) -> str:
    return {"full": "a fully actuated robot", "acrobot": "an acrobot"}.get(robot, f"a {robot}")


def _resolve_controller(controller: Any, robot: str) -> tuple[str, Any]:
    """(spec or label, in-memory object or None). A string is a spec; an object of either protocol is used as
    it is (a reference-style one adapted); any other callable is a factory of the robot name."""
    from controllers.registry import ControllerSpecError, FactoryPerRun, _check_copyable
    from simulator.controller import NotAController, as_controller, is_controller

    if isinstance(controller, (str, os.PathLike)):
        return str(controller), None
    factory = None
    if not is_controller(controller) and callable(controller):
        factory = controller
        name = getattr(controller, "__name__", type(controller).__name__)
        try:
            controller = factory(robot)
        except Exception as err:  # noqa: BLE001 - the user's factory: one line
            raise ControllerSpecError(f"factory {name} raised {type(err).__name__}: {err}".splitlines()[0]) from None
    else:
        name = type(controller).__name__
    try:
        made = as_controller(controller, f"controller {name}")
    except NotAController as err:
        raise ControllerSpecError(str(err)) from None
    # every run needs its own copy of a plain controller: a factory's product that cannot be copied is made anew
    if not _check_copyable(name, made, factory=factory is not None):
        made = FactoryPerRun(name, lambda r: as_controller(factory(r), f"controller {name}"), robot, made)
    return name, made


#: above this estimated robustness time a plain (per-run) controller gets :func:`speed_hint`'s line
SLOW_S = 30.0


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def plain_controller(spec: str, obj: Any) -> bool:
    """True when the controller has no batch methods: an object without them, or a user's file that defines no
    ``get_control_batch`` (read as text, not run: its code runs only in the workers). Registered controllers: False
    (docs/controllers.md says which are batched)."""
    from controllers.registry import is_file_spec
    from simulator.controller import has_batch

    if obj is not None:
        return not has_batch(obj)
    if is_file_spec(spec):
        try:
            return "get_control_batch" not in Path(spec.rsplit(":", 1)[0]).read_text(errors="replace")
        except OSError:
            return False
    return False


def speed_hint(spec: str, obj: Any, nominal_s: float, n_runs: int, jobs: int) -> str | None:
    """One line when a plain controller's robustness runs will take more than :data:`SLOW_S`: estimated from the
    nominal run's wall time (one run) times the runs per worker; None otherwise."""
    estimate = nominal_s * n_runs / max(1, jobs)
    if estimate <= SLOW_S or not plain_controller(spec, obj):
        return None
    return (f"hint: the {n_runs} robustness runs will take about {estimate:.0f} s: the controller has no batch "
            "method, so every run steps its own copy; get_control_batch(t, X) runs all of a chunk at once "
            "(docs/controllers.md, 'The batch interface')")


class _EarlyFigures:
    """``on_chunk`` of :meth:`scoring.runner.Started.robustness` (one seed): draws the figure of each criterion
    (:func:`scoring.plots.plot_criterion`) as soon as its runs and the measurement-noise runs are done, while the
    workers compute the others; ``drawn``: the criteria done (skipped by :meth:`Evaluation.plot`)."""

    def __init__(self, jobs: Any, params: Any, out: Path, success_fraction: float):
        from collections import Counter

        self.expected = Counter(j.run.criterion for j in jobs)
        self.params, self.out, self.success_fraction = params, out, success_fraction
        self.drawn: set[str] = set()

    def __call__(self, done: Mapping[int, list[dict[str, Any]]]) -> None:
        from collections import Counter

        from scoring.plots import CRITERION_FIGURES, plot_criterion

        rows = [row for k in sorted(done) for row in done[k]]
        have = Counter(r["criterion"] for r in rows)
        if have["measurement_noise"] != self.expected["measurement_noise"]:
            return
        ready = [c for c in CRITERION_FIGURES if c not in self.drawn and 0 < have[c] == self.expected[c]]
        if not ready:
            return
        for c in ready:
            if plot_criterion(rows, c, self.params, self.out, self.success_fraction) is None:
                return  # the cost normaliser needs all runs: drawn at the end
            self.drawn.add(c)


def evaluate(controller: Any, robot: str, *, stage: str = "v2", criteria: str = "all",
             seeds: int | str | Iterable[int] = (0,), jobs: int | None = None, out: str | Path | None = None,
             params: Any = None, scheduler: Any = None, progress: bool = True,
             overrides: Mapping[str, Any] | Iterable[str] | None = None, plots: bool = True,
             notice: Callable[[str], None] | None = None, runs: int | None = None) -> Evaluation:
    """Score ``controller`` on ``robot``: the nominal performance run and the robustness benchmark per seed.

    ``controller``: a registered name, ``"path/file.py:NAME"``, an object with ``get_control(t, x)`` (or the batch
    methods, or the reference's ``get_control_output(x, t)``), or a factory of the robot name returning one.
    ``seeds``: ints, or text such as ``"0-4"``; the deterministic sweeps run once for all of them. ``jobs``:
    worker processes (default: all cores). ``scheduler``: None (embedded pool), ``"local"``/``"local:N"``
    (a Dask LocalCluster), a scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``. ``out``: a
    folder for checkpoints (resumable) and the output files (written at the end, as by the CLI); None writes
    nothing. ``params``: a model-parameter file or :class:`~simulator.parameters.ModelParameters`.
    ``overrides``: options of a registered controller (as ``--set``). ``stage``: v2, v3, hw or a stage file of any
    kind; v3 and hw (:mod:`scoring.stages_cli`) take ``runs`` (the repetitions per seed or the experiments;
    default: the stage file's) and no ``criteria``, ``params`` or ``scheduler``. The same :class:`Evaluation` on
    every stage. Errors: :class:`HarnessError` (one line).
    """
    from scoring.performance import score_trajectory as perf_of
    from scoring.robustness import sub_scores
    from scoring.runner import Benchmark, fingerprint_hash, seed_rows
    from simulator.stage import load_stage

    if criteria not in CRITERIA:
        raise HarnessError(f"criteria {shown(criteria)}: expected one of {', '.join(CRITERIA)}")
    seed_values = seed_list(seeds)
    st = load_stage(stage)
    if st.kind != "v2":
        from scoring.stages_cli import stage_evaluation

        for flag, value, default in (("criteria", criteria, "all"), ("params", params, None),
                                     ("scheduler", scheduler, None)):
            if value != default:
                raise HarnessError(f"{flag} does not apply to stage {st.name} (kind {st.kind}): "
                                   + ("its plant is defined by the stage file; copy and edit that instead"
                                      if flag == "params" else "it has no robustness sweeps to spread"))
        spec, obj = _resolve_controller(controller, robot)
        return stage_evaluation(spec, obj, robot, st, seed_values, out=out, plots=plots, progress=progress,
                                overrides=overrides, runs=runs)
    if runs is not None:
        raise HarnessError(f"runs (repetitions or experiments) is for a v3 or hw stage, not {st.name} (kind v2)")
    plant = load_params(robot, params, st)
    spec, obj = _resolve_controller(controller, robot)
    label = controller_label(spec)
    jobs = jobs or os.cpu_count() or 1
    out_path = Path(out) if out is not None else None
    lock = open_out(out_path) if out_path is not None else None
    tmp = None if out_path is not None else tempfile.TemporaryDirectory(prefix="dpbench-")
    extra: dict[str, Any] = {} if notice is None else {"notice": notice}
    try:
        # the nominal run alone is no work for the pool (a user's file runs there all the same)
        with Benchmark(spec, robot, plant, st, seed_values, 1 if criteria == "performance" else jobs,
                       overrides=overrides, controller=obj, progress_bar=progress, scheduler=scheduler,
                       in_memory=obj is not None, robustness=criteria != "performance", **extra) as bench:
            bench.prepare()  # pooled: the workers start loading the controller
            # pooled, the plotting libraries (matplotlib, pandas: 0.65 s) load once the workers have their tasks
            # (in _plot_nominal, or for the first sweep figure): loaded before, they held back the tasks as long
            draw = out_path is not None and plots
            fp_hash = fingerprint_hash(bench.fingerprint())
            if bench.pooled and criteria != "performance":
                import tqdm  # noqa: F401 - the robustness progress bar's module, loaded while the workers start
            bench.wait_ready()  # a controller that cannot be loaded: one line, before any output is touched
            if out_path is not None:
                clear_stale_outputs(out_path, fp_hash, criteria)
            scores = scores_head(robot, label, st, seed_values)
            scores |= {"performance": None, "robustness": None, "average": None}
            if bench.overrides:
                scores["set"] = bench.overrides
            notes: list[str] = []
            traj = None
            checkpoint = None
            success_fraction = float(st.robustness.get("noise_success_fraction", 0.5))
            if criteria in ("all", "robustness"):
                checkpoint = (out_path if out_path is not None else Path(tmp.name)) / ".checkpoint"
            # pooled: the nominal run and the chunks go to the workers now, and the nominal run's score and plots
            # are made here while they compute the chunks
            t_start = time.perf_counter()
            started = bench.start(checkpoint, nominal=criteria in ("all", "performance"))
            nominal_plotted = False
            if criteria in ("all", "performance"):
                nominal, failure = started.nominal()
                if checkpoint is not None:
                    hint = speed_hint(spec, obj, time.perf_counter() - t_start, len(bench.runs), jobs)
                    if hint:
                        (notice or _stderr)(hint)
                if nominal is not None:
                    traj = nominal.trajectory(0)
                if failure is not None:
                    notes.append(f"nominal run failed: {failure}")
                    scores["nominal_failure"] = failure
                    perf = {k: 0.0 for k in PERF_KEYS} | {"swingup_success": 0}
                else:
                    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run scores inf, shown as null
                        perf = perf_of(traj, plant, stage=st.source)
                scores["performance"] = {k: perf[k] for k in PERF_KEYS}
                if draw and traj is not None and checkpoint is not None and bench.pooled:
                    plot_nominal(traj, plant, out_path)
                    nominal_plotted = True
            rows = None
            early = None
            if checkpoint is not None:
                if draw and bench.pooled and len(seed_values) == 1:
                    early = _EarlyFigures(bench.runs, plant, out_path, success_fraction)
                rows = started.robustness(on_chunk=early)
                per_seed = {s: sub_scores(seed_rows(rows, s, len(seed_values)), st) for s in seed_values}
                if len(seed_values) == 1:
                    scores["robustness"] = per_seed[seed_values[0]]
                else:
                    stats = seed_statistics(per_seed)
                    scores["robustness"] = stats["mean"]
                    scores["per_seed"] = {str(s): v for s, v in per_seed.items()}
                    scores |= stats
                failed = [r for r in rows if r["failure"]]
                if failed:
                    reasons: dict[str, int] = {}
                    for r in failed:
                        reason = r["failure"].split(": ", 1)[-1]
                        reasons[reason] = reasons.get(reason, 0) + 1
                    top = "; ".join(f"{n}x {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:3])
                    notes.append(f"{len(failed)} of {len(rows)} robustness runs failed in the controller ({top})")
            if scores["performance"] and scores["robustness"]:
                scores["average"] = 0.5 * (scores["performance"]["realai_score"] + scores["robustness"]["overall"])
            scores["machine"] = machine()  # what made it: docs/reproducibility.md
            evaluation = Evaluation(robot, label, st.name, seed_values, criteria, scores, rows, traj, plant, notes,
                                    bench.simulated, success_fraction)
            if out_path is not None:
                evaluation.save(out_path, plots=plots, nominal_plots=not nominal_plotted,
                                skip=early.drawn if early is not None else ())
                shutil.rmtree(out_path / ".checkpoint", ignore_errors=True)  # complete: checkpoints done their job
            return evaluation
    finally:
        if lock is not None:
            lock.close()
        if tmp is not None:
            tmp.cleanup()


def score_trajectory(path_or_frame: Any, robot: str, *, stage: str = "v2", params: Any = None,
                     warn: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The performance criteria and RealAI score (``PERF_KEYS``) of a trajectory: a reference-layout CSV path or
    a pandas DataFrame with its columns (``time, pos_meas1, pos_meas2, vel_meas1, vel_meas2, tau_con1,
    tau_con2``). Non-finite values (a diverged run) are None. A trajectory shorter than the stage is scored, with
    a warning (``warn``, default stderr)."""
    from scoring.performance import score_trajectory as perf_of
    from simulator.stage import load_stage
    from simulator.trajectory import CSV_COLUMNS, read_trajectory_csv

    st = load_stage(stage)
    plant = load_params(robot, params, st)
    if isinstance(path_or_frame, (str, os.PathLike)):
        name = str(path_or_frame)
        traj = read_trajectory_csv(path_or_frame)
    else:
        missing = [c for c in CSV_COLUMNS if c not in getattr(path_or_frame, "columns", ())]
        if missing:
            raise HarnessError(f"trajectory frame: missing columns {', '.join(missing)}")
        name = "the trajectory"
        with tempfile.TemporaryDirectory(prefix="dpbench-") as tmp:  # the CSV reader's checks, the same for both
            csv = Path(tmp) / "trajectory.csv"
            path_or_frame[list(CSV_COLUMNS)].to_csv(csv, index=False, float_format="%.17g")
            traj = read_trajectory_csv(csv)
    if traj.T[-1] < 0.99 * st.t_final:
        text = (f"warning: {name} ends at t = {traj.T[-1]:g} s, before the stage's {st.t_final:g} s: scored as it "
                "is (a run shorter than the stage never counts as swung up, as in the reference)")
        (warn or (lambda s: print(s, file=sys.stderr)))(text)
    with np.errstate(over="ignore", invalid="ignore"):  # huge values give inf criteria, shown as null
        perf = perf_of(traj, plant, stage=st.source)
    return json_safe({k: perf[k] for k in PERF_KEYS})


__all__ = [
    "FINAL_OUTPUTS",
    "PERF_KEYS",
    "ROB_KEYS",
    "RUN_MARKER",
    "Evaluation",
    "clear_stale_outputs",
    "controller_label",
    "evaluate",
    "json_safe",
    "open_out",
    "parse_seeds",
    "score_trajectory",
    "seed_statistics",
]
