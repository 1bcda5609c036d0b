"""Controllers that fault beyond ``except Exception`` or cannot be copied, Ctrl-C, concurrent runs and stale
outputs: each case run as a user would, through the real CLI in a subprocess (fixtures in tests/fixtures/)."""

from __future__ import annotations

import json
import signal
import time

import pytest

from scoring.chunks import chunks
from tests.cli import FIXTURES, assert_complete, assert_one_line_error, cli, popen, read_rows, sigint_state

QUICK = ("--no-plots", "--quiet")


def spec(name: str, attr: str = "CONTROLLER") -> str:
    return f"{FIXTURES / name}:{attr}"


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_sys_exit_in_get_control_fails_those_runs_and_the_benchmark_completes(tmp_path, jobs):
    proc = cli("--controller", spec("exit_in_control.py"), "--robot", "pendubot", "--jobs", jobs,
               "--out", str(tmp_path), *QUICK)
    scores = assert_complete(proc, tmp_path)
    rows = read_rows(tmp_path)
    failed = [r for r in rows if r["failure"]]
    # the reason, with the file and line of the user's code
    assert failed and all(r["failure"].endswith(f"sys.exit(3) called (at {FIXTURES / 'exit_in_control.py'}:21)")
                          for r in failed)
    # the undisturbed runs (model sweep, responsiveness, delay) ran to the end, the disturbed ones exited
    assert {r["criterion"] for r in failed} == {"measurement_noise", "u_noise", "perturbation"}
    assert all(not r["failure"] for r in rows if r["criterion"] in ("model", "u_responsiveness", "delay"))
    assert scores["performance"]["swingup_success"] == 0 and "nominal_failure" not in scores
    assert "warning: " in proc.stderr and "failed in the controller" in proc.stderr


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_os_exit_in_get_control_kills_only_its_worker(tmp_path, jobs):
    """Chunk 1 (a plain controller's chunks are equal: runs 0-179, all of the undisturbed model sweep) finishes and
    is kept; in the other three chunks the controller's process ends at the first disturbed run (behind the trust
    boundary: the harness's worker lives on); their runs fail with the reason, and the next chunk gets a fresh
    controller process."""
    proc = cli("--controller", spec("exit_in_control.py", "KILLER"), "--robot", "pendubot", "--jobs", jobs,
               "--out", str(tmp_path), *QUICK)
    assert_complete(proc, tmp_path)
    rows = read_rows(tmp_path)
    first = len(chunks(rows, even=True)[0])
    assert first == 180 and all(r["criterion"] == "model" for r in rows[: first + 1])
    assert all(not r["failure"] for r in rows[:first])
    assert all(r["failure"].endswith("the controller's process ended (exit 3)") for r in rows[first:])
    assert "BrokenProcessPool" not in proc.stderr


def test_os_exit_in_the_nominal_run(tmp_path):
    """A failed nominal run: exit status 3 (the results written), 0 with --allow-failure."""
    failing = cli("--controller", spec("osexit_nominal.py"), "--robot", "acrobot", "--jobs", "1",
                  "--criteria", "performance", "--out", str(tmp_path / "strict"), *QUICK)
    assert failing.returncode == 3 and "--allow-failure" in failing.stderr, failing.stderr
    assert (tmp_path / "strict" / "scores.json").is_file()
    proc = cli("--controller", spec("osexit_nominal.py"), "--robot", "acrobot", "--jobs", "1",
               "--criteria", "performance", "--out", str(tmp_path), "--allow-failure", *QUICK)
    scores = assert_complete(proc, tmp_path, "performance")
    assert scores["nominal_failure"] == "t=1.000 s: the controller's process ended (exit 5)"
    assert scores["performance"]["realai_score"] == 0.0
    assert "warning: nominal run failed: t=1.000 s: the controller's process ended (exit 5)" in proc.stderr


@pytest.mark.parametrize(("name", "expect"), [("exit_at_import.py", "sys.exit"),
                                             ("osexit_at_import.py", "ended its process while being loaded (exit 4)")])
def test_exit_at_import_is_a_one_line_error(tmp_path, name, expect):
    proc = cli("--controller", spec(name), "--robot", "pendubot", "--out", str(tmp_path), *QUICK)
    assert_one_line_error(proc, name, expect)
    assert not (tmp_path / "scores.json").exists() and not (tmp_path / "trajectory.csv").exists()


def test_uncopyable_instance_is_refused_before_any_run(tmp_path):
    (tmp_path / "scores.json").write_text("{}")  # an earlier result stays as it was: no new run started
    proc = cli("--controller", spec("lock_controller.py"), "--robot", "pendubot", "--out", str(tmp_path), *QUICK)
    assert_one_line_error(proc, "cannot be deep-copied", "factory")
    assert not (tmp_path / "trajectory.csv").exists() and (tmp_path / "scores.json").read_text() == "{}"


def test_uncopyable_factory_product_gets_one_instance_per_run(tmp_path):
    proc = cli("--controller", spec("lock_controller.py", "make_controller"), "--robot", "pendubot", "--jobs", "2",
               "--out", str(tmp_path), *QUICK)
    assert_complete(proc, tmp_path)
    assert not [r for r in read_rows(tmp_path) if r["failure"]]  # no instance was shared between runs


def _wait_for(path, proc, limit=120.0):
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < limit, f"{path} did not appear"
        time.sleep(0.05)


def test_ctrl_c_concurrent_runs_and_tampered_checkpoints(tmp_path):
    """One out folder: a second concurrent run exits 2; Ctrl-C interrupts and keeps the finished chunks; chunks
    cut to their successful rows, edited, emptied or truncated are discarded with a notice and recomputed; a run
    with another seed never mixes in the rows of the first. The results equal an uninterrupted run's."""
    args = ("--controller", "lqr", "--robot", "acrobot", "--criteria", "robustness", "--jobs", "1", *QUICK)
    ref = tmp_path / "ref"
    first = popen(*args, "--out", str(ref))
    _wait_for(ref / ".run.json", first)
    second = cli(*args, "--seed", "1", "--out", str(ref))
    assert_one_line_error(second, "another scoring.run", "is writing there")
    first.communicate(timeout=300)
    assert first.returncode == 0
    expected_csv = (ref / "robustness_runs.csv").read_text()
    expected_scores = json.loads((ref / "scores.json").read_text())

    out = tmp_path / "out"
    ckpt = out / ".checkpoint"
    run = popen(*args, "--out", str(out))
    _wait_for(ckpt / "chunk_001.json", run)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130 and "interrupted" in err and "Traceback" not in err, (sigint_state(), err)
    assert not (out / "scores.json").exists()
    chunk0 = json.loads((ckpt / "chunk_000.json").read_text())
    chunk0["rows"] = [r for r in chunk0["rows"] if r["success"]]
    chunk0["n_rows"] = len(chunk0["rows"])  # consistent count, stale checksum
    (ckpt / "chunk_000.json").write_text(json.dumps(chunk0))
    chunk1 = json.loads((ckpt / "chunk_001.json").read_text())
    chunk1["rows"][5]["success"] = not chunk1["rows"][5]["success"]
    (ckpt / "chunk_001.json").write_text(json.dumps(chunk1))
    (ckpt / "chunk_002.json").write_text("")
    (ckpt / "chunk_003.json").write_text('{"fingerprint": "')
    (ckpt / "fingerprint.json").write_text("")
    (out / ".run.json").write_text("[")
    again = cli(*args, "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert "Traceback" not in again.stderr
    for name, why in (("chunk_000", "0 rows, expected 210"), ("chunk_001", "checksum"), ("chunk_002", "empty"),
                      ("chunk_003", "unreadable")):
        assert f"checkpoint {name}.json discarded ({why}" in again.stderr, again.stderr
    assert (out / "robustness_runs.csv").read_text() == expected_csv
    assert json.loads((out / "scores.json").read_text()) == expected_scores

    # interrupted again, then another seed into the same folder: nothing of seed 0 survives
    run = popen(*args, "--out", str(out))
    _wait_for(ckpt / "chunk_000.json", run)
    run.send_signal(signal.SIGINT)
    run.communicate(timeout=60)
    other = cli(*args, "--seed", "1", "--out", str(out))
    assert other.returncode == 0, other.stderr
    assert "of an earlier run with other inputs" in other.stderr
    assert all(r["seed"].startswith("1/") for r in read_rows(out))
    assert json.loads((out / "scores.json").read_text())["seeds"] == [1]


def test_outputs_of_an_earlier_run_with_other_inputs_are_removed(tmp_path):
    first = cli("--controller", "lqr", "--robot", "pendubot", "--criteria", "performance", "--out", str(tmp_path),
                "--quiet")
    assert_complete(first, tmp_path, "performance")
    assert (tmp_path / "timeseries.png").exists() and (tmp_path / "swingup.gif").exists()
    second = cli("--controller", "lqr", "--robot", "pendubot", "--criteria", "performance", "--seed", "1",
                 "--out", str(tmp_path), *QUICK)
    assert_complete(second, tmp_path, "performance")
    assert "outputs of an earlier run with other inputs" in second.stderr
    assert not (tmp_path / "timeseries.png").exists() and not (tmp_path / "swingup.gif").exists()
    assert json.loads((tmp_path / "scores.json").read_text())["seeds"] == [1]


def test_ctrl_c_interrupts_a_file_spec_run_in_its_workers_and_the_rerun_resumes(tmp_path):
    args = ("--controller", spec("exit_in_control.py"), "--robot", "pendubot", "--jobs", "1",
            "--criteria", "robustness", "--out", str(tmp_path), "--no-plots")
    run = popen(*args)
    _wait_for(tmp_path / ".checkpoint" / "chunk_000.json", run)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130 and "interrupted" in err and "Traceback" not in err, (sigint_state(), err)
    again = cli(*args, "--quiet")
    assert_complete(again, tmp_path, "robustness")
