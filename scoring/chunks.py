"""The chunks of a benchmark: how its robustness runs are split into batches (the checkpoint units), how a chunk is
simulated into result rows, and the rows' CSV form.

The 722 robustness runs of stage v2 are split into chunks by a fixed function of the run list, independent of the
number of worker processes (:func:`chunks`); each chunk is one :func:`~simulator.simulate.simulate_batch` call
(:func:`simulate_chunk`), wherever it runs (in the harness's process, a pool worker, a Dask worker).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from scoring.jobs import Job, as_jobs
from scoring.robustness import RUN_COLUMNS, noise_rngs, summarise_batch
from simulator.errors import HarnessError
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult, SimConfig, simulate_batch
from simulator.stage import Stage

CHUNK_RUNS = 210  # stage v2: one chunk per 210-run sweep, one for the three small ones (chunks())


def chunks(runs: Sequence[Any], size: int | None = None, even: bool = False) -> list[list[int]]:
    """The chunks (batches, checkpoint units) of ``runs`` (run definitions or jobs): consecutive positions, the
    runs of one criterion together (split evenly into chunks of at most ``size``, default :data:`CHUNK_RUNS`),
    consecutive criteria with fewer runs merged up to that size. A fixed function of the run list, the same for any
    ``jobs``. For stage v2: the model sweep, the two noise sweeps, and responsiveness + delay + perturbation (722
    runs, 4 chunks). So the plot of a criterion can be drawn once its chunk is done, while others are computed,
    and the stage-by-stage integration of the model sweep's Coulomb-friction runs is paid by that sweep alone.

    ``even``: the whole list split into the fewest equal consecutive chunks of at most ``size`` (stage v2: 4 of
    180-181 runs), for a controller whose cost is the same for every run (:func:`simulator.controller.per_run`):
    by criterion its 722 runs would be 210 + 210 + 210 + 92, and two workers would wait for the one that got 420.
    The results are the same either way (every run is simulated on its own: ``simulate_batch``)."""
    size = size or CHUNK_RUNS
    if even:
        k = -(-len(runs) // size)
        bounds = [len(runs) * j // k for j in range(k + 1)]
        return [list(range(a, b)) for a, b in itertools.pairwise(bounds)]
    groups: list[list[int]] = []  # consecutive runs of one criterion
    last = None
    for i, r in enumerate(runs):
        criterion = r.run.criterion if isinstance(r, Job) else r.criterion
        if criterion != last:
            groups.append([])
            last = criterion
        groups[-1].append(i)
    out: list[list[int]] = []
    small: list[int] = []
    for group in groups:
        if len(group) > size:
            out += [small] if small else []
            small = []
            k = -(-len(group) // size)
            bounds = [len(group) * j // k for j in range(k + 1)]
            out += [group[a:b] for a, b in itertools.pairwise(bounds)]
        elif len(small) + len(group) <= size:
            small += group
        else:
            out.append(small)
            small = group
    return out + ([small] if small else [])


def simulate_chunk(controller: Any, runs: Sequence[Any], stage: Stage, seed: int | None = None,
                   progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Simulate some robustness runs (jobs, or run definitions of one ``seed``) as one batch and summarise them
    into result rows. A plant that diverges (overflow to inf/NaN) makes a failed run, not a screenful of numpy
    warnings."""
    jobs = as_jobs(runs, seed)
    defs = [j.run for j in jobs]
    with np.errstate(over="ignore", invalid="ignore"):
        result = simulate_batch(
            controller,
            [r.params for r in defs],
            [r.disturbances for r in defs],
            noise_rngs(defs, [j.seed for j in jobs]),
            config=SimConfig.from_stage(stage),
            progress=progress,
            measured=False,  # the rows need the true states and applied torques only
        )
    return summarise_batch(result, defs, stage, 0, labels=[j.label for j in jobs])


def nominal_run(controller: Any, params: ModelParameters, stage: Stage) -> BatchResult:
    """The nominal (performance) run of ``controller`` on ``params`` (divergence warnings silenced, as in
    :func:`simulate_chunk`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return simulate_batch(controller, params, config=SimConfig.from_stage(stage))


def failed_rows(runs: Sequence[Any], seed: int | None, reason: str) -> list[dict[str, Any]]:
    """Rows of runs that produced no simulation (their worker died): failed, with the reason, no final state."""
    nan = float("nan")
    return [{"run": j.run.index, "criterion": j.run.criterion, "parameter": j.run.parameter, "value": j.run.value,
             "repetition": j.run.repetition, "seed": j.label, "success": False, "q1": nan, "q2": nan,
             "dq1": nan, "dq2": nan, "cost": nan, "failure": reason} for j in as_jobs(runs, seed)]


def check_complete(rows: Sequence[dict[str, Any]], runs: Sequence[Any], seed: int | None = None) -> None:
    """Sub-scores come only from the complete run set: every run exactly once, each row its own definition."""
    jobs = as_jobs(runs, seed)
    if len(rows) != len(jobs) or [r["run"] for r in rows] != [j.run.index for j in jobs]:
        raise HarnessError(f"internal error: {len(rows)} result rows for {len(jobs)} robustness runs")
    for row, job in zip(rows, jobs):
        r = job.run
        if (row["criterion"], row["value"], row["repetition"], row["seed"]) != (
                r.criterion, r.value, r.repetition, job.label):
            raise HarnessError(f"internal error: result row {r.index} does not match its run")


def rows_to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """Deterministic CSV text of result rows (floats in shortest round-trip form)."""

    def fmt(v: Any) -> str:
        if isinstance(v, (bool, np.bool_)):
            return "True" if v else "False"
        if isinstance(v, float):
            return repr(v)
        text = str(v)
        return '"' + text.replace('"', '""') + '"' if ("," in text or '"' in text or "\n" in text) else text

    lines = [",".join(RUN_COLUMNS)] + [",".join(fmt(row[c]) for c in RUN_COLUMNS) for row in rows]
    return "\n".join(lines) + "\n"
