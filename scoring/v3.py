"""Stage v3 (stages.md V3): simulate K repetitions of the 60 s global-policy test, score uptime and swing-ups.

    from scoring.v3 import evaluate_v3
    result = evaluate_v3("mcpilco", "pendubot", seeds=(0,), repetitions=10, out="results/v3")

Each (seed, repetition) draws its reset schedule from its own stream (:func:`scoring.v3_resets.v3_rng`); all
repetitions of all seeds are simulated as one batch through :func:`simulator.simulate.simulate_batch`.

* up: end-effector height > height_fraction (l1 + l2) (0.45 m), on the reference-layout rows (T, X) of the run;
* uptime = sum(DT[up]) with DT = diff(T, prepend=0); **score = uptime / t_final**;
* swing-ups: rising edges of "up" (a run that starts up counts one at t = 0) that come at least
  ``swingup_deadtime`` (1 s) after the previous counted one.

Diagnostics (not part of the score; :func:`recovery`): the run's control segments are [0, first reset) and
[end of each reset, start of the next reset or t_final). Per segment, the **recovery time** is the time from its start
to its first "up" sample (none if it never gets up) and the **hold** is the fraction of its samples from that one on
that are up. The summary gives the median recovery time over all segments that get up, the fraction of segments that
never do, and the mean hold: a low score from slow swing-ups shows as a long recovery, one from falls as a low hold.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from scoring.v3_resets import ResetController, ResetSchedule, draw_schedule, v3_rng
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult, SimConfig, simulate_batch
from simulator.stage import Stage, load_stage_of_kind


def up_mask(X: np.ndarray, params: ModelParameters, height_fraction: float) -> np.ndarray:
    """[N] bool: end effector strictly above ``height_fraction (l1 + l2)``."""
    h = -params.l1 * np.cos(X[:, 0]) - params.l2 * np.cos(X[:, 0] + X[:, 1])
    return h > height_fraction * (params.l1 + params.l2)


def uptime(T: np.ndarray, up: np.ndarray) -> float:
    """sum(DT[up]) [s] with DT = diff(T, prepend=0)."""
    return float(np.sum(np.diff(T, prepend=0.0)[up]))


def swingup_count(T: np.ndarray, up: np.ndarray, deadtime: float) -> int:
    """Rising edges of ``up`` at least ``deadtime`` s after the previous counted one."""
    rising = np.flatnonzero(up & ~np.concatenate(([False], up[:-1])))
    count, last = 0, -math.inf
    for k in rising:
        if T[k] - last >= deadtime:
            count += 1
            last = T[k]
    return count


def score_run(T: np.ndarray, X: np.ndarray, params: ModelParameters, cfg: dict[str, Any], t_final: float) -> dict:
    """Uptime [s], score (uptime / t_final) and swing-up count of one run's rows T [N], X [N, 4]."""
    return score_up(T, up_mask(X, params, float(cfg["height_fraction"])), cfg, t_final)


def score_up(T: np.ndarray, up: np.ndarray, cfg: dict[str, Any], t_final: float) -> dict:
    """:func:`score_run` from the run's "up" mask [N]."""
    up_s = uptime(T, up)
    return {"uptime": up_s, "score": up_s / t_final, "n_swingups": swingup_count(T, up, float(cfg["swingup_deadtime"]))}


def recovery(T: np.ndarray, up: np.ndarray, intervals: Sequence[Sequence[float]]) -> list[dict[str, float | None]]:
    """Per control segment of one run (module docstring): its ``start`` and ``end`` [s], ``recovery`` (s from the
    start to the first up sample; None if never up) and ``hold`` (fraction up from that sample on; None if never)."""
    starts = [0.0] + [float(iv[1]) for iv in intervals]
    ends = [float(iv[0]) for iv in intervals] + [math.inf]
    first = np.searchsorted(T, starts, side="left")  # T is sorted: segment k is T[first[k]:stop[k]]
    stop = np.searchsorted(T, ends, side="left")
    rows = []
    for a, b, i, j in zip(starts, ends, first, stop):
        if i >= j:
            continue
        ups = np.flatnonzero(up[i:j])
        row = {"start": a, "end": float(min(b, T[-1])), "recovery": None, "hold": None}
        if len(ups):
            k = i + ups[0]
            row.update(recovery=float(T[k] - a), hold=float(up[k:j].mean()))
        rows.append(row)
    return rows


def recovery_summary(segments: Sequence[dict[str, float | None]]) -> dict[str, float | None]:
    """Median recovery time [s] over the segments that get up, the fraction that never do, and the mean hold of those
    that get up (None where there is nothing to average)."""
    rec = [s["recovery"] for s in segments if s["recovery"] is not None]
    hold = [s["hold"] for s in segments if s["hold"] is not None]
    n = len(segments)
    return {"recovery_median": float(np.median(rec)) if rec else None,
            "never_up_fraction": (n - len(rec)) / n if n else None,
            "hold_mean": float(np.mean(hold)) if hold else None}


def recovery_text(part: dict[str, Any]) -> str:
    """One line for a v3 summary's recovery keys ("–" for a result written before they existed)."""
    if part.get("recovery_median") is None and part.get("never_up_fraction") is None:
        return "–"
    med = part.get("recovery_median")
    hold = part.get("hold_mean")
    return (f"up after {'–' if med is None else f'{med:.2f} s'} (median), "
            f"{100.0 * part['never_up_fraction']:.0f} % of segments never up, "
            f"{'–' if hold is None else f'{100.0 * hold:.0f} %'} up once up")


@dataclasses.dataclass
class V3Run:
    """A simulated v3 batch: run i is (seeds[i], repetitions[i]) with ``schedules[i]``; ``result`` holds the
    records, ``intervals[i]`` the resets [(start, end, target index)], ``in_reset`` [n, N] the reset steps."""

    stage: Stage
    robot: str
    params: ModelParameters
    seeds: list[int]
    repetitions: list[int]
    schedules: list[ResetSchedule]
    result: BatchResult
    intervals: list[list[tuple[float, float, int]]]
    in_reset: np.ndarray


def build_controller(controller: Any, robot: str, stage: Stage, params: ModelParameters | None = None,
                     overrides: Any = None) -> Any:
    """A controller instance: ``controller`` itself, or a registered name / ``file.py:NAME`` spec (with ``--set``
    style ``overrides``) built for the plant the stage's controllers know (:meth:`Stage.controller_parameters`: the
    robot's own torque limits; for a ``hw`` stage the design model)."""
    if isinstance(controller, str):
        from controllers.registry import load_controller_spec

        return load_controller_spec(controller, robot, params=params or stage.controller_parameters(robot),
                                    stage=stage.source, overrides=overrides)
    return controller


def simulate_v3(controller: Any, robot: str, stage: Stage | str = "v3", seeds: Sequence[int] = (0,),
                repetitions: int | None = None, params: ModelParameters | None = None,
                progress: Callable[[int], None] | None = None) -> V3Run:
    """Simulate ``len(seeds) x repetitions`` v3 runs (default repetitions: the stage's) as one batch."""
    st = load_stage_of_kind(stage, "v3")
    cfg = st.v3
    reps = int(cfg["repetitions"] if repetitions is None else repetitions)
    if reps < 1:
        raise ValueError(f"repetitions must be >= 1, got {reps}")
    robot_params = params or st.robot_parameters(robot)
    tl1, tl2 = (float(v) for v in cfg["plant_torque_limit"])
    plant_params = robot_params.replace(tl1=tl1, tl2=tl2)
    ctrl = build_controller(controller, robot, st, robot_params)
    run_seeds = [int(s) for s in seeds for _ in range(reps)]
    run_reps = [r for _ in seeds for r in range(reps)]
    schedules = [draw_schedule(v3_rng(s, r), cfg, st.t_final) for s, r in zip(run_seeds, run_reps)]
    config = SimConfig.from_stage(st)
    n_steps = len(st.time_grid()) - 1
    wrapper = ResetController(ctrl, schedules, cfg, plant_params, robot_params, n_steps)
    with np.errstate(over="ignore", invalid="ignore"):
        result = simulate_batch(wrapper, plant_params, config=config, n=len(schedules), progress=progress)
    intervals = [[(float(a), float(b), int(c)) for a, b, c in iv] for iv in wrapper.intervals]
    for i, reason in wrapper.faults.items():  # a run whose own controller copy faulted
        if result.failure[i] is None:
            result.failure[i] = reason
    return V3Run(st, robot, robot_params, run_seeds, run_reps, schedules, result, intervals, wrapper.in_reset)


def score_v3(run: V3Run) -> dict[str, Any]:
    """Per-run rows and the summary (mean and population std over all runs) of a simulated batch."""
    st, cfg = run.stage, run.stage.v3
    rows, segments = [], []
    for i in range(len(run.seeds)):
        T, X, _ = run.result.trajectory(i).rows()
        with np.errstate(invalid="ignore"):
            up = up_mask(X, run.params, float(cfg["height_fraction"]))
        s = score_up(T, up, cfg, st.t_final)
        failure = run.result.failure[i]
        if failure:
            s = {"uptime": 0.0, "score": 0.0, "n_swingups": 0}
        else:
            segments += recovery(T, up, run.intervals[i])
        rows.append({"seed": run.seeds[i], "repetition": run.repetitions[i], **s,
                     "reset_times": [float(v) for v in run.schedules[i].times[:-1]],
                     "intervals": [list(iv) for iv in run.intervals[i]], "failure": failure or ""})
    scores = np.array([r["score"] for r in rows])
    return {
        "stage": st.name, "stage_sha256": st.sha256, "robot": run.robot,
        "controller_passive_limit": float(cfg["controller_passive_limit"]),
        "seeds": sorted(set(run.seeds)), "repetitions": len(rows) // max(1, len(set(run.seeds))),
        "score_mean": float(scores.mean()), "score_std": float(scores.std()),
        "score_min": float(scores.min()), "score_max": float(scores.max()),
        "uptime_mean": float(np.mean([r["uptime"] for r in rows])),
        "swingups_mean": float(np.mean([r["n_swingups"] for r in rows])),
        "swingups_std": float(np.std([r["n_swingups"] for r in rows])),
        "n_failed": sum(1 for r in rows if r["failure"]),
        **recovery_summary(segments),
        "runs": rows,
    }


def evaluate_v3(controller: Any, robot: str, stage: Stage | str = "v3", seeds: Sequence[int] = (0,),
                repetitions: int | None = None, params: ModelParameters | None = None,
                out: str | Path | None = None, plots: bool = True,
                progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Simulate and score stage v3 (see :func:`simulate_v3`, :func:`score_v3`); with ``out``, also write
    ``v3_runs.csv``, ``trajectory.csv`` (the first run) and, with ``plots``, ``v3_timeseries.png``,
    ``v3_uptime.png`` and ``swingup.gif`` there (:func:`write_v3_outputs`)."""
    run = simulate_v3(controller, robot, stage, seeds, repetitions, params, progress)
    summary = score_v3(run)
    if out is not None:
        write_v3_outputs(run, summary, Path(out), plots=plots)
    return summary


def write_v3_outputs(run: V3Run, summary: dict[str, Any], out: Path, plots: bool = True, gif: bool = True) -> list[Path]:
    """The v3 outputs into ``out``: runs table, first run's trajectory, plots and GIF. Returns the paths."""
    from simulator.trajectory import write_atomic

    out.mkdir(parents=True, exist_ok=True)
    lines = ["seed,repetition,uptime,score,n_swingups,n_resets,failure"]
    for r in summary["runs"]:
        lines.append(f"{r['seed']},{r['repetition']},{r['uptime']!r},{r['score']!r},{r['n_swingups']},"
                     f"{len(r['intervals'])},{r['failure']}")
    paths = [out / "v3_runs.csv"]
    write_atomic(paths[0], "\n".join(lines) + "\n")
    traj = run.result.trajectory(0)
    traj.save_csv(out / "trajectory.csv")
    paths.append(out / "trajectory.csv")
    if plots:
        from scoring.plots import plot_uptime_bars, plot_v3_timeseries

        hf = float(run.stage.v3["height_fraction"])
        paths.append(plot_v3_timeseries(traj, run.params, run.intervals[0], out / "v3_timeseries.png", hf))
        paths.append(plot_uptime_bars(summary, out / "v3_uptime.png"))
        if gif:
            from scoring.animation import animate_swingup

            paths.append(animate_swingup(traj, run.params, out / "swingup.gif", height_fraction=hf,
                                         shade=run.in_reset[0]))
    return paths
