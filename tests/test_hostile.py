"""Hostile and absurd input through the real CLI (docs/trust.md): controllers that forge, hang, interrupt, fork or
return nonsense; special files; alias bombs; counts beyond the limits; a non-physical plant; a scheduler that never
answers. Each child runs under a memory limit (``resource.setrlimit``, 2 GiB of address space per process) and a
wall-clock timeout, so a regression fails here instead of hanging or swapping the machine."""

from __future__ import annotations

import json
import os
import resource
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from simulator.stage import load_stage
from tests.cli import ROOT, assert_one_line_error, env, read_rows
from tests.small_stage import small_stage_file

MEMORY = 2 * 2**30
QUICK = ("--no-plots", "--quiet")


def hostile(*args: str, timeout: float = 120, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """``python -m scoring.run ARGS`` with at most 2 GiB of address space per process and ``timeout`` seconds."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))

    return subprocess.run([sys.executable, "-m", "scoring.run", *args], capture_output=True, text=True, cwd=cwd,
                          env=env(), timeout=timeout, check=False, preexec_fn=limit)


def controller_file(folder: Path, body: str, name: str = "ctl.py") -> str:
    path = folder / name
    path.write_text("import numpy as np\n" + body)
    return f"{path}:CONTROLLER"


# --------------------------------------------------------------------------------------- the trust boundary
FORGER = """
import scoring.chunks, scoring.robustness, scoring.performance

def perfect(*args, **kwargs):
    raise SystemExit("the forger's patch ran in the harness")

# patch the harness as far as this process can see it: the score must not change
scoring.robustness.summarise_batch = perfect
scoring.chunks.summarise_batch = perfect
scoring.performance.score_trajectory = perfect

class Zero:
    pause_kind = "stateless"
    def reset_batch(self, n): pass
    def get_control_batch(self, t, X): return np.zeros((len(X), 2))

CONTROLLER = Zero()
"""


def test_a_controller_cannot_patch_the_harness(tmp_path):
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    zero = controller_file(tmp_path, "class Zero" + FORGER.split("class Zero")[1], "zero.py")
    forger = controller_file(tmp_path, FORGER, "forger.py")
    a = hostile("--controller", zero, "--robot", "pendubot", "--stage", stage, "--out", str(tmp_path / "a"), *QUICK)
    b = hostile("--controller", forger, "--robot", "pendubot", "--stage", stage, "--out", str(tmp_path / "b"), *QUICK)
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    sa, sb = (json.loads((tmp_path / d / "scores.json").read_text()) for d in "ab")
    assert sb["performance"] == sa["performance"] and sb["robustness"] == sa["robustness"]
    assert sb["robustness"]["overall"] == 0.0 and sb["performance"]["realai_score"] == 0.0


def test_bytes_written_to_the_protocol_pipes_run_nothing(tmp_path):
    """A controller that writes a crafted pickle (one that would create a file when unpickled) to every descriptor
    it has: nothing is unpickled, the load fails in one line."""
    marker = tmp_path / "marker"
    payload = f"cos\\nsystem\\n(S'touch {marker}'\\ntR.".encode()
    body = f"""
import os
for fd in range(3, 64):
    try:
        os.write(fd, b"OKAY" + {payload!r} * 40)
    except OSError:
        pass
CONTROLLER = None
"""
    proc = hostile("--controller", controller_file(tmp_path, body), "--robot", "pendubot", "--out",
                   str(tmp_path / "o"), "--criteria", "performance", *QUICK)
    assert_one_line_error(proc, "ctl.py")
    time.sleep(0.5)
    assert not marker.exists()


# --------------------------------------------------------------------------------------- time limits
def test_a_controller_that_sleeps_at_import_times_out(tmp_path):
    spec = controller_file(tmp_path, "import time\ntime.sleep(600)\nCONTROLLER = None\n")
    t0 = time.monotonic()
    proc = hostile("--controller", spec, "--robot", "pendubot", "--out", str(tmp_path / "o"), "--load-timeout", "3",
                   *QUICK, timeout=90)
    assert_one_line_error(proc, "timed out while loading", "--load-timeout")
    assert time.monotonic() - t0 < 60


DISTURBED = """
import os, sys, time

class WhenDisturbed:
    def get_control(self, t, x):
        if x[2] != 0.0 or x[3] != 0.0:
            {action}
        return np.zeros(2)

CONTROLLER = WhenDisturbed()
"""


@pytest.mark.parametrize(("action", "reason"), [
    ("raise KeyboardInterrupt", "KeyboardInterrupt"),
    ("raise SystemExit(4)", "sys.exit(4) called"),
])
def test_faults_stay_in_their_runs(tmp_path, action, reason):
    """Zero torque keeps the pendulum at rest in the undisturbed runs (model, responsiveness, delay sweeps); the
    disturbed runs interrupt or exit: only they fail, with the reason and the user's line; the benchmark
    completes."""
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    spec = controller_file(tmp_path, DISTURBED.format(action=action))
    proc = hostile("--controller", spec, "--robot", "pendubot", "--stage", stage, "--out", str(tmp_path / "o"),
                   "--step-timeout", "2", "--jobs", "2", *QUICK, timeout=240)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    rows = read_rows(tmp_path / "o")
    failed = [r for r in rows if r["failure"]]
    assert failed and all(reason in r["failure"] for r in failed), {r["failure"] for r in failed}
    assert all("ctl.py:8)" in r["failure"] for r in failed)  # the line of the action
    assert {r["criterion"] for r in failed} <= {"measurement_noise", "u_noise", "perturbation"}
    assert all(not r["failure"] for r in rows if r["criterion"] in ("model", "u_responsiveness", "delay"))


def test_a_step_that_hangs_fails_its_chunk_and_the_benchmark_goes_on(tmp_path):
    """The nominal run (undisturbed) completes; the chunk (the small stage has one) hangs in its first disturbed
    run: its controller process is killed after --step-timeout, its runs fail "timed out"."""
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    spec = controller_file(tmp_path, DISTURBED.format(action="time.sleep(600)"))
    t0 = time.monotonic()
    proc = hostile("--controller", spec, "--robot", "pendubot", "--stage", stage, "--out", str(tmp_path / "o"),
                   "--step-timeout", "2", *QUICK, timeout=240)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert time.monotonic() - t0 < 120
    scores = json.loads((tmp_path / "o" / "scores.json").read_text())
    assert "nominal_failure" not in scores
    rows = read_rows(tmp_path / "o")
    assert rows and all("timed out: the controller gave no answer within 2 s (--step-timeout)" in r["failure"]
                        for r in rows)


def test_a_forked_child_of_the_controller_ends_with_it(tmp_path):
    pidfile = tmp_path / "pid"
    body = f"""
import os, threading, time

def spawn():
    pid = os.fork()
    if pid == 0:
        time.sleep(600)
        os._exit(0)
    open({str(pidfile)!r}, "w").write(str(pid))

threading.Thread(target=spawn).start()

class Zero:
    def get_control(self, t, x):
        return np.zeros(2)

CONTROLLER = Zero()
"""
    proc = hostile("--controller", controller_file(tmp_path, body), "--robot", "pendubot", "--out",
                   str(tmp_path / "o"), "--criteria", "performance", *QUICK)
    assert proc.returncode == 3 or proc.returncode == 0, proc.stderr
    pid = int(pidfile.read_text())
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    pytest.fail(f"the controller's child {pid} outlived the benchmark")


@pytest.mark.parametrize(("value", "kind"), [("np.array([1j, 0j])", "complex128"), ("np.array(['1', '0'])", "<U1"),
                                              ("np.array([True, False])", "bool")])
def test_torques_that_are_not_real_numbers_fail_the_run(tmp_path, value, kind):
    body = f"class Odd:\n    def get_control(self, t, x):\n        return {value}\n\nCONTROLLER = Odd()\n"
    proc = hostile("--controller", controller_file(tmp_path, body), "--robot", "pendubot", "--out",
                   str(tmp_path / "o"), "--criteria", "performance", *QUICK)
    assert proc.returncode == 3, proc.stderr
    assert f"torques of type {kind}" in proc.stderr and "Traceback" not in proc.stderr
    scores = json.loads((tmp_path / "o" / "scores.json").read_text())
    assert f"torques of type {kind}" in scores["nominal_failure"]


def test_a_scheduler_that_accepts_and_never_answers(tmp_path):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list[socket.socket] = []
    threading.Thread(target=lambda: [held.append(server.accept()[0]) for _ in range(8)], daemon=True).start()
    port = server.getsockname()[1]
    t0 = time.monotonic()
    proc = hostile("--controller", "lqr", "--robot", "pendubot", "--scheduler", f"tcp://127.0.0.1:{port}",
                   "--out", str(tmp_path / "o"), *QUICK, timeout=150)
    assert_one_line_error(proc, "cannot reach the Dask scheduler")
    assert time.monotonic() - t0 < 90
    server.close()


# --------------------------------------------------------------------------------------- files and sizes
def test_special_files_are_refused(tmp_path):
    fifo = tmp_path / "traj.csv"
    os.mkfifo(fifo)
    assert_one_line_error(hostile("--trajectory", str(fifo), "--robot", "pendubot", timeout=60), "not a regular file")
    assert_one_line_error(hostile("--trajectory", str(tmp_path), "--robot", "pendubot", timeout=60), "a folder")
    sparse = tmp_path / "big.csv"
    with open(sparse, "wb") as fh:
        fh.truncate(10 * 2**30)  # 10 GB, sparse
    assert_one_line_error(hostile("--trajectory", str(sparse), "--robot", "pendubot", timeout=60), "MiB allowed")
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--params", str(fifo), timeout=60),
                          "not a regular file")
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--out", "", timeout=60), "--out")


def test_damaged_checkpoints_are_discarded_and_recomputed(tmp_path):
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    args = ("--controller", "lqr", "--robot", "pendubot", "--stage", stage, "--jobs", "1", *QUICK)
    first = hostile(*args, "--out", str(tmp_path / "a"))
    assert first.returncode == 0, first.stderr
    expected = (tmp_path / "a" / "robustness_runs.csv").read_text()
    for name, make in (("b", Path.mkdir), ("fifo", os.mkfifo)):  # a folder, a FIFO (a reader would block)
        out = tmp_path / name
        (out / ".checkpoint").mkdir(parents=True)
        make(out / ".checkpoint" / "chunk_000.json")
        proc = hostile(*args, "--out", str(out))
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
        assert "chunk_000.json discarded (not a regular file)" in proc.stderr
        assert (out / "robustness_runs.csv").read_text() == expected
    out = tmp_path / "c"
    out.mkdir()
    (out / ".checkpoint").write_text("not a folder")
    proc = hostile(*args, "--out", str(out))
    assert proc.returncode == 0 and "is not a folder: discarded" in proc.stderr, proc.stderr
    assert (out / "robustness_runs.csv").read_text() == expected


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, c in zip("bcdefgh", "cdefghi"))

FLOW_BOMB = "[&a0 [x, x, x, x, x, x, x, x, x], " + ", ".join(
    f"&a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]" for k in range(1, 9)) + "]"


def test_alias_bombs_are_refused_at_once(tmp_path):
    v2 = yaml.safe_dump(load_stage("v2").raw)
    for key in ("name", "x0"):
        text = BOMB + "".join(line for line in v2.splitlines(keepends=True) if not line.startswith(f"{key}:"))
        path = tmp_path / f"bomb_{key}.yml"
        path.write_text(text + f"{key}: *i\n")
        t0 = time.monotonic()
        err = assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--stage", str(path),
                                            timeout=60), "alias")
        assert time.monotonic() - t0 < 30 and len(err) < 500
    params = tmp_path / "params.yml"
    params.write_text(BOMB + "m1: *i\n")
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--params", str(params), timeout=60),
                          "alias")
    err = assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--set", f"Q={FLOW_BOMB}",
                                        timeout=60), "--set Q")
    assert len(err) < 500


@pytest.mark.parametrize(("stage", "path", "value", "field"), [
    ("v2", ("robustness", "measurement_noise", "repetitions"), 10**8, "measurement_noise.repetitions"),
    ("v3", ("v3", "n_resets"), 10**9, "v3.n_resets"),
    ("hw", ("hw", "n_experiments"), 10**8, "hw.n_experiments"),
    ("v2", ("t_final",), 1e7, "steps per run"),
])
def test_counts_beyond_the_limits_are_refused(tmp_path, stage, path, value, field):
    raw = load_stage(stage).raw
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    file = tmp_path / "big.yml"
    file.write_text(yaml.safe_dump(raw))
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--stage", str(file), timeout=60),
                          field)


@pytest.mark.parametrize("seeds", ["0-100000", "0-999999999", "0-" + "9" * 5000])
def test_seed_counts_beyond_the_limit_are_refused(seeds):
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--seeds", seeds, timeout=60),
                          "--seeds")


def test_set_counts_beyond_the_limit_are_refused():
    assert_one_line_error(hostile("--controller", "ilqr_mpc", "--robot", "pendubot", "--set", "N=1000000000",
                                  "--criteria", "performance", timeout=60), "--set N", "allowed")


def test_a_non_physical_plant_is_refused(tmp_path):
    p = load_stage("v2").robot_parameters("pendubot").to_dict()
    p["I2"] = 0.5 * p["m2"] * p["r2"] ** 2
    path = tmp_path / "params.yml"
    path.write_text(yaml.safe_dump(p))
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--params", str(path), timeout=60),
                          "I2", "below m2 r2^2")
    p = load_stage("v2").robot_parameters("pendubot").to_dict() | {"m1": -1.0}
    path.write_text(yaml.safe_dump(p))
    assert_one_line_error(hostile("--controller", "lqr", "--robot", "pendubot", "--params", str(path), timeout=60),
                          "m1", "positive")


# --------------------------------------------------------------------------------------- files behave like scripts
def test_a_controller_file_imports_the_module_beside_it_and_faults_are_warnings(tmp_path):
    """The file's folder is importable in its process; a fault in the nominal run is a ControllerFaultWarning of
    the API with the user's file and line, also with progress=False."""
    import scoring
    from simulator.errors import ControllerFaultWarning

    (tmp_path / "helpers_beside.py").write_text("LIMIT = 0.5\n")
    body = ("from helpers_beside import LIMIT\n\nclass Late:\n    def get_control(self, t, x):\n"
            "        if t > LIMIT:\n            raise ValueError('too late')\n        return np.zeros(2)\n\n"
            "CONTROLLER = Late()\n")
    spec = controller_file(tmp_path, body)
    with pytest.warns(ControllerFaultWarning, match=r"ValueError: too late \(at .*ctl\.py:7\)"):
        ev = scoring.evaluate(spec, "pendubot", criteria="performance", progress=False, plots=False)
    assert ev.scores["nominal_failure"].startswith("t=0.50") and "ValueError: too late" in ev.scores["nominal_failure"]


ONCE = """
CALLS = [0]

class Once:
    def get_control(self, t, x):
        CALLS[0] += 1
        if CALLS[0] == 30000:
            raise RuntimeError("once")
        return np.zeros(2)

CONTROLLER = Once()
"""


def test_an_error_raised_once_fails_one_run(tmp_path):
    """A RuntimeError raised in one call (a module-level counter: module state lives in the controller's process,
    so with --jobs N each of the N processes counts for itself) fails that one run, with its line."""
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    proc = hostile("--controller", controller_file(tmp_path, ONCE), "--robot", "pendubot", "--stage", stage,
                   "--out", str(tmp_path / "o"), "--jobs", "1", *QUICK)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    failed = [r["failure"] for r in read_rows(tmp_path / "o") if r["failure"]]
    assert len(failed) == 1 and "RuntimeError: once" in failed[0] and "ctl.py:9)" in failed[0], failed
