"""The embedded worker pool: worker processes forked from a fork server, each building the controller from its spec
and running the benchmark's tasks (the nominal run, chunks of robustness runs) sent over a pipe.

* **Fork server.** Workers fork from a fork server started once per harness process (single-threaded, with the
  simulation modules preloaded), so a fresh worker costs a fork, not a Python start-up, and nothing of a user's
  controller survives from one worker into the next. The CLI launches the server before its own imports
  (:func:`start_fork_server`), so it loads the simulation modules while the harness starts: this module imports
  nothing heavy at its top (the worker's own imports are inside :func:`_worker_main`).
* **Workers.** Nothing but names, numbers and result rows crosses the process boundary: a worker builds the
  controller from the spec, reports ``ready`` (or the one-line error), then runs tasks. A user's file never runs in
  the harness's own process: a controller that ends its process (``os._exit``, a crash) takes only its worker
  with it.
* **Pool.** :class:`WorkerPool` retries a task whose worker died once in a fresh worker and then records it as
  failed (``worker died, exit N``); the benchmark completes. It is the executor that
  :class:`scoring.dask_backend.DaskBackend` mirrors on a Dask cluster (``start``, ``run``, ``close``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

from simulator.errors import ControllerSpecError, HarnessError

MAX_ATTEMPTS = 2  # a task whose worker dies is retried once in a fresh worker


# ------------------------------------------------------------------------------------------------ fork server
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def context() -> Any:
    """Workers fork from a fork server (started once per harness process, single-threaded, with the harness's
    simulation modules preloaded): a fresh worker costs a fork, not a Python start-up, and nothing of a user's
    controller survives from one worker into the next."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["scoring.pool", "scoring.chunks", "controllers.registry", "scoring.warm"])
    return ctx


@contextlib.contextmanager
def child_start(env: bool) -> Iterator[None]:
    """Around starting the fork server or a worker: with ``env`` (the fork server: its workers inherit its
    environment) single-threaded numeric libraries; SIGINT ignored while the child starts (from the main thread
    only), so Ctrl-C during its start-up prints nothing there either; a user's script not re-run there (the worker
    builds its controller from the spec and needs nothing of it: no ``__main__`` guard needed)."""
    saved_env = {v: os.environ.get(v) for v in THREAD_VARS} if env else {}
    os.environ.update({v: "1" for v in saved_env})
    old_sigint = None
    if threading.current_thread() is threading.main_thread():
        old_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
    main = sys.modules.get("__main__")
    main_file = getattr(main, "__file__", None) if getattr(main, "__spec__", None) is None else None
    try:
        if main_file is not None:
            del main.__file__
        yield
    finally:
        if main_file is not None:
            main.__file__ = main_file
        if old_sigint is not None:
            signal.signal(signal.SIGINT, old_sigint)
        for v, old in saved_env.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def start_fork_server() -> None:
    """Launch the workers' fork server now, without waiting for it: it loads the simulation modules while this
    process goes on (a worker's start waits for that). Nothing happens when it runs already."""
    from multiprocessing import forkserver

    context()
    with child_start(env=True):
        forkserver.ensure_running()


# ------------------------------------------------------------------------------------------------ workers
def _worker_main(conn: Any, setup: dict[str, Any]) -> None:
    """A worker: build the controller from its spec, report ``ready`` (or the one-line error), build the run list
    (while the harness, told it is ready, sets up its chunks: ``setup["runs"]``), then run tasks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's business: it ends the workers
    parent = os.getppid()
    from controllers.registry import data_files, load_controller_spec
    from scoring.jobs import Job, build_jobs
    from scoring.seeds import seed_list
    from simulator.controller import CONTROLLER_FAULTS, fault_text, per_run
    from simulator.parameters import ModelParameters
    from simulator.stage import load_stage, stage_from_dict

    try:
        if "stage_raw" in setup:  # a user's stage file: the contents the harness validated (Benchmark._setup)
            stage = stage_from_dict(setup["stage_raw"], setup["stage"], sha256=setup["stage_sha256"])
        else:
            stage = load_stage(setup["stage"])
        params = ModelParameters.from_dict(setup["params"])
        controller = load_controller_spec(setup["spec"], setup["robot"], params=params, stage=stage.name,
                                          overrides=setup["overrides"], limits=setup.get("limits"))
        info = {"data_files": [str(p) for p in data_files(setup["spec"], setup["robot"], setup["overrides"])],
                "per_run": per_run(controller)}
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
    try:
        _serve(conn, parent, controller, stage, params, setup, runs, n_steps)
    finally:
        close = getattr(controller, "close", None)  # a sandboxed controller: its process (group) ends too
        if callable(close):
            close()


def _serve(conn: Any, parent: int, controller: Any, stage: Any, params: Any, setup: dict[str, Any],
           runs: Any, n_steps: int) -> None:
    """The worker's task loop (:func:`_worker_main`)."""
    from scoring.chunks import nominal_run, simulate_chunk
    from scoring.jobs import build_jobs
    from scoring.seeds import seed_list
    from simulator.controller import CONTROLLER_FAULTS, fault_text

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
