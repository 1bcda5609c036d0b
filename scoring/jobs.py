"""The runs of a benchmark over its seeds (:mod:`scoring.seeds`): the jobs, one simulated robustness run each.

With one seed a benchmark's jobs are the stage's robustness runs in definition order (the single-seed layout).
With several the deterministic sweeps (model, responsiveness, delay) are simulated once for all of them, labelled
``shared/...`` in the ``seed`` column, and then come the stochastic runs of each seed (:func:`build_jobs`);
:func:`seed_rows` takes one seed's rows back out of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from scoring.robustness import DETERMINISTIC, SHARED, RunDef, run_definitions
from simulator.errors import HarnessError
from simulator.parameters import ModelParameters
from simulator.stage import Stage


@dataclasses.dataclass(frozen=True)
class Job:
    """One simulated robustness run of a benchmark over one or several seeds: the run definition of ``seed`` and
    the label of its ``seed`` column (``shared/...`` for a deterministic run shared by all seeds)."""

    seed: int
    run: RunDef
    label: str


def build_jobs(stage: Stage, params: ModelParameters, seeds: Sequence[int]) -> list[Job]:
    """The runs to simulate. One seed: its runs in definition order (the single-seed layout). Several seeds: the
    deterministic sweeps (model, responsiveness, delay) once, labelled ``shared/...``, then the stochastic runs of
    each seed. Raises if a deterministic run's definition differs between seeds (it would not be shareable)."""
    seeds = list(seeds)
    defs = {s: run_definitions(stage, params, s) for s in seeds}
    if len(seeds) == 1:
        return [Job(seeds[0], r, r.seed_label(seeds[0])) for r in defs[seeds[0]]]
    first = defs[seeds[0]]
    for s in seeds[1:]:
        for a, b in zip(first, defs[s]):
            if a.criterion in DETERMINISTIC and (a.params, a.disturbances, a.value) != (b.params, b.disturbances, b.value):
                raise HarnessError(f"internal error: deterministic run {a.index} differs between seeds")
    jobs = [Job(seeds[0], r, f"{SHARED}/" + "/".join(map(str, r.spawn_key))) for r in first
            if r.criterion in DETERMINISTIC]
    for s in seeds:
        jobs += [Job(s, r, r.seed_label(s)) for r in defs[s] if r.criterion not in DETERMINISTIC]
    return jobs


def as_jobs(runs: Sequence[Any], seed: int | None) -> Sequence[Job]:
    """``runs`` as jobs: jobs as they are, or the run definitions of one ``seed`` (None: 0) labelled as jobs."""
    if runs and isinstance(runs[0], Job):
        return runs
    return [Job(int(seed or 0), r, r.seed_label(int(seed or 0))) for r in runs]


def seed_rows(rows: Sequence[dict[str, Any]], seed: int, n_seeds: int) -> list[dict[str, Any]]:
    """The rows of one seed (its own runs and the shared deterministic ones), in run order."""
    if n_seeds == 1:
        return list(rows)
    own = [r for r in rows if r["seed"].startswith(f"{SHARED}/") or r["seed"].split("/", 1)[0] == str(seed)]
    return sorted(own, key=lambda r: r["run"])
