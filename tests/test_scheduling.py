"""The overlapped schedule of ``--jobs`` > 1: the nominal run and the robustness chunks go to the workers at once and
this process scores and plots the nominal run while they compute (scoring.runner.Benchmark.start). Every output
is the bytes of the in-process ``--jobs 1`` run."""

from __future__ import annotations

import sys
from pathlib import Path

import scoring
from scoring import plots
from scoring.api import FINAL_OUTPUTS
from tests.small_stage import small_stage_file


def test_jobs_1_and_2_write_the_same_files_plots_included(tmp_path, monkeypatch):
    monkeypatch.setattr("scoring.runner.CHUNK_RUNS", 12)  # several chunks per worker (their payloads carry the runs)
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    one = scoring.evaluate("mcpilco", "pendubot", stage=stage, jobs=1, progress=False, out=tmp_path / "one")
    early: list[str] = []  # the figures drawn while the workers computed other chunks
    real = plots.plot_criterion

    def counted(runs, criterion, *args, **kwargs):
        path = real(runs, criterion, *args, **kwargs)
        early.extend([criterion] if path is not None else [])
        return path

    monkeypatch.setattr(plots, "plot_criterion", counted)
    two = scoring.evaluate("mcpilco", "pendubot", stage=stage, jobs=2, progress=False, out=tmp_path / "two")
    assert one.simulated == two.simulated == len(one.rows) > 3 * 12
    assert early and len(set(early)) == len(early)
    for name in FINAL_OUTPUTS:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes(), name
    assert not (tmp_path / "two" / ".checkpoint").exists()


def test_pooled_run_leaves_the_simulation_to_the_workers(tmp_path):
    """With --jobs 2 this process neither builds the registered controller nor loads the compiled kernels."""
    import subprocess

    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    code = ("import sys, scoring; scoring.evaluate('mcpilco', 'pendubot', stage=sys.argv[1], jobs=2, progress=False, "
            "out=sys.argv[2]); print(sorted(m for m in ('numba', 'torch') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code, stage, str(tmp_path / "out")], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "out" / "swingup.gif").is_file() and (tmp_path / "out" / "score_plot.png").is_file()


PROBE = '''
import sys

from controllers.registry import make_controller


def make(robot):
    """mcpilco, built in the worker; fails to load if the worker holds a library a numpy deployment does not need."""
    ctrl = make_controller("mcpilco", robot)
    heavy = [m for m in ("torch", "matplotlib", "pandas") if m in sys.modules]
    if heavy:
        raise RuntimeError("the worker imported " + ", ".join(heavy))
    return ctrl
'''


def test_workers_import_no_torch_matplotlib_or_pandas_for_a_numpy_deployment(tmp_path):
    """The fork server preloads the simulation modules only; a worker that builds mcpilco (numpy policy) imports
    none of the heavy libraries (the harness process does: plots)."""
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    ev = scoring.evaluate(f"{probe}:make", "pendubot", stage=stage, jobs=2, criteria="robustness", progress=False)
    assert ev.simulated == len(ev.rows) and not any(r["failure"] for r in ev.rows)


def _serve(monkeypatch, tmp_path, runs_flag, tasks, contents=False):
    """Run a pool worker's main loop (scoring.pool._worker_main) in this process over a pipe with ``tasks``
    queued, and record when it builds its run list: (after how many of its messages, how many tasks it had read).
    ``contents``: the setup carries the stage file's contents (as Benchmark._setup sends them) and the file is
    moved away before the worker starts."""
    import multiprocessing
    import signal

    from scoring import jobs, pool
    from simulator.stage import load_stage

    stage = str(small_stage_file(tmp_path, reps=1, profiles=1, t_final=0.05))
    params = load_stage(stage).robot_parameters("pendubot")
    here, there = multiprocessing.Pipe()
    sent: list[tuple] = []
    builds: list[tuple[int, int]] = []
    real = jobs.build_jobs

    def recording(*args, **kwargs):
        while here.poll():
            sent.append(here.recv())
        builds.append((len(sent), read[0]))
        return real(*args, **kwargs)

    read = [0]
    real_recv = there.recv

    def counting_recv():
        read[0] += 1
        return real_recv()

    monkeypatch.setattr(jobs, "build_jobs", recording)  # the worker imports it from there when it starts
    monkeypatch.setattr(there, "recv", counting_recv, raising=False)
    for task in tasks:
        here.send(task)
    here.send(("stop",))
    setup = {"spec": "mcpilco", "robot": "pendubot", "params": params.to_dict(), "stage": stage, "seed": 0,
             "overrides": {}, "runs": runs_flag}
    if contents:
        setup |= {"stage_raw": load_stage(stage).raw, "stage_sha256": load_stage(stage).sha256}
        Path(stage).rename(tmp_path / "moved.yml")
    old = signal.getsignal(signal.SIGINT)
    try:
        pool._worker_main(there, setup)
    finally:
        signal.signal(signal.SIGINT, old)
    while here.poll():
        sent.append(here.recv())
    return sent, builds


def test_a_worker_builds_its_run_list_once_ready_before_its_first_chunk(monkeypatch, tmp_path):
    """setup["runs"]: the worker reports ready, then builds the run list before it reads a task (the harness sets
    up its chunks meanwhile); the chunk's rows are those of the in-process simulation."""
    from controllers.registry import load_controller_spec
    from scoring.runner import build_jobs, simulate_chunk
    from simulator.stage import load_stage

    sent, builds = _serve(monkeypatch, tmp_path, True, [("task", 7, "chunk", [0, 4])])
    assert [m[0] for m in sent] == ["ready", "done"]  # 25 steps: no progress message
    assert builds == [(1, 0)]  # after "ready", before reading the task: once
    stage = load_stage(str(tmp_path / "small_stage.yml"))
    params = stage.robot_parameters("pendubot")
    jobs = build_jobs(stage, params, [0])
    ctrl = load_controller_spec("mcpilco", "pendubot", params=params, stage=stage.name)
    assert sent[-1][:2] == ("done", 7)
    assert sent[-1][2] == simulate_chunk(ctrl, [jobs[0], jobs[4]], stage)


def test_a_pool_worker_runs_the_stage_contents_the_harness_validated_without_reading_the_file(monkeypatch, tmp_path):
    """A user's stage file: the setup carries its contents (pool workers do not parse it again); the worker needs
    no file and its chunk's rows equal those of a worker that read the file. A packaged stage goes by name."""
    from scoring.runner import Benchmark
    from simulator.stage import load_stage

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    read, _ = _serve(monkeypatch, tmp_path / "a", True, [("task", 7, "chunk", [0, 4])])
    sent, builds = _serve(monkeypatch, tmp_path / "b", True, [("task", 7, "chunk", [0, 4])], contents=True)
    assert [m[0] for m in sent] == ["ready", "done"] and builds == [(1, 0)]
    assert not (tmp_path / "b" / "small_stage.yml").exists()
    assert sent[-1] == read[-1]
    stage = load_stage(str(small_stage_file(tmp_path)))
    params = stage.robot_parameters("pendubot")
    with Benchmark("mcpilco", "pendubot", params, stage, 0, 2) as bench:
        setup = bench._setup()
    assert setup["stage"] == stage.source and setup["stage_raw"] == stage.raw
    assert setup["stage_sha256"] == stage.sha256
    with Benchmark("mcpilco", "pendubot", params, load_stage("v2"), 0, 2) as bench:
        assert bench._setup()["stage"] == "v2" and "stage_raw" not in bench._setup()


def test_a_worker_for_the_nominal_run_only_builds_no_run_list(monkeypatch, tmp_path):
    sent, builds = _serve(monkeypatch, tmp_path, False, [("task", "nominal", "nominal", None)])
    assert [m[0] for m in sent] == ["ready", "done"] and builds == []
    sent, builds = _serve(monkeypatch, tmp_path, False, [("task", 1, "chunk", [0])])
    assert builds == [(1, 1)]  # without the flag: on its first chunk, as before


def test_the_setup_says_whether_chunks_will_come():
    from scoring.runner import Benchmark
    from simulator.stage import load_stage

    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    with Benchmark("mcpilco", "pendubot", params, stage, 0, 2) as bench:
        assert bench._setup()["runs"] is True
    with Benchmark("mcpilco", "pendubot", params, stage, 0, 2, robustness=False) as bench:
        assert bench._setup()["runs"] is False


def test_the_fork_servers_warm_up_runs_have_every_kind_of_the_benchmarks_runs():
    """scoring.warm simulates a sample of runs so that the workers find every compiled kernel loaded: the sample
    (a few dozen runs) has every criterion and every disturbance and friction case the 722 runs have."""
    from scoring.robustness import run_definitions
    from scoring.warm import sample_runs
    from simulator.stage import load_stage

    stage = load_stage("v2")

    def kinds(runs):
        out = set()
        for r in runs:
            d = r.disturbances
            out |= {("criterion", r.criterion), ("friction", bool(r.params.cf1 or r.params.cf2))}
            out |= {(name, getattr(d, name) is not None) for name in
                    ("measurement_noise", "torque_noise", "responsiveness", "delay", "pulses")}
            if d.delay is not None:
                out.add(("delay steps > 0", d.delay.steps(stage.dt) > 0))
                out.add(("delay mode", d.delay.mode))
            if d.measurement_noise is not None:
                out.add(("noise mode", d.measurement_noise.mode))
        return out

    sample = sample_runs(stage)
    full = run_definitions(stage, stage.robot_parameters("pendubot"), 0)
    assert len(sample) < 50 < len(full)
    assert kinds(sample) == kinds(full)
