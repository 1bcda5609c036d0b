"""``scoring.run`` for the stages without robustness sweeps: v3 (uptime) and hw (hardware-like experiments).

A registered controller is evaluated in this process; a ``file.py:NAME`` controller is built and evaluated in a
child process only (as for stage v2, a controller that ends its process cannot take the harness with it): the
child writes the outputs, the parent checks that it finished and that ``scores.json`` is complete.
"""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from typing import Any

from scoring.evaluation import Evaluation, controller_label, scores_head
from scoring.machine import machine
from simulator.common import HarnessError, write_atomic
from simulator.stage import Stage

SUMMARY_KEYS = {
    "v3": ("score_mean", "score_std", "score_min", "score_max", "uptime_mean", "swingups_mean", "swingups_std",
           "n_failed", "controller_passive_limit", "repetitions", "recovery_median", "never_up_fraction", "hold_mean"),
    "hw": ("successes", "n_experiments", "best", "mean"),
}


def _evaluate(spec: str, robot: str, stage_source: str, seeds: list[int], out: str, plots: bool, quiet: bool,
              overrides: dict[str, Any] | None, runs: int | None = None, obj: Any = None) -> dict[str, Any]:
    from tqdm import tqdm

    from scoring.v3 import build_controller
    from simulator.stage import load_stage

    stage = load_stage(stage_source)
    controller = obj if obj is not None else build_controller(spec, robot, stage, overrides=overrides)
    n_steps = len(stage.time_grid()) - 1
    bar = tqdm(total=n_steps, desc=f"{stage.kind} {robot}", unit="step", disable=quiet, dynamic_ncols=True,
               mininterval=0.5)

    def progress(step: int) -> None:
        bar.update(step - bar.n)

    try:
        if stage.kind == "v3":
            from scoring.v3 import evaluate_v3

            summary = evaluate_v3(controller, robot, stage, seeds=seeds, repetitions=runs, out=out, plots=plots,
                                  progress=progress)
        else:
            from scoring.hw import evaluate_hw

            if len(seeds) != 1:
                raise HarnessError("stage hw takes one --seed (its 10 experiments are drawn from it)")
            summary = evaluate_hw(controller, robot, stage, seed=seeds[0], n_experiments=runs, out=out, plots=plots,
                                  progress=progress)
    finally:
        bar.close()
    scores = scores_head(robot, controller_label(spec), stage, seeds)
    if overrides:
        scores["set"] = dict(sorted(overrides.items()))  # as stage v2's scores.json: the options changed
    scores[stage.kind] = {k: summary[k] for k in SUMMARY_KEYS[stage.kind] if k in summary}
    scores["machine"] = machine()  # what made it: docs/reproducibility.md
    write_atomic(Path(out) / "scores.json", json.dumps(scores, indent=1, default=float))
    return scores


def _child(*args: Any) -> None:
    import threading

    from tqdm import tqdm

    from simulator.common import one_line

    tqdm.set_lock(threading.RLock())  # no multiprocessing lock: a controller that ends the process leaks nothing
    try:
        _evaluate(*args)
    except HarnessError as err:
        print(f"error: {one_line(err)}", flush=True)
        raise SystemExit(2) from None


def evaluate_stage(spec: str, robot: str, stage: Stage, seeds: list[int], out: Path, plots: bool, quiet: bool,
                   overrides: dict[str, Any] | None = None, file_spec: bool = False,
                   runs: int | None = None, obj: Any = None) -> dict[str, Any]:
    """Evaluate a v3 or hw stage into ``out`` and return its scores.json content; ``runs``: the v3 repetitions or
    hw experiments (default: the stage file's); ``obj``: an in-memory controller (then ``spec`` is its label)."""
    if stage.kind == "hw" and len(seeds) != 1:
        raise HarnessError(f"stage {stage.name} takes one seed (its experiments are drawn from it), got "
                           f"{len(seeds)}")
    if runs is not None and runs < 1:
        raise HarnessError(f"runs must be >= 1, got {runs}")
    out.mkdir(parents=True, exist_ok=True)
    scores_file = out / "scores.json"
    if scores_file.exists():
        scores_file.unlink()  # never leave an earlier run's scores beside new outputs
    checked: dict[str, Any] = {}  # overrides: a mapping (Python) or --set KEY=VALUE strings (CLI), checked below
    if overrides and obj is not None:
        raise HarnessError("overrides change a registered controller's options, not an object's")
    if overrides:
        from controllers.registry import check_overrides

        checked = check_overrides(spec, overrides)
    args = (spec, robot, stage.source, list(seeds), str(out), plots, quiet, checked, runs)
    if not file_spec:
        return _evaluate(*args, obj=obj)
    if ":" in spec:
        path, attr = spec.rsplit(":", 1)
        args = (f"{Path(path).resolve()}:{attr}",) + args[1:]
    proc = multiprocessing.get_context("spawn").Process(target=_child, args=args)
    proc.start()
    proc.join()
    if proc.exitcode == 2:
        raise HarnessError(f"the {stage.kind} evaluation of {spec} stopped with the error above")
    if proc.exitcode != 0 or not scores_file.exists():
        raise HarnessError(f"the controller's process died (exit {proc.exitcode}) during the {stage.kind} "
                           "evaluation: no scores written")
    return json.loads(scores_file.read_text())


def _read_runs(path: Path) -> list[dict[str, Any]]:
    """The per-run table a v3 / hw evaluation wrote (v3_runs.csv, hw_experiments.csv), numbers as numbers."""
    import csv

    def value(v: str) -> Any:
        for cast in (int, float):
            try:
                return cast(v)
            except ValueError:
                pass
        return v

    with path.open(newline="") as fh:
        return [{k: (v if k == "failure" else value(v)) for k, v in row.items()} for row in csv.DictReader(fh)]


def stage_evaluation(spec: str, obj: Any, robot: str, stage: Stage, seeds: list[int], out: str | Path | None = None,
                     plots: bool = True, progress: bool = True, overrides: Any = None,
                     runs: int | None = None) -> Evaluation:
    """:func:`scoring.evaluate` on a v3 or hw stage: :func:`evaluate_stage` into ``out`` (None: a temporary
    folder, nothing kept) and the :class:`~scoring.evaluation.Evaluation` of what it wrote."""
    import shutil
    import tempfile

    from controllers.registry import is_file_spec
    from simulator.trajectory import read_trajectory_csv

    tmp = None if out is not None else tempfile.mkdtemp(prefix="dpbench-")
    folder = Path(out) if out is not None else Path(tmp)
    try:
        scores = evaluate_stage(spec, robot, stage, seeds, folder, plots=plots and out is not None,
                                quiet=not progress, overrides=overrides,
                                file_spec=obj is None and is_file_spec(spec), runs=runs, obj=obj)
        rows = _read_runs(folder / ("v3_runs.csv" if stage.kind == "v3" else "hw_experiments.csv"))
        traj = read_trajectory_csv(folder / "trajectory.csv")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    part = scores[stage.kind]
    failed = part.get("n_failed", sum(1 for r in rows if r.get("failure")))
    notes = [f"{failed} of {len(rows)} runs failed in the controller (scored 0)"] if failed else []
    return Evaluation(robot, scores["controller"], stage.name, list(seeds), "all", scores, rows, traj,
                      stage.robot_parameters(robot), notes, len(rows), kind=stage.kind)
