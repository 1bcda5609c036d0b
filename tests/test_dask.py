"""The Dask backend with a real ``distributed.LocalCluster`` of worker processes: byte-identical to the embedded
pool (a full 722-run benchmark once), a worker killed by its pid mid-benchmark, local:N, in-memory objects."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

import scoring
from scoring.runner import rows_to_csv
from simulator.common import HarnessError
from tests.cli import assert_one_line_error, cli
from tests.small_stage import small_stage_file

distributed = pytest.importorskip("distributed")

# one worker of ``pytest -n`` (--dist loadgroup) runs the whole module: the module's cluster is started once
pytestmark = pytest.mark.xdist_group("dask_cluster")


@pytest.fixture(scope="module")
def cluster():
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 3}):
        lc = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                      silence_logs=50)
    yield lc
    lc.close()


def test_full_benchmark_byte_identical_on_a_dask_cluster_and_the_pool(cluster, tmp_path):
    """The whole stage-v2 benchmark (nominal run + 722 runs) through the scheduler's address (the remote path:
    workers get the spec and build the controller themselves) and through the embedded pool."""
    dask_ev = scoring.evaluate("mcpilco", "pendubot", jobs=2, scheduler=cluster.scheduler_address, progress=False,
                               out=tmp_path / "dask", plots=False)
    pool_ev = scoring.evaluate("mcpilco", "pendubot", jobs=2, progress=False, out=tmp_path / "pool", plots=False)
    assert len(dask_ev.rows) == 722 and dask_ev.simulated == 722
    for name in ("scores.json", "robustness_runs.csv", "trajectory.csv"):
        assert (tmp_path / "dask" / name).read_bytes() == (tmp_path / "pool" / name).read_bytes(), name
    assert pool_ev.robustness == dask_ev.robustness


def test_killing_a_worker_process_mid_benchmark_still_gives_identical_results(cluster, tmp_path, monkeypatch):
    monkeypatch.setattr("scoring.runner.CHUNK_RUNS", 8)  # 12 tasks of 8 runs: the kill lands while work is left
    stage = str(small_stage_file(tmp_path))
    reference = scoring.evaluate("mcpilco", "pendubot", stage=stage, seeds=[0, 1], jobs=1, progress=False)
    client = distributed.Client(cluster)
    try:
        before = sorted(client.run(os.getpid).values())
        result: dict = {}

        def run() -> None:
            result["ev"] = scoring.evaluate("mcpilco", "pendubot", stage=stage, seeds=[0, 1], jobs=2,
                                            scheduler=client, progress=False)

        thread = threading.Thread(target=run)
        thread.start()
        deadline = time.monotonic() + 60
        busy = None
        while busy is None:  # a worker simulating a chunk (run_task; not setup_task, the controller's loading),
            #                  taken from one snapshot of the scheduler's tasks
            assert time.monotonic() < deadline, "no chunk started within 60 s"
            busy = next((addr for addr, keys in client.processing().items()
                         if any(str(key).startswith("run_task") for key in keys)), None)
            time.sleep(0.02)
        victim = client.run(os.getpid, workers=[busy])[busy]
        os.kill(victim, signal.SIGKILL)
        killed_while_running = thread.is_alive()
        thread.join(timeout=240)
        assert not thread.is_alive()
        assert killed_while_running
        deadline = time.monotonic() + 30
        while len(client.run(os.getpid)) < 2 and time.monotonic() < deadline:  # the nanny starts a new worker
            time.sleep(0.2)
        after = sorted(client.run(os.getpid).values())
    finally:
        client.close()
    assert victim in before and victim not in after
    ev = result["ev"]
    assert not any(r["failure"] for r in ev.rows)
    assert rows_to_csv(ev.rows) == rows_to_csv(reference.rows)
    assert ev.to_json() == reference.to_json()


class Damped:
    """An in-memory controller object (no file): runs in-process on the pool, pickled to a local cluster."""

    def get_control(self, t, x):
        return [-0.4 * x[2] + 0.2, 0.0]


def test_local_n_cluster_and_in_memory_objects(tmp_path):
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    inproc = scoring.evaluate(Damped(), "pendubot", stage=stage, seeds="0-1", jobs=2, progress=False)
    local = scoring.evaluate(Damped(), "pendubot", stage=stage, seeds="0-1", scheduler="local:2", progress=False)
    assert rows_to_csv(local.rows) == rows_to_csv(inproc.rows)
    assert local.to_json() == inproc.to_json()
    spec = scoring.evaluate("lqr", "pendubot", stage=stage, scheduler="local:1", progress=False)
    assert spec.simulated == len(spec.rows)


def test_in_memory_objects_are_refused_by_a_remote_cluster_and_bad_schedulers_are_one_line_errors(tmp_path):
    with pytest.raises(HarnessError, match="in-memory controller object runs only on the local backends"):
        scoring.evaluate(Damped(), "pendubot", scheduler="tcp://127.0.0.1:1", progress=False)
    # no --out: the default results/pendubot/lqr (locked while the scheduler is tried) under tmp_path, not the
    # checkout's results/
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--scheduler", "nonsense", cwd=tmp_path),
                          "--scheduler")
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--scheduler", "tcp://127.0.0.1:9",
                              "--criteria", "robustness", cwd=tmp_path), "cannot reach the Dask scheduler")


def test_remote_path_sends_the_stage_file_and_file_specs_and_records_dying_workers(cluster, tmp_path):
    """Through the scheduler's address (as from another machine): a custom stage file travels with the task, a
    file.py:NAME controller is built by the workers from its path, and a controller that ends its process (os._exit
    in every run: behind the trust boundary, its own process, not the Dask worker) gives failed runs, the benchmark
    complete."""
    from tests.cli import FIXTURES

    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    spec = f"{FIXTURES / 'zero_batch.py'}:CONTROLLER"
    remote = scoring.evaluate(spec, "pendubot", stage=stage, scheduler=cluster.scheduler_address, progress=False)
    pool = scoring.evaluate(spec, "pendubot", stage=stage, jobs=2, progress=False)
    assert remote.to_json() == pool.to_json() and rows_to_csv(remote.rows) == rows_to_csv(pool.rows)
    dying = scoring.evaluate(f"{FIXTURES / 'osexit_nominal.py'}:CONTROLLER", "pendubot", stage=stage,
                             criteria="robustness", scheduler="local:1", progress=False)
    assert len(dying.rows) == 3 * 10 + 3 + 3 + 2 * 3 * 2 + 2
    assert all(r["failure"].endswith("the controller's process ended (exit 5)") and not r["success"]
               for r in dying.rows)
    assert dying.robustness["overall"] == 0.0


SLOW = """import time
import numpy as np

class Slow:
    def get_control(self, t, x):
        time.sleep(0.005)
        return np.zeros(2)

CONTROLLER = Slow()
"""


def _dask_process(*args: str, **kw):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)


def test_a_cluster_without_workers_is_a_one_line_error_before_and_during_the_runs(tmp_path, monkeypatch):
    """A real scheduler (``dask scheduler``) with no worker: a one-line error instead of waiting for ever; then a
    worker (no nanny) killed while it computes the chunks: a one-line error once the cluster has had no worker for
    WORKERLESS_TIMEOUT (patched to 2 s)."""
    from scoring import dask_backend

    monkeypatch.setattr(dask_backend, "WORKERLESS_TIMEOUT", 2.0)
    monkeypatch.setattr(dask_backend, "WATCH_S", 0.5)
    info = tmp_path / "scheduler.json"
    scheduler = _dask_process("scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address", ":0",
                              "--scheduler-file", str(info))
    worker = None
    try:
        for _ in range(300):
            if info.exists() and info.read_text().strip():
                break
            time.sleep(0.1)
        import json

        address = json.loads(info.read_text())["address"]
        stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
        (tmp_path / "slow.py").write_text(SLOW)
        spec = f"{tmp_path / 'slow.py'}:CONTROLLER"
        t0 = time.monotonic()
        with pytest.raises(HarnessError, match="has no workers") as err:
            scoring.evaluate(spec, "pendubot", stage=stage, scheduler=address, progress=False, criteria="robustness")
        assert "\n" not in str(err.value) and time.monotonic() - t0 < 30
        worker = _dask_process("worker", address, "--no-nanny", "--nthreads", "1", "--dashboard-address", ":0")

        def kill_when_busy() -> None:
            client = distributed.Client(address, timeout="20s")
            try:
                for _ in range(600):
                    if any(client.processing().values()):
                        break
                    time.sleep(0.1)
                time.sleep(1.0)
                worker.kill()
            finally:
                client.close()

        killer = threading.Thread(target=kill_when_busy, daemon=True)
        killer.start()
        t0 = time.monotonic()
        with pytest.raises(HarnessError, match="has had no workers for 2 s") as err:
            scoring.evaluate(spec, "pendubot", stage=stage, scheduler=address, progress=False, criteria="robustness",
                             out=tmp_path / "o")
        assert "\n" not in str(err.value) and "rerun to resume" in str(err.value)
        assert time.monotonic() - t0 < 120
        killer.join(5)
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.kill()
                proc.wait(10)
