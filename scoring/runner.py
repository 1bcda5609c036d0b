"""Executing the benchmark: chunks, the embedded worker pool, verified checkpoints, progress.

The 722 robustness runs are split into chunks (a fixed function of the run list, independent of ``jobs``); each
chunk is one :func:`~simulator.simulate.simulate_batch` call.

* **Workers.** Chunks (and, for a user's ``file.py:NAME`` controller, the nominal run too) go to worker processes
  of an embedded pool that build the controller themselves from its spec, so nothing but names, numbers and result
  rows crosses process boundaries. A user's file never runs in the harness's own process, not even with
  ``jobs == 1``: a controller that ends its process (``os._exit``, a crash) takes only its worker with it. The pool
  retries that task once in a fresh worker and then records its runs as failed (``worker died, exit N``); the
  benchmark completes. Registered controllers run in-process with ``jobs == 1``.
* **Checkpoints.** Each finished chunk is written atomically to ``<checkpoint>/chunk_XXX.json`` with the run's
  fingerprint (stage file, seed, parameters, controller options, the code of the simulator, the controllers and
  the user's controller file, and the data files the controller declares), its run indices, row count and a
  sha256 checksum. On resume a chunk that does not verify is discarded and recomputed with a one-line notice.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import multiprocessing
import multiprocessing.connection
import os
import queue
import signal
import stat
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np

from scoring.robustness import (
    DETERMINISTIC,
    RUN_COLUMNS,
    SHARED,
    RunDef,
    noise_rngs,
    run_definitions,
    summarise_batch,
)
from scoring.workers import child_start, context, start_fork_server
from simulator.common import HarnessError, write_atomic
from simulator.controller import CONTROLLER_FAULTS, fault_text
from simulator.parameters import ModelParameters
from simulator.simulate import BatchResult, SimConfig, simulate_batch
from simulator.stage import Stage, load_stage, stage_from_dict

ROOT = Path(__file__).resolve().parents[1]
CHUNK_RUNS = 210  # stage v2: one chunk per 210-run sweep, one for the three small ones (chunks())
CHECKPOINT_FORMAT = 2
MAX_ATTEMPTS = 2  # a task whose worker dies is retried once in a fresh worker


def chunks(runs: Sequence[Any], size: int | None = None) -> list[list[int]]:
    """The chunks (batches, checkpoint units) of ``runs`` (run definitions or jobs): consecutive positions, the
    runs of one criterion together (split evenly into chunks of at most ``CHUNK_RUNS``), consecutive criteria
    with fewer runs merged up to that size. A fixed function of the run list, the same for any ``jobs``. For stage
    v2: the model sweep, the two noise sweeps, and responsiveness + delay + perturbation (722 runs, 4 chunks).
    So the plot of a criterion can be drawn once its chunk is done, while others are computed, and the
    stage-by-stage integration of the model sweep's Coulomb-friction runs is paid by that sweep alone."""
    size = size or CHUNK_RUNS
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


# ------------------------------------------------------------------------------------------------ seeds
@dataclasses.dataclass(frozen=True)
class Job:
    """One simulated robustness run of a benchmark over one or several seeds: the run definition of ``seed`` and
    the label of its ``seed`` column (``shared/...`` for a deterministic run shared by all seeds)."""

    seed: int
    run: RunDef
    label: str


def seed_list(seed: int | Sequence[int]) -> list[int]:
    seeds = [int(seed)] if isinstance(seed, (int, np.integer)) else [int(s) for s in seed]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise HarnessError(f"seeds must be distinct integers >= 0, got {seeds}")
    return seeds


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


def seed_rows(rows: Sequence[dict[str, Any]], seed: int, n_seeds: int) -> list[dict[str, Any]]:
    """The rows of one seed (its own runs and the shared deterministic ones), in run order."""
    if n_seeds == 1:
        return list(rows)
    own = [r for r in rows if r["seed"].startswith(f"{SHARED}/") or r["seed"].split("/", 1)[0] == str(seed)]
    return sorted(own, key=lambda r: r["run"])


#: sha256 of the files code_fingerprint read in this process, by (path, st_mtime_ns, st_size): a file is read again
#: when its timestamp or size changes. One modified less than _SETTLED_NS before it was read is not kept (a rewrite
#: of the same size can fall in the same tick of the file system's clock, and so keep the timestamp)
_DIGESTS: dict[tuple[str, int, int], bytes] = {}
_SETTLED_NS = 2_000_000_000


def _file_digest(p: Path) -> bytes:
    try:
        st = p.stat()
    except OSError:
        return b"<missing>"
    if not stat.S_ISREG(st.st_mode):
        return b"<missing>"
    key = (str(p), st.st_mtime_ns, st.st_size)
    digest = _DIGESTS.get(key)
    if digest is None:
        try:
            digest = hashlib.sha256(p.read_bytes()).digest()
        except OSError:
            return b"<missing>"
        if time.time_ns() - st.st_mtime_ns > _SETTLED_NS:
            _DIGESTS[key] = digest
    return digest


CODE_SUFFIXES = (".py", ".yml", ".csv", ".npz", ".json")


def _code_files() -> list[tuple[str, Path]]:
    """(name relative to ROOT, path) of every file with a CODE_SUFFIXES suffix under simulator/ and controllers/
    (symbolic links to files included, to folders not followed, __pycache__ skipped), in the order of the sorted
    paths."""
    found = []
    for folder in ("simulator", "controllers"):
        for top, dirs, names in os.walk(ROOT / folder):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            rel = os.path.relpath(top, ROOT)
            for name in names:
                path = os.path.join(top, name)
                if os.path.splitext(name)[1] in CODE_SUFFIXES and os.path.isfile(path):
                    found.append((os.path.join(rel, name), Path(path)))
    found.sort(key=lambda item: item[0].split(os.sep))
    return found


def code_fingerprint(extra_files: Sequence[Path] = ()) -> str:
    """sha256 over the code and data that determine results (simulator, controllers, scoring core) and
    ``extra_files`` (a user's controller file, the data files a controller declares)."""
    h = hashlib.sha256()
    files = _code_files() + [(f"scoring{os.sep}{name}", ROOT / "scoring" / name)
                             for name in ("robustness.py", "performance.py")]
    for p in map(Path, extra_files):
        files.append((str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p), p))
    for name, p in files:
        h.update(name.encode())
        h.update(_file_digest(p))
    return h.hexdigest()


def controller_files(spec: str) -> list[Path]:
    """The user's controller file for a ``file.py:NAME`` spec (hashed into the fingerprint)."""
    from controllers.registry import is_file_spec

    return [Path(spec.rsplit(":", 1)[0]).resolve()] if is_file_spec(spec) else []


def run_fingerprint(spec: str, robot: str, params: ModelParameters, stage: Stage, seed: int | Sequence[int],
                    overrides: Mapping[str, Any] | None = None, data: Sequence[Path] = ()) -> dict[str, Any]:
    """Everything a result depends on. Not covered: the modules a user's controller file imports itself."""
    seeds = seed_list(seed)
    seed = seeds[0] if len(seeds) == 1 else seeds
    runs = build_jobs(stage, params, seeds)
    stage_text = json.dumps(stage.raw, sort_keys=True, default=str)
    return {
        "format": CHECKPOINT_FORMAT, "spec": spec, "robot": robot, "stage": stage.name,
        "stage_file": hashlib.sha256(stage_text.encode()).hexdigest(), "stage_sha256": stage.sha256, "seed": seed, "params": params.to_dict(),
        "set": dict(sorted((overrides or {}).items())), "chunks": [[c[0], c[-1]] for c in chunks(runs)],
        "data_files": sorted(str(p) for p in data),
        "code": code_fingerprint(controller_files(spec) + [Path(p) for p in data]),
    }


def fingerprint_hash(fingerprint: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=str).encode()).hexdigest()


# ------------------------------------------------------------------------------------------------ checkpoints
def _checksum(record: Mapping[str, Any]) -> str:
    body = {k: v for k, v in record.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def chunk_record(fp_hash: str, k: int, indices: Sequence[int], rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The checkpoint of chunk ``k``: fingerprint, run indices, row count, rows and their checksum."""
    record = {"fingerprint": fp_hash, "chunk": k, "runs": list(indices), "n_rows": len(rows), "rows": list(rows)}
    record["checksum"] = _checksum(record)
    return record


def _as_jobs(runs: Sequence[Any], seed: int | None) -> Sequence[Job]:
    if runs and isinstance(runs[0], Job):
        return runs
    return [Job(int(seed or 0), r, r.seed_label(int(seed or 0))) for r in runs]


def verify_chunk(record: Any, fp_hash: str, k: int, indices: Sequence[int], runs: Sequence[Any],
                 seed: int | None = None) -> str | None:
    """None if ``record`` is the complete, unchanged checkpoint of chunk ``k`` of this run, else why not.
    ``runs``: the jobs of the benchmark (or the run definitions of one ``seed``)."""
    jobs = _as_jobs(runs, seed)
    if not isinstance(record, dict) or not {"fingerprint", "chunk", "runs", "n_rows", "rows", "checksum"} <= set(record):
        return "not a checkpoint of this version"
    if record["fingerprint"] != fp_hash:
        return "made with other inputs"
    if record["chunk"] != k or record["runs"] != list(indices):
        return "holds other runs"
    rows = record["rows"]
    if not isinstance(rows, list) or record["n_rows"] != len(indices) or len(rows) != len(indices):
        return f"{len(rows) if isinstance(rows, list) else 0} rows, expected {len(indices)}"
    if record["checksum"] != _checksum(record):
        return "checksum mismatch: edited or corrupt"
    for i, row in zip(indices, rows):
        job = jobs[i]
        r = job.run
        if not isinstance(row, dict) or set(row) != set(RUN_COLUMNS) or row["run"] != r.index or (
            row["criterion"], row["parameter"], row["value"], row["repetition"], row["seed"]
        ) != (r.criterion, r.parameter, r.value, r.repetition, job.label):
            return f"row of run {i} does not match its definition"
    return None


class Checkpoints:
    """The verified chunk files of one run in ``folder``; anything that does not verify is discarded."""

    def __init__(self, folder: Path, fingerprint: Mapping[str, Any], parts: list[list[int]], runs: Sequence[Any],
                 seed: int | None, notice: Callable[[str], None]):
        self.folder, self.parts, self.runs, self.seed, self.notice = folder, parts, runs, seed, notice
        self.fp_hash = fingerprint_hash(fingerprint)
        folder.mkdir(parents=True, exist_ok=True)
        # for people only: every chunk carries (and is verified against) the fingerprint itself
        write_atomic(folder / "fingerprint.json",
                     json.dumps({"hash": self.fp_hash, **fingerprint}, indent=1, default=str) + "\n")

    def path(self, k: int) -> Path:
        return self.folder / f"chunk_{k:03d}.json"

    def load(self) -> dict[int, list[dict[str, Any]]]:
        done: dict[int, list[dict[str, Any]]] = {}
        other_inputs = 0
        for k, indices in enumerate(self.parts):
            f = self.path(k)
            if not f.exists():
                continue
            try:
                record = json.loads(f.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as err:
                why: str | None = "empty file" if f.stat().st_size == 0 else f"unreadable ({type(err).__name__})"
            else:
                why = verify_chunk(record, self.fp_hash, k, indices, self.runs, self.seed)
            if why is None:
                done[k] = record["rows"]
                continue
            f.unlink()
            if why == "made with other inputs":
                other_inputs += 1
            else:
                self.notice(f"checkpoint {f.name} discarded ({why}): recomputing its {len(indices)} runs")
        for f in self.folder.glob("chunk_*.json"):  # chunk files this run does not have (another chunking)
            if f not in {self.path(k) for k in range(len(self.parts))}:
                f.unlink()
                other_inputs += 1
        if other_inputs:
            self.notice(f"discarded {other_inputs} checkpoint chunk(s) of an earlier run with other inputs")
        return done

    def save(self, k: int, rows: list[dict[str, Any]]) -> None:
        write_atomic(self.path(k), json.dumps(chunk_record(self.fp_hash, k, self.parts[k], rows)))


def check_complete(rows: Sequence[dict[str, Any]], runs: Sequence[Any], seed: int | None = None) -> None:
    """Sub-scores come only from the complete run set: every run exactly once, each row its own definition."""
    jobs = _as_jobs(runs, seed)
    if len(rows) != len(jobs) or [r["run"] for r in rows] != [j.run.index for j in jobs]:
        raise HarnessError(f"internal error: {len(rows)} result rows for {len(jobs)} robustness runs")
    for row, job in zip(rows, jobs):
        r = job.run
        if (row["criterion"], row["value"], row["repetition"], row["seed"]) != (
                r.criterion, r.value, r.repetition, job.label):
            raise HarnessError(f"internal error: result row {r.index} does not match its run")


# ------------------------------------------------------------------------------------------------ simulation
def simulate_chunk(controller: Any, runs: Sequence[Any], stage: Stage, seed: int | None = None,
                   progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Simulate some robustness runs (jobs, or run definitions of one ``seed``) as one batch and summarise them
    into result rows. A plant that diverges (overflow to inf/NaN) makes a failed run, not a screenful of numpy
    warnings."""
    jobs = _as_jobs(runs, seed)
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


def failed_rows(runs: Sequence[Any], seed: int | None, reason: str) -> list[dict[str, Any]]:
    """Rows of runs that produced no simulation (their worker died): failed, with the reason, no final state."""
    nan = float("nan")
    return [{"run": j.run.index, "criterion": j.run.criterion, "parameter": j.run.parameter, "value": j.run.value,
             "repetition": j.run.repetition, "seed": j.label, "success": False, "q1": nan, "q2": nan,
             "dq1": nan, "dq2": nan, "cost": nan, "failure": reason} for j in _as_jobs(runs, seed)]


def nominal_run(controller: Any, params: ModelParameters, stage: Stage) -> BatchResult:
    with np.errstate(over="ignore", invalid="ignore"):  # as in simulate_chunk
        return simulate_batch(controller, params, config=SimConfig.from_stage(stage))


# ------------------------------------------------------------------------------------------------ worker side
def _worker_main(conn: Any, setup: dict[str, Any]) -> None:
    """A worker: build the controller from its spec, report ``ready`` (or the one-line error), build the run list
    (while the harness, told it is ready, sets up its chunks: ``setup["runs"]``), then run tasks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's business: it ends the workers
    parent = os.getppid()
    from controllers.registry import data_files, load_controller_spec

    try:
        if "stage_raw" in setup:  # a user's stage file: the contents the harness validated (Benchmark._setup)
            stage = stage_from_dict(setup["stage_raw"], setup["stage"], sha256=setup["stage_sha256"])
        else:
            stage = load_stage(setup["stage"])
        params = ModelParameters.from_dict(setup["params"])
        controller = load_controller_spec(setup["spec"], setup["robot"], params=params, stage=stage.name,
                                          overrides=setup["overrides"])
        info = {"data_files": [str(p) for p in data_files(setup["spec"], setup["robot"], setup["overrides"])]}
    except CONTROLLER_FAULTS as err:
        conn.send(("setup_error", str(err) if isinstance(err, HarnessError) else fault_text(err)))
        return
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    conn.send(("ready", info))
    runs: list[Job] | None = None
    if setup.get("runs", True):  # the run list now, while the harness sets up its chunks (not after the first one)
        runs = build_jobs(stage, params, seed_list(setup["seed"]))
    n_steps = len(stage.time_grid()) - 1
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg[0] == "stop":
            return
        _, tid, kind, payload = msg
        try:
            if kind == "nominal":
                res = nominal_run(controller, params, stage)
                result: Any = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)}
            else:
                if runs is None:
                    runs = build_jobs(stage, params, seed_list(setup["seed"]))
                chunk = [runs[i] for i in payload]

                def progress(step: int, tid: int = tid, size: int = len(chunk)) -> None:
                    if os.getppid() != parent:  # the harness is gone (kill -9): stop computing
                        os._exit(1)
                    conn.send(("progress", tid, int(size * step / n_steps)))

                result = simulate_chunk(controller, chunk, stage, progress=progress)
        except CONTROLLER_FAULTS as err:  # e.g. a factory that raises when asked for a run's instance
            conn.send(("fault", tid, fault_text(err)))
            continue
        conn.send(("done", tid, result))


def death_text(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = "unknown signal"
        return f"worker died, signal {-exitcode} ({name})"
    return f"worker died, exit {exitcode}"


class _Worker:
    def __init__(self, ctx: Any, setup: dict[str, Any]):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, setup), daemon=True)
        self.ready = False
        self.task: int | None = None
        self.shown = 0  # runs of the current task shown on the progress bar
        with child_start(env=False):
            self.proc.start()  # waits until the fork server runs (it may still be loading the modules)
        child.close()


class WorkerPool:
    """The embedded pool: ``n`` spawned workers that build the controller from its spec. :meth:`start` spawns them
    and waits for the first one to load it (a controller that cannot be loaded is a one-line error before any
    run); :meth:`run` runs tasks, retrying once in a fresh worker a task whose worker died; :meth:`run_async` does
    that in a thread of this process while the caller goes on (:meth:`close` stops it)."""

    def __init__(self, n: int, setup: dict[str, Any], notice: Callable[[str], None]):
        self.n, self.setup, self.notice = max(1, n), setup, notice
        self.ctx = context()
        self.workers: list[_Worker] = []
        self.info: dict[str, Any] | None = None
        self.starts = 0
        self.stopping = False
        self._wake_r, self._wake_w = multiprocessing.Pipe(duplex=False)  # close() wakes run() in another thread
        self._thread: threading.Thread | None = None

    def _spawn(self) -> None:
        self.starts += 1
        self.workers.append(_Worker(self.ctx, self.setup))

    def start(self, wait: bool = True) -> dict[str, Any] | None:
        """Spawn the workers and wait until the first has loaded the controller; return its info (data files).
        ``wait=False``: only launch the fork server, without waiting for it; the workers are spawned by
        :meth:`wait_ready` or :meth:`run` (where a controller that cannot be loaded raises)."""
        start_fork_server()
        return self.wait_ready() if wait else None

    def wait_ready(self) -> dict[str, Any]:
        while len(self.workers) < self.n:
            self._spawn()
        while self.info is None:
            self._step(None)
        return self.info

    def _setup_failed(self, text: str) -> None:
        from controllers.registry import ControllerSpecError

        raise ControllerSpecError(text)

    def _step(self, handlers: Any) -> None:
        """Wait for one event from any worker and handle it."""
        waitables: list[Any] = [self._wake_r]
        for w in self.workers:
            waitables += [w.conn, w.proc.sentinel]
        ready = set(multiprocessing.connection.wait(waitables))
        if self.stopping:
            return
        for w in list(self.workers):
            dead = False
            if w.conn in ready or w.proc.sentinel in ready:
                try:
                    while w.conn.poll():
                        self._message(w, w.conn.recv(), handlers)
                except (EOFError, OSError):
                    dead = True
            if dead or (w.proc.sentinel in ready and not w.proc.is_alive()):
                w.proc.join()
                self.workers.remove(w)
                self._died(w, handlers)

    def _message(self, w: _Worker, msg: tuple, handlers: Any) -> None:
        kind = msg[0]
        if kind == "ready":
            w.ready = True
            if self.info is None:
                self.info = msg[1]
        elif kind == "setup_error":
            self._setup_failed(msg[1])
        elif handlers is not None:
            handlers(w, msg)

    def _died(self, w: _Worker, handlers: Any) -> None:
        text = death_text(w.proc.exitcode)
        if not w.ready:
            if self.info is None:
                spec = self.setup["spec"]
                how = text.removeprefix("worker died, ")
                self._setup_failed(f"controller '{spec}' ended its process while being loaded ({how})")
            if self.starts > 4 * self.n + 8:
                self._setup_failed(f"worker processes keep dying while loading the controller ({text})")
            return
        if w.task is not None and handlers is not None:
            handlers(w, ("died", w.task, text))

    def run(self, tasks: dict[int, tuple[str, Any]], on_done: Callable[[int, Any], None],
            on_failed: Callable[[int, str], None], on_progress: Callable[[int], None] | None = None,
            label: Callable[[int], str] = str) -> None:
        """Run ``tasks`` ({id: (kind, payload)}); ``on_done(id, result)``, or ``on_failed(id, reason)`` for a task
        whose worker died twice or whose controller faulted outside a run. ``on_progress(delta_runs)``. Tasks
        start in the order of ``tasks``."""
        queue = deque(tasks)
        attempts = dict.fromkeys(tasks, 0)
        pending = set(tasks)

        def rewind(w: _Worker) -> None:
            if on_progress is not None and w.shown:
                on_progress(-w.shown)
            w.shown = 0

        def handle(w: _Worker, msg: tuple) -> None:
            kind, tid = msg[0], msg[1]
            if kind == "progress":
                if on_progress is not None:
                    on_progress(msg[2] - w.shown)
                w.shown = msg[2]
                return
            w.task = None
            rewind(w)
            if kind == "done":
                pending.discard(tid)
                on_done(tid, msg[2])
            elif kind == "fault":
                pending.discard(tid)
                on_failed(tid, f"controller fault outside a run: {msg[2]}")
            elif kind == "died":
                attempts[tid] += 1
                if attempts[tid] < MAX_ATTEMPTS:
                    self.notice(f"{msg[2]} in {label(tid)}: retrying it once in a fresh worker")
                    queue.appendleft(tid)
                else:
                    pending.discard(tid)
                    on_failed(tid, msg[2])

        while len(self.workers) < min(self.n, len(queue)) and not self.stopping:
            self._spawn()
        while pending and not self.stopping:
            for w in self.workers:
                if w.ready and w.task is None and queue:
                    w.task = queue.popleft()
                    w.conn.send(("task", w.task, *tasks[w.task]))
            busy = sum(1 for w in self.workers if not w.ready or w.task is not None)
            if queue and len(self.workers) < self.n and busy >= len(self.workers):
                self._spawn()
            self._step(handle)

    def run_async(self, tasks: dict[Any, tuple[str, Any]], on_done: Callable[[Any, Any], None],
                  on_failed: Callable[[Any, str], None], on_progress: Callable[[int], None] | None = None,
                  label: Callable[[Any], str] = str,
                  on_exit: Callable[[], None] | None = None) -> Callable[[], None]:
        """:meth:`run` in a thread (its callbacks run there, then ``on_exit()``); returns ``wait()``, which
        waits for it and raises what it raised. Meanwhile this process may compute, but may call no other method
        of the pool but :meth:`close`."""
        error: list[BaseException] = []

        def main() -> None:
            try:
                self.run(tasks, on_done, on_failed, on_progress, label)
            except BaseException as err:  # noqa: BLE001 - handed to wait() in the caller's thread
                error.append(err)
            finally:
                if on_exit is not None:
                    on_exit()

        self._thread = threading.Thread(target=main, name="dpbench-pool", daemon=True)
        self._thread.start()

        def wait() -> None:
            if self._thread is not None:
                self._thread.join()
                self._thread = None
            if error:
                raise error[0]

        return wait

    def close(self, kill: bool = False) -> None:
        if self._thread is not None:  # a run() in another thread: stop it before touching the workers
            self.stopping = True
            self._wake_w.send_bytes(b"stop")
            self._thread.join()
            self._thread = None
        self.stopping = True
        for w in self.workers:
            if not kill:
                try:
                    w.conn.send(("stop",))
                except (OSError, ValueError):
                    pass
        for w in self.workers:
            if kill:
                w.proc.kill()
            w.proc.join(timeout=None if kill else 5)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()
        self.workers = []
        self._wake_r.close()
        self._wake_w.close()


# ------------------------------------------------------------------------------------------------ driver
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
    actually simulated (not taken from checkpoints)."""

    def __init__(self, spec: str, robot: str, params: ModelParameters, stage: Stage, seed: int | Sequence[int],
                 jobs: int, overrides: Mapping[str, Any] | None = None, controller: Any = None,
                 progress_bar: bool = True, notice: Callable[[str], None] = _stderr_notice,
                 scheduler: Any = None, in_memory: bool = False, robustness: bool = True):
        from controllers.registry import check_overrides, is_file_spec

        self.spec, self.robot, self.params, self.stage = spec, robot, params, stage
        self.seeds = seed_list(seed)
        self.seed = self.seeds[0] if len(self.seeds) == 1 else None
        self.jobs = max(1, jobs)
        self.in_memory = in_memory
        self.overrides = {} if in_memory else check_overrides(spec, overrides)
        self.controller = controller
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
        self._fingerprint: tuple[list[Path], dict[str, Any]] | None = None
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
            return self.dask
        if self.pool is None:
            tasks = len(chunks(self.runs)) + 1  # the chunks and the nominal run: more workers would idle
            self.pool = WorkerPool(min(self.jobs, tasks), self._setup(), self.notice)
            self.pool.start(wait=False)
        if wait and self.pool.info is None:
            info = self.pool.wait_ready()
            if self.isolated:
                self.data = [Path(p) for p in info["data_files"]]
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
        if self._fingerprint is None or self._fingerprint[0] != self.data:  # hashing the code takes a while
            fp = run_fingerprint(self.spec, self.robot, self.params, self.stage, self.seeds, self.overrides,
                                 self.data)
            if self._nonce is not None:  # an in-memory object's code is not known: its checkpoints never resume
                fp["object"] = self._nonce
            self._fingerprint = (list(self.data), fp)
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
        self.runs, self.parts = bench.runs, chunks(bench.runs)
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
