"""Running the benchmark's chunks on a Dask cluster (``--scheduler``, ``scheduler=`` in :func:`scoring.evaluate`).

* ``tcp://HOST:8786`` (any address ``distributed.Client`` takes): an existing cluster, started with
  ``dask scheduler`` and ``dask worker tcp://HOST:8786`` on the machines; every worker needs this package (and a
  user's controller file at the same absolute path) installed.
* ``local`` or ``local:N``: a ``distributed.LocalCluster`` with N single-threaded worker processes (default: the
  ``jobs`` count), closed when the benchmark ends.
* a ``distributed.Client`` object: its cluster (local when that is a ``LocalCluster``), left open.

Workers receive the controller's *spec* (a registered name or a file path) and build the controller themselves
(cached per worker process); only an in-memory controller object given to the Python API travels pickled, and
only to a local cluster. A chunk is one task; results are the same rows as the embedded pool's, byte for byte.
A worker that dies (a controller calling ``os._exit``, a killed process) is replaced by its nanny and the task runs
again elsewhere; a task whose workers keep dying is recorded as failed runs (``worker died``). On a local cluster a
task is retried once (``distributed.scheduler.allowed-failures: 1``, as the embedded pool does).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from simulator.errors import ControllerSpecError, HarnessError, shown

_CACHE: dict[str, Any] = {}  # worker side: setup hash -> (controller, params, stage, jobs) or the setup error


def _setup_key(setup: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(setup, sort_keys=True, default=str).encode()).hexdigest()


def _load(setup: dict[str, Any], obj: Any) -> Any:
    """Worker side: (controller, params, stage, jobs, info) for ``setup``, built once per worker process."""
    from controllers.registry import data_files, load_controller_spec
    from scoring.jobs import build_jobs
    from scoring.seeds import seed_list
    from simulator.controller import CONTROLLER_FAULTS, fault_text, per_run
    from simulator.parameters import ModelParameters
    from simulator.stage import load_stage, stage_from_dict

    key = _setup_key(setup) + ("" if obj is None else f":{id(obj)}")
    if key in _CACHE:
        return _CACHE[key]
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        if "stage_raw" in setup:  # a remote worker gets the stage file's content, not its path
            stage = stage_from_dict(setup["stage_raw"], setup["stage"], sha256=setup.get("stage_sha256", ""))
        else:
            stage = load_stage(setup["stage"])
        params = ModelParameters.from_dict(setup["params"])
        if obj is not None:
            controller, info = obj, {"data_files": [], "per_run": per_run(obj)}
        else:
            controller = load_controller_spec(setup["spec"], setup["robot"], params=params, stage=stage.name,
                                              overrides=setup["overrides"], limits=setup.get("limits"))
            info = {"data_files": [str(p) for p in data_files(setup["spec"], setup["robot"], setup["overrides"])],
                    "per_run": per_run(controller)}
    except CONTROLLER_FAULTS as err:
        return ("setup_error", str(err) if isinstance(err, HarnessError) else fault_text(err))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    value = (controller, params, stage, build_jobs(stage, params, seed_list(setup["seed"])), info)
    _CACHE[key] = value
    return value


def setup_task(setup: dict[str, Any], obj: Any = None) -> tuple[str, Any]:
    """Worker side: load the controller; ("ready", info) or ("setup_error", one-line text)."""
    loaded = _load(setup, obj)
    if isinstance(loaded, tuple) and loaded and loaded[0] == "setup_error":
        return loaded
    return ("ready", loaded[4])


def run_task(setup: dict[str, Any], obj: Any, kind: str, payload: Any) -> tuple[str, Any]:
    """Worker side: one task of the benchmark, ("done", result) or ("fault", text) / ("setup_error", text)."""
    from scoring.chunks import nominal_run, simulate_chunk
    from simulator.controller import CONTROLLER_FAULTS, fault_text

    loaded = _load(setup, obj)
    if loaded[0] == "setup_error":
        return loaded
    controller, params, stage, jobs, _ = loaded
    try:
        if kind == "nominal":
            res = nominal_run(controller, params, stage)
            return ("done", {f.name: getattr(res, f.name) for f in dataclasses.fields(res)})
        return ("done", simulate_chunk(controller, [jobs[i] for i in payload], stage))
    except CONTROLLER_FAULTS as err:  # e.g. a factory that raises when asked for a run's instance
        return ("fault", fault_text(err))


def parse_scheduler(text: str) -> tuple[str, int | None]:
    """``local`` / ``local:N`` -> ("local", N or None); an address -> (address, None). One-line error otherwise."""
    m = re.fullmatch(r"local(?::(\d+))?", text.strip())
    if m:
        n = int(m.group(1)) if m.group(1) else None
        if n is not None and n < 1:
            raise HarnessError(f"--scheduler {text}: need at least one worker")
        return "local", n
    if re.fullmatch(r"(tcp|tls|ws|wss|inproc|ucx)://\S+", text.strip()):
        return text.strip(), None
    raise HarnessError(f"--scheduler {shown(text)}: expected local, local:N or a scheduler address such as "
                       "tcp://HOST:8786")


CONNECT_TIMEOUT = 20.0  # seconds to reach a scheduler and finish its handshake
RESULT_TIMEOUT = 600.0  # seconds for a worker to load the controller (its own time limits are shorter)
WATCH_S = 5.0  # while tasks wait, the cluster is checked this often (DaskBackend.run)
WORKERLESS_TIMEOUT = 60.0  # seconds a cluster may have no worker while tasks wait (a restarting worker has one)


def _connect_within(client_cls: Any, address: str, limit: float) -> Any:
    """``Client(address)`` within ``limit`` seconds, else a one-line error. The client is made in a thread of its
    own: a server that accepts the connection and never answers holds ``Client()`` forever (its ``timeout``
    bounds the TCP connect only); that thread is then left behind (a daemon)."""
    import dask

    out: list[Any] = []

    def connect() -> None:
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": f"{limit:g}s"}):
                out.append(client_cls(address, timeout=f"{limit:g}s"))
        except Exception as err:  # noqa: BLE001 - reported below, in one line
            out.append(err)

    thread = threading.Thread(target=connect, name="dpbench-dask-connect", daemon=True)
    thread.start()
    thread.join(limit + 5.0)
    if not out:
        raise HarnessError(f"--scheduler {address}: cannot reach the Dask scheduler (no handshake within "
                           f"{limit:g} s)")
    if isinstance(out[0], Exception):
        raise HarnessError(f"--scheduler {address}: cannot reach the Dask scheduler ({type(out[0]).__name__})")
    return out[0]


class DaskBackend:
    """The executor interface of :class:`scoring.pool.WorkerPool` (``start``, ``run``, ``close``) on Dask."""

    def __init__(self, scheduler: Any, jobs: int, notice: Callable[[str], None]):
        self.notice = notice
        self.client: Any = None
        self.cluster: Any = None
        self.own = False
        self.started = False
        self.setup: dict[str, Any] | None = None
        self.obj: Any = None
        self.startup_s = 0.0
        if isinstance(scheduler, str):
            self.address, n = parse_scheduler(scheduler)
            self.local = self.address == "local"
            self.n_workers = n or max(1, jobs)
        else:  # a distributed.Client
            from distributed import LocalCluster

            self.client = scheduler
            self.address = "client"
            self.local = isinstance(getattr(scheduler, "cluster", None), LocalCluster)
            self.n_workers = 0

    def _connect(self) -> None:
        import time

        import dask
        from distributed import Client, LocalCluster

        t0 = time.perf_counter()
        if self.client is None:
            self.own = True
            if self.local:
                with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                                      "distributed.worker.daemon": False}):
                    self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1, processes=True,
                                                dashboard_address=":0", silence_logs=50,
                                                env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})
                self.client = Client(self.cluster)
            else:
                self.client = _connect_within(Client, self.address, CONNECT_TIMEOUT)
        self.startup_s = time.perf_counter() - t0

    def start(self, setup: dict[str, Any], obj: Any = None) -> dict[str, Any]:
        """Connect (or start the local cluster) and load the controller on a worker: its declared data files, or a
        one-line :class:`~simulator.errors.ControllerSpecError`."""
        self._connect()
        self.setup, self.obj, self.started = setup, obj, True
        if not self.local:
            try:
                self.client.wait_for_workers(1, timeout=WORKERLESS_TIMEOUT)
            except TimeoutError:
                raise HarnessError(f"Dask scheduler {self.address} has no workers (none joined within "
                                   f"{WORKERLESS_TIMEOUT:g} s; start them with: dask worker {self.address})") from None
        try:
            status, info = self.client.submit(setup_task, setup, obj, pure=False).result(timeout=RESULT_TIMEOUT)
        except TimeoutError:
            raise ControllerSpecError(f"controller '{setup['spec']}': no Dask worker loaded it within "
                                      f"{RESULT_TIMEOUT:g} s") from None
        except Exception as err:  # noqa: BLE001 - KilledWorker: the controller ended its process at import
            raise ControllerSpecError(f"controller '{setup['spec']}' ended its worker process while being loaded "
                                      f"({type(err).__name__})") from None
        if status == "setup_error":
            raise ControllerSpecError(info)
        return info

    def run(self, tasks: dict[int, tuple[str, Any]], on_done: Callable[[int, Any], None],
            on_failed: Callable[[int, str], None], on_progress: Callable[[int], None] | None = None,
            label: Callable[[int], str] = str) -> None:
        """Run ``tasks`` on the cluster, each result handed on as it arrives. While tasks wait, the cluster is
        watched (:meth:`_check_alive`): a scheduler that stops answering, or a cluster without workers for
        :data:`WORKERLESS_TIMEOUT` s, ends the wait with a one-line error (what arrived before is kept)."""
        from distributed import wait
        from distributed.scheduler import KilledWorker

        futures = {self.client.submit(run_task, self.setup, self.obj, kind, payload, pure=False): tid
                   for tid, (kind, payload) in sorted(tasks.items())}
        pending, self._no_workers_since = set(futures), None
        while pending:
            try:
                done = wait(list(pending), timeout=WATCH_S, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                self._check_alive(len(pending), label(futures[min(pending, key=futures.get)]))
                continue
            for fut in sorted(done, key=futures.get):
                pending.discard(fut)
                tid = futures[fut]
                try:
                    status, result = fut.result()
                except KilledWorker:
                    on_failed(tid, "worker died (its Dask workers kept dying)")
                    continue
                if status == "done":
                    on_done(tid, result)
                elif status == "fault":
                    on_failed(tid, f"controller fault outside a run: {result}")
                else:
                    raise ControllerSpecError(result)

    def _check_alive(self, waiting: int, first: str) -> None:
        """Raise a one-line :class:`HarnessError` if the scheduler gives no answer within
        :data:`CONNECT_TIMEOUT` s or has had no worker for :data:`WORKERLESS_TIMEOUT` s."""
        out: list[Any] = []

        def ask() -> None:
            try:
                out.append(len(self.client.scheduler_info(n_workers=-1)["workers"]))
            except Exception as err:  # noqa: BLE001 - reported below, in one line
                out.append(err)

        thread = threading.Thread(target=ask, name="dpbench-dask-watch", daemon=True)
        thread.start()
        thread.join(CONNECT_TIMEOUT)
        where = f"Dask scheduler {self.address}" if not self.local else "the local Dask cluster"
        if not out or isinstance(out[0], Exception):
            why = f"no answer within {CONNECT_TIMEOUT:g} s" if not out else type(out[0]).__name__
            raise HarnessError(f"lost {where} ({why}) with {waiting} task(s) waiting, e.g. {first}; finished chunks "
                               "are kept: rerun to resume")
        if out[0] > 0:
            self._no_workers_since = None
            return
        now = time.monotonic()
        self._no_workers_since = self._no_workers_since or now
        if now - self._no_workers_since >= WORKERLESS_TIMEOUT:
            raise HarnessError(f"{where} has had no workers for {WORKERLESS_TIMEOUT:g} s with {waiting} task(s) "
                               f"waiting, e.g. {first}; finished chunks are kept: rerun to resume")

    def worker_pids(self) -> list[int]:
        return sorted(self.client.run(os.getpid).values())

    def close(self, kill: bool = False) -> None:
        if self.own and self.client is not None:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
            self.client = self.cluster = None
            self.started = False
