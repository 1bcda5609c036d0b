"""Executing a benchmark: one controller on one robot over one or several seeds, its nominal run and its
robustness runs, in this process, on the embedded worker pool or on a Dask cluster, resuming from verified
checkpoints, with a progress bar.

The parts it orchestrates live in modules of their own: the seeds and jobs (:mod:`scoring.jobs`), the chunks and
their simulation (:mod:`scoring.chunks`), the fingerprint and the checkpoints (:mod:`scoring.checkpoints`), the
worker pool (:mod:`scoring.pool`) and the Dask backend (:mod:`scoring.dask_backend`). Their public names are
importable from here too (``from scoring.runner import rows_to_csv``, as before the split).

Registered controllers run in-process with ``jobs == 1``; a user's ``file.py:NAME`` controller runs only in
workers (the nominal run too), not even with ``jobs == 1``.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Self

from scoring.checkpoints import (
    CHECKPOINT_FORMAT,
    ROOT,
    Checkpoints,
    _code_files,
    chunk_record,
    code_fingerprint,
    controller_files,
    fingerprint_hash,
    run_fingerprint,
    verify_chunk,
)
from scoring.chunks import (
    CHUNK_RUNS,
    check_complete,
    chunks,
    failed_rows,
    nominal_run,
    rows_to_csv,
    simulate_chunk,
)
from scoring.jobs import Job, build_jobs, seed_rows
from scoring.pool import MAX_ATTEMPTS, WorkerPool, death_text
from scoring.seeds import seed_list
from simulator.common import HarnessError
from simulator.controller import per_run
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult
from simulator.stage import Stage

__all__ = ["CHECKPOINT_FORMAT", "CHUNK_RUNS", "MAX_ATTEMPTS", "ROOT", "Benchmark", "Checkpoints", "Job", "Started",
           "WorkerPool", "_code_files", "build_jobs", "check_complete", "chunk_record", "chunks", "code_fingerprint",
           "controller_files", "death_text", "failed_rows", "fingerprint_hash", "nominal_run", "rows_to_csv",
           "run_fingerprint", "run_robustness", "seed_list", "seed_rows", "simulate_chunk", "verify_chunk"]


class _ProgressTicker:
    """Moves the run progress bar while one in-process chunk is being stepped."""

    def __init__(self, bar: Any, size: int, n_steps: int):
        self.bar, self.size, self.n_steps, self.shown = bar, size, n_steps, 0

    def __call__(self, step: int) -> None:
        new = int(self.size * step / self.n_steps)
        self.bar.update(new - self.shown)
        self.shown = new

    def finish(self) -> None:
        self.bar.update(self.size - self.shown)
        self.shown = self.size


def _stderr_notice(text: str) -> None:
    from tqdm import tqdm

    tqdm.write(f"note: {text}", file=sys.stderr)  # above a running progress bar, not through it


class Benchmark:
    """One controller on one robot over one or several seeds: the nominal run and the robustness runs, in-process,
    in the embedded pool or on a Dask cluster (``scheduler``, see :mod:`scoring.dask_backend`).

    Use as a context manager: ``prepare()`` builds (or, for a file spec, loads in a worker) the controller and
    raises :class:`~simulator.common.HarnessError` if it cannot; ``fingerprint()``; then ``nominal()`` and
    ``robustness(checkpoint)``. ``controller``: an already built instance (of ``spec``, or an in-memory object
    whose ``spec`` is only a label, ``in_memory=True``): it runs in this process on the embedded backend and is
    sent to the workers of a local Dask cluster, never to a remote one. ``simulated`` counts the robustness runs
    actually simulated (not taken from checkpoints). ``chunk_runs``: the most runs in one chunk (default
    :data:`CHUNK_RUNS`, read when the benchmark is made)."""

    def __init__(self, spec: str, robot: str, params: ModelParameters, stage: Stage, seed: int | Sequence[int],
                 jobs: int, overrides: Mapping[str, Any] | None = None, controller: Any = None,
                 progress_bar: bool = True, notice: Callable[[str], None] = _stderr_notice,
                 scheduler: Any = None, in_memory: bool = False, robustness: bool = True,
                 chunk_runs: int | None = None, limits: Any = None):
        from controllers.registry import check_overrides, is_file_spec

        self.spec, self.robot, self.params, self.stage = spec, robot, params, stage
        self.seeds = seed_list(seed)
        self.chunk_runs = chunk_runs or CHUNK_RUNS
        self.seed = self.seeds[0] if len(self.seeds) == 1 else None
        self.jobs = max(1, jobs)
        self.limits = limits  # a user's file: the time limits of its controller process (controllers.sandbox)
        self.in_memory = in_memory
        self.overrides = {} if in_memory else check_overrides(spec, overrides)
        self.controller = controller
        # a controller whose cost is the same per run gets equal chunks (scoring.chunks.chunks): known for an
        # object given here and, once loaded, for a user's file; a registered name keeps the criteria's chunks
        # (the same for any --jobs, without loading it)
        self.even = controller is not None and per_run(controller)
        self.progress_bar, self.notice = progress_bar, notice
        self.isolated = is_file_spec(spec) and controller is None  # a user's file runs only in workers
        self.pool: Any = None
        self.dask: Any = None
        if scheduler is not None:
            from scoring.dask_backend import DaskBackend

            self.dask = DaskBackend(scheduler, self.jobs, notice)
            if in_memory and not self.dask.local:
                raise HarnessError("an in-memory controller object runs only on the local backends (the embedded "
                                   "pool or --scheduler local[:N]); give a remote cluster a registered name or a "
                                   "file.py:NAME its workers can read")
        self.data: list[Path] = []
        self.runs = build_jobs(stage, params, self.seeds)
        self.simulated = 0
        self.robustness_runs = robustness  # False: the workers will get no chunk (they need no run list)
        self._nonce = os.urandom(8).hex() if in_memory else None
        self._fingerprint: tuple[list[Any], dict[str, Any]] | None = None
        self.started: Started | None = None  # the runs started by start() on the pool, until their results

    @property
    def pooled(self) -> bool:
        """Whether the embedded pool runs the nominal run and the chunks: always for a user's file, for a
        registered controller with ``jobs > 1`` (an in-memory object runs in this process)."""
        return self.dask is None and (self.isolated or (self.jobs > 1 and not self.in_memory))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close(kill=exc_type is not None)

    def close(self, kill: bool = False) -> None:
        if self.pool is not None:
            self.pool.close(kill=kill)
            self.pool = None
        if self.started is not None:
            self.started.close()
            self.started = None
        if self.dask is not None:
            self.dask.close()

    def _setup(self) -> dict[str, Any]:
        from controllers.registry import is_file_spec

        spec = self.spec
        if is_file_spec(spec):  # workers need not share the harness's current folder
            path, attr = spec.rsplit(":", 1)
            spec = f"{Path(path).resolve()}:{attr}"
        setup = {"spec": spec, "robot": self.robot, "params": self.params.to_dict(), "stage": self.stage.source,
                 "seed": self.seeds[0] if len(self.seeds) == 1 else self.seeds, "overrides": self.overrides,
                 "runs": self.robustness_runs}
        if self.limits is not None:
            setup["limits"] = self.limits.to_dict()
        if (self.dask is None or not self.dask.local) and Path(self.stage.source).suffix in (".yml", ".yaml"):
            # a remote worker need not see the harness's stage file; a pool worker need not parse it again (with
            # the pure-Python YAML parser, each one), and runs the contents this process validated
            setup["stage_raw"] = self.stage.raw
            setup["stage_sha256"] = self.stage.sha256
        return setup

    def _backend(self, wait: bool = True) -> Any:
        """The remote executor: the Dask cluster, or the embedded pool (started on first use; ``wait``: until a
        worker has loaded the controller, see :meth:`WorkerPool.start`)."""
        if self.dask is not None:
            if not self.dask.started:
                info = self.dask.start(self._setup(), self.controller if self.in_memory else None)
                if self.isolated:
                    self.data = [Path(p) for p in info["data_files"]]
                    self.even = bool(info.get("per_run"))
            return self.dask
        if self.pool is None:
            tasks = len(chunks(self.runs, self.chunk_runs)) + 1  # the chunks and the nominal run: more workers would idle
            self.pool = WorkerPool(min(self.jobs, tasks), self._setup(), self.notice)
            self.pool.start(wait=False)
        if wait and self.pool.info is None:
            info = self.pool.wait_ready()
            if self.isolated:
                self.data = [Path(p) for p in info["data_files"]]
                self.even = bool(info.get("per_run"))
        return self.pool

    def prepare(self, in_process: bool = True) -> None:
        """Load the controller (one-line error if it cannot be used) and learn the data files it declares. The
        workers of a pooled registered controller start loading it now; its errors come from
        :meth:`wait_ready` (or the first run); this process does not build it."""
        from controllers.registry import data_files, load_controller_spec

        if self.dask is not None or self.isolated:  # connect and load it on a worker now: errors before any run
            self._backend()
        elif self.pooled:
            self._backend(wait=False)
        if self.in_memory or self.isolated:
            return
        if self.controller is None and in_process and not self.pooled:
            self.controller = load_controller_spec(self.spec, self.robot, params=self.params, stage=self.stage.name,
                                                   overrides=self.overrides)
        self.data = data_files(self.spec, self.robot, self.overrides)

    def wait_ready(self) -> None:
        """Wait until a worker of a pooled controller has loaded it: a one-line error if it cannot be loaded."""
        if self.pooled:
            self._backend()

    def fingerprint(self) -> dict[str, Any]:
        key = [*self.data, self.even]
        if self._fingerprint is None or self._fingerprint[0] != key:  # hashing the code takes a while
            fp = run_fingerprint(self.spec, self.robot, self.params, self.stage, self.seeds, self.overrides,
                                 self.data, self.chunk_runs, self.even)
            if self._nonce is not None:  # an in-memory object's code is not known: its checkpoints never resume
                fp["object"] = self._nonce
            self._fingerprint = (key, fp)
        return dict(self._fingerprint[1])

    def nominal(self) -> tuple[BatchResult | None, str | None]:
        """The nominal run: (result, None), or (None, reason) when its worker died twice."""
        if not self.isolated and not self.pooled:
            if self.controller is None:
                self.prepare()
            res = nominal_run(self.controller, self.params, self.stage)
            return res, res.failure[0]
        out: dict[str, Any] = {}
        self._backend().run({0: ("nominal", None)}, lambda tid, r: out.update(result=r),
                            lambda tid, why: out.update(failed=why), label=lambda tid: "the nominal run")
        if "failed" in out:
            return None, out["failed"]
        res = BatchResult(**out["result"])
        return res, res.failure[0]

    def robustness(self, checkpoint: Path) -> list[dict[str, Any]]:
        """All robustness rows, resuming from the verified chunks in ``checkpoint``."""
        return self.start(checkpoint, nominal=False).robustness()

    def start(self, checkpoint: Path | None, nominal: bool = True) -> Started:
        """Start the nominal run (``nominal``) and the robustness runs (resuming from ``checkpoint``; None: no
        robustness runs). On the embedded pool both go to the workers at once (the nominal run first), served by
        a thread of this process, which goes on meanwhile (the plots of the nominal run while the workers
        compute the chunks); otherwise they run when asked for. Results: :meth:`Started.nominal`,
        :meth:`Started.robustness`."""
        return Started(self, checkpoint, nominal)


class _Robustness:
    """The robustness part of one :class:`Benchmark` run: its chunks, verified checkpoints and progress bar."""

    def __init__(self, bench: Benchmark, checkpoint: Path):
        self.bench = bench
        self.runs, self.parts = bench.runs, chunks(bench.runs, bench.chunk_runs, bench.even)
        self.store = Checkpoints(checkpoint, bench.fingerprint(), self.parts, self.runs, None, bench.notice)
        self.done = self.store.load()
        self.todo = [k for k in range(len(self.parts)) if k not in self.done]
        self.bar: Any = None

    def open_bar(self) -> None:
        from tqdm import tqdm

        b, parts = self.bench, self.parts
        seeds = f" ({len(b.seeds)} seeds)" if len(b.seeds) > 1 else ""
        self.bar = tqdm(total=len(self.runs), desc=f"robustness {b.robot}{seeds}", unit="run",
                        disable=not b.progress_bar, initial=sum(len(parts[k]) for k in self.done),
                        dynamic_ncols=True, mininterval=0.5)
        if self.done and self.todo:
            self.bar.write(f"resuming: {len(self.done)} of {len(parts)} chunks already done")

    def close_bar(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def finish(self, k: int, rows: list[dict[str, Any]], simulated: bool = True) -> None:
        self.store.save(k, rows)
        self.done[k] = rows
        if simulated:
            self.bench.simulated += len(self.parts[k])

    def tasks(self) -> dict[Any, tuple[str, Any]]:
        return {k: ("chunk", self.parts[k]) for k in self.todo}

    def on_done(self, k: int, rows: list[dict[str, Any]]) -> None:
        self.finish(k, rows)
        self.bar.update(len(self.parts[k]))

    def on_failed(self, k: int, why: str) -> None:
        self.finish(k, failed_rows([self.runs[i] for i in self.parts[k]], None, why), simulated=False)
        self.bar.update(len(self.parts[k]))

    def label(self, k: int) -> str:
        parts = self.parts
        return f"robustness chunk {k + 1} of {len(parts)} (runs {parts[k][0]}-{parts[k][-1]})"

    def run_here(self) -> None:
        """The chunks still to do, now: in this process or, on Dask, on the cluster."""
        b = self.bench
        if b.dask is None and not b.isolated and not b.pooled:
            if b.controller is None:
                b.prepare()
            n_steps = len(b.stage.time_grid()) - 1
            for k in self.todo:
                chunk_runs = [self.runs[i] for i in self.parts[k]]
                tick = _ProgressTicker(self.bar, len(chunk_runs), n_steps)
                rows = simulate_chunk(b.controller, chunk_runs, b.stage, progress=tick)
                tick.finish()
                self.finish(k, rows)
        elif self.todo:
            b._backend().run(self.tasks(), self.on_done, self.on_failed, self.bar.update, self.label)

    def rows(self) -> list[dict[str, Any]]:
        rows = [row for k in range(len(self.parts)) for row in self.done[k]]
        check_complete(rows, self.runs)
        return rows


class Started:
    """The nominal and robustness runs of a :class:`Benchmark`, started by :meth:`Benchmark.start`."""

    def __init__(self, bench: Benchmark, checkpoint: Path | None, nominal: bool):
        self.bench = bench
        self.want_nominal = nominal
        self.rob = _Robustness(bench, checkpoint) if checkpoint is not None else None
        self._out: dict[str, Any] = {}
        self._nominal_known = threading.Event()
        self._finished: queue.Queue[Any] = queue.Queue()  # chunks done (None: the pool's thread ended)
        self._wait: Callable[[], None] | None = None
        if not bench.pooled:
            return
        tasks: dict[Any, tuple[str, Any]] = {"nominal": ("nominal", None)} if nominal else {}
        if self.rob is not None:
            tasks |= self.rob.tasks()
        if not tasks:
            return
        if self.rob is not None:
            self.rob.open_bar()
        bench.started = self
        self._wait = bench._backend(wait=False).run_async(tasks, self._done, self._failed, self._progress,
                                                          self._label, on_exit=self._exited)

    # ---- callbacks, in the pool's thread
    def _done(self, tid: Any, result: Any) -> None:
        if tid == "nominal":
            self._out["nominal"] = result
            self._nominal_known.set()
        else:
            self.rob.on_done(tid, result)
            self._finished.put(tid)

    def _failed(self, tid: Any, why: str) -> None:
        if tid == "nominal":
            self._out["nominal_failed"] = why
            self._nominal_known.set()
        else:
            self.rob.on_failed(tid, why)
            self._finished.put(tid)

    def _exited(self) -> None:
        self._nominal_known.set()
        self._finished.put(None)

    def _progress(self, delta: int) -> None:
        if self.rob is not None and self.rob.bar is not None:
            self.rob.bar.update(delta)

    def _label(self, tid: Any) -> str:
        return "the nominal run" if tid == "nominal" else self.rob.label(tid)

    # ---- results, in the caller's thread
    def nominal(self) -> tuple[BatchResult | None, str | None]:
        """The nominal run: (result, None), or (None, reason) when its worker died twice."""
        if self._wait is None or not self.want_nominal:
            return self.bench.nominal()
        self._nominal_known.wait()
        if "nominal" not in self._out and "nominal_failed" not in self._out:
            self._wait()  # the pool's thread ended without it: raises what ended it
            raise HarnessError("internal error: the nominal run was not run")
        if "nominal_failed" in self._out:
            return None, self._out["nominal_failed"]
        res = BatchResult(**self._out["nominal"])
        return res, res.failure[0]

    def robustness(self, on_chunk: Callable[[dict[int, list[dict[str, Any]]]], None] | None = None,
                   ) -> list[dict[str, Any]]:
        """All robustness rows (waits for the workers). ``on_chunk(done)``: called in this thread, while the
        workers compute, each time chunks have finished on the pool, with {chunk: rows} of all finished ones."""
        rob = self.rob
        if rob is None:
            raise HarnessError("internal error: no robustness runs were started")
        try:
            if self._wait is not None:
                while on_chunk is not None and self._finished.get() is not None:
                    on_chunk(dict(rob.done))
                self._wait()
            else:
                rob.open_bar()
                rob.run_here()
            self._wait = None
        finally:
            rob.close_bar()
            self.bench.started = None
        return rob.rows()

    def close(self) -> None:
        if self.rob is not None:
            self.rob.close_bar()


def run_robustness(
    spec: str,
    robot: str,
    params: ModelParameters,
    stage: Stage,
    seed: int | Sequence[int],
    jobs: int,
    checkpoint: Path,
    controller: Any = None,
    progress_bar: bool = True,
    overrides: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """All robustness rows, resuming from ``checkpoint`` (verified chunks). ``controller``: an already built
    instance of a registered ``spec`` for in-process chunks with ``jobs == 1``. ``seed``: one or several."""
    with Benchmark(spec, robot, params, stage, seed, jobs, overrides=overrides, controller=controller,
                   progress_bar=progress_bar) as bench:
        bench.prepare(in_process=jobs <= 1)
        return bench.robustness(checkpoint)
