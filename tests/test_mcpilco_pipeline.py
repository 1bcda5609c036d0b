"""The training pipeline (controllers/mcpilco/learning/pipeline.py): the plan's checks, the schedule (dependencies, steps at
once), reuse of finished steps, a failing step, and the choice by validation. The steps are real subprocesses of
``tests/fake_train.py`` (a stand-in that writes what a training run writes), so the tests take seconds; the real
plan's files are checked to exist and load. The measured pipeline runs: docs/notebook/mcpilco/deployments.md."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from controllers.mcpilco.learning import pipeline
from controllers.mcpilco.learning.pipeline import PipelineError, load_plan

ROOT = Path(__file__).resolve().parents[1]
ACRO = ROOT / "trained_policies" / "acrobot"


def write_plan(tmp_path: Path, steps: dict, deploy: dict | None = None, robot: str = "acrobot") -> Path:
    for s in steps.values():
        s.setdefault("module", "tests.fake_train")
    plan = {robot: {"steps": steps, "deploy": deploy or {"policy": {"step": next(iter(steps)), "file": "policy.npz"}}}}
    path = tmp_path / "plan.yml"
    path.write_text(yaml.safe_dump(plan))
    return path


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "controllers.mcpilco.learning.pipeline", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.parametrize("robot", ["acrobot", "pendubot"])
def test_the_shipped_plan_loads_and_names_files_that_exist(robot):
    from controllers.mcpilco.learning.head import load_head_config
    from controllers.mcpilco.learning.settings import particles_file

    plan = load_plan(robot)
    assert pipeline.order(plan["steps"])[0] == "report"
    for step in plan["steps"].values():
        args = step["args"]
        assert args[:2] == ["--robot", robot] and step["module"] == "controllers.mcpilco.train"
        if "--randomise" in args:
            assert particles_file(args[args.index("--randomise") + 1]).is_file()
        if "--balance-head" in args:
            assert (ROOT / args[args.index("--balance-head") + 1]).is_file()
        if "--balance-head" in args:
            head = load_head_config(ROOT / args[args.index("--balance-head") + 1])
            assert head["init_lqr"] is not None  # trial 0 is the learnt model's LQR head
    assert plan["deploy"]["recovery_policy"] == {"step": "head", "file": "trials/trial_0.npz"}


@pytest.mark.parametrize("steps, deploy, message", [
    ({"a": {"args": [], "after": ["b"]}}, None, "after must list other steps"),
    ({"a": {"args": [], "after": ["b"]}, "b": {"args": [], "after": ["a"]}}, None, "wait for each other"),
    ({"a": {"args": ["--out", "x"]}}, None, "must not set --out"),
    ({"a": {"args": [], "extra": 1}}, None, "must be a mapping with args"),
    ({"a": {"args": []}}, {"rho_factor": {"step": "a", "file": "policy.npz"}}, "not a policy file option"),
    ({"a": {"args": []}}, {"policy": {"step": "z", "file": "policy.npz"}}, "must be {step"),
    ({"a": {"args": []}}, {"policy": {"step": "a", "choose": "best"}}, "must be {step"),
    ({"a": {"args": []}}, {"policy": {"step": "a", "choose": "validation"},
                           "recovery_policy": {"step": "a", "choose": "validation"}}, "at most one"),
])
def test_a_bad_plan_is_one_error(tmp_path, steps, deploy, message):
    path = write_plan(tmp_path, steps, deploy)
    with pytest.raises(PipelineError, match=message.replace("{", r"\{")):
        load_plan("acrobot", path)


@pytest.mark.parametrize("args, message", [
    (["--plan", "missing.yml"], "missing.yml"),
    (["--seed", "-1"], "--seed must be >= 0"),
    (["--jobs", "0"], "--jobs must be >= 1"),
])
def test_bad_options_are_one_line_errors_with_exit_2(tmp_path, args, message):
    proc = run_cli("--robot", "acrobot", "--out", str(tmp_path / "o"), *args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o" / "deployment.json").exists()


def test_a_plan_without_the_robot_is_an_error(tmp_path):
    path = write_plan(tmp_path, {"a": {"args": []}}, robot="pendubot")
    proc = run_cli("--robot", "acrobot", "--plan", str(path), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "no entry for robot 'acrobot'" in proc.stderr


def test_steps_run_after_their_dependencies_two_at_once_and_are_reused(tmp_path):
    out = tmp_path / "o"
    steps = {"a": {"args": ["--sleep", "0.5", "--interaction", "3"]},
             "b": {"after": ["a"], "args": ["--sleep", "1.5", "--need", "{out}/a/policy.npz", "--interaction", "5"]},
             "c": {"after": ["a"], "args": ["--sleep", "1.5", "--need", "{out}/a/policy.npz", "--interaction", "7"]},
             "d": {"after": ["c"], "args": ["--need", "{out}/c/policy.npz", "--interaction", "{seed}"]}}
    plan = write_plan(tmp_path, steps, {"policy": {"step": "b", "file": "policy.npz"},
                                        "recovery_policy": {"step": "d", "file": "policy.npz"}})
    proc = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--seed", "2", "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    rec = json.loads((out / "deployment.json").read_text())
    s = rec["steps"]
    assert rec["fresh"] and rec["seed"] == 2 and rec["jobs"] == 2
    assert s["b"]["start_s"] >= s["a"]["end_s"] and s["c"]["start_s"] >= s["a"]["end_s"]
    assert s["d"]["start_s"] >= s["c"]["end_s"]
    assert s["b"]["start_s"] < s["c"]["end_s"] and s["c"]["start_s"] < s["b"]["end_s"]  # b and c at once
    assert rec["interaction_s"] == 3 + 5 + 7 + 2  # each step's own, {seed} filled in
    assert s["b"]["command"] == f"python -m tests.fake_train --sleep 1.5 --need {out}/a/policy.npz --interaction 5 " \
        f"--out {out}/b"
    assert rec["deploy"] == {"policy": str(out / "b" / "policy.npz"), "recovery_policy": str(out / "d" / "policy.npz")}
    assert rec["scoring_command"].startswith("python -m scoring.run --controller mcpilco --robot acrobot --set policy=")
    assert rec["wall_time_s"] >= 0.5 + 1.5
    # with one job the steps run one after the other
    out1 = tmp_path / "one"
    assert run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out1), "--jobs", "1").returncode == 0
    s1 = json.loads((out1 / "deployment.json").read_text())["steps"]
    spans = sorted((v["start_s"], v["end_s"]) for v in s1.values())
    assert all(later[0] >= earlier[1] for earlier, later in itertools.pairwise(spans))
    # a rerun reuses every finished step (its policy json records the step's command) and runs none
    before = {n: (out / n / "policy.json").stat().st_mtime_ns for n in steps}
    proc = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--seed", "2")
    assert proc.returncode == 0 and sorted(ln.split(":")[0] for ln in proc.stdout.splitlines()
                                           if ": reused " in ln) == sorted(steps)
    rec2 = json.loads((out / "deployment.json").read_text())
    assert not rec2["fresh"] and all(v["reused"] for v in rec2["steps"].values())
    assert before == {n: (out / n / "policy.json").stat().st_mtime_ns for n in steps}
    def reused(proc):
        assert proc.returncode == 0, proc.stderr
        return sorted(line.split(":")[0] for line in proc.stdout.splitlines() if ": reused " in line)

    # another seed is another command for d only
    assert reused(run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--seed", "3")) == ["a", "b", "c"]
    # a step run again runs every step after it again, although their commands are the same
    steps["c"]["args"] = ["--sleep", "0.1", "--need", "{out}/a/policy.npz", "--interaction", "7"]
    plan = write_plan(tmp_path, steps, {"policy": {"step": "b", "file": "policy.npz"}})
    assert reused(run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--seed", "3")) == ["a", "b"]


def test_a_failing_step_stops_the_pipeline_after_the_running_ones_and_a_rerun_keeps_them(tmp_path):
    out = tmp_path / "o"
    steps = {"a": {"args": []},
             "b": {"after": ["a"], "args": ["--sleep", "0.2", "--fail", "3"]},
             "c": {"after": ["a"], "args": ["--sleep", "1.5"]},
             "d": {"after": ["b"], "args": []}}
    plan = write_plan(tmp_path, steps)
    proc = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out))
    assert proc.returncode == 1
    assert proc.stderr.strip() == f"error: step 'b' failed (exit 3); its log: {out / 'b' / 'console.log'}"
    assert "failing as asked" in (out / "b" / "console.log").read_text()
    assert (out / "c" / "policy.json").is_file()  # the step running beside it finished and is kept
    assert not (out / "d").exists() and not (out / "deployment.json").exists()
    # fixed plan: a and c are reused, b and d run
    steps["b"]["args"] = []
    plan = write_plan(tmp_path, steps)
    proc = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rec = json.loads((out / "deployment.json").read_text())
    assert [n for n, v in rec["steps"].items() if v["reused"]] == ["a", "c"]


def test_a_step_that_writes_no_file_for_its_option_is_an_error(tmp_path):
    plan = write_plan(tmp_path, {"a": {"args": []}}, {"recovery_policy": {"step": "a", "file": "trials/trial_0.npz"}})
    proc = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(tmp_path / "o"))
    assert proc.returncode == 1 and "wrote no" in proc.stderr and "trial_0.npz" in proc.stderr


def test_the_choice_by_validation_takes_the_best_trial(tmp_path, monkeypatch, capsys):
    """Two real acrobot policies as the trials of a step (the shipped report and mcpilco policies), the shipped
    recovery policy as a fixed option; a small validation (n 4, n-perf 2) so that it runs in seconds."""
    cands = [ACRO / "mcpilco_report" / "policy.npz", ACRO / "mcpilco" / "policy.npz"]
    recovery = ACRO / "mcpilco" / "recovery_policy.npz"
    steps = {"main": {"args": [a for c in cands for a in ("--copy", str(c))]},
             "rec": {"args": ["--copy", str(recovery)]}}
    plan = write_plan(tmp_path, steps, {"recovery_policy": {"step": "rec", "file": "policy.npz"},
                                        "policy": {"step": "main", "choose": "validation"}})
    monkeypatch.setattr(pipeline, "CHOICE_VALIDATION", {"seed": 0, "n": 4, "n_perf": 2, "perf_spread": 0.01})
    out = tmp_path / "o"
    assert pipeline.main(["--robot", "acrobot", "--plan", str(plan), "--out", str(out)]) == 0
    rec = json.loads((out / "deployment.json").read_text())
    table = rec["choice"]["table"]
    assert [r["policy"] for r in table] == [str(out / "main" / "trials" / f"trial_{k}.npz") for k in (1, 2)]
    best = max(table, key=lambda r: r["avg"])
    assert rec["deploy"]["policy"] == rec["choice"]["chosen"] == best["policy"]
    assert rec["deploy"]["recovery_policy"] == str(out / "rec" / "policy.npz")
    assert all(r["avg"] == pytest.approx((r["perf"] + r["rob"]) / 2) for r in table)
    # the rows are the validation of each file under deploy.yml's deployment with the recovery policy replaced
    from controllers.mcpilco.deployment import deploy
    from controllers.mcpilco.learning.validate import evaluate, validation_runs
    from controllers.registry import controller_config
    from simulator.stage import load_stage

    stage = load_stage("v2")
    params = stage.robot_parameters("acrobot")
    cfg = {**controller_config("mcpilco", "acrobot"), "recovery_policy": str(recovery), "policy": str(cands[1])}
    res = evaluate(lambda: deploy.build("acrobot", params, cfg), validation_runs(stage, params, 4, 2, 0, 0.01), stage)
    assert table[1]["avg"] == res["avg"] and table[1]["perf"] == res["perf"]


def test_running_steps_report_their_last_log_line(tmp_path):
    """Every ``status_every`` s the pipeline prints the last line of each running step's train.log."""
    plan = load_plan("acrobot", write_plan(tmp_path, {"a": {"args": ["--sleep", "1.2"]}}))
    (tmp_path / "o" / "a").mkdir(parents=True)
    (tmp_path / "o" / "a" / "train.log").write_text("07:00:00 trial 2 step 150 J 71.9\n")
    lines: list[str] = []
    pipeline.run_steps(plan, 0, tmp_path / "o", 1, log=lines.append, status_every=0.3)
    status = [ln for ln in lines if "running:" in ln]
    assert status and all(ln.endswith("running: a (trial 2 step 150 J 71.9)") for ln in status)


def test_ctrl_c_stops_the_running_steps_and_keeps_the_finished_ones(tmp_path):
    import signal
    import time

    out = tmp_path / "o"
    plan = write_plan(tmp_path, {"a": {"args": []}, "b": {"after": ["a"], "args": ["--sleep", "60"]}})
    proc = subprocess.Popen([sys.executable, "-m", "controllers.mcpilco.learning.pipeline", "--robot", "acrobot", "--plan",
                             str(plan), "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    while not (out / "b" / "console.log").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().startswith("interrupted:") and "Traceback" not in err
    assert (out / "a" / "policy.json").is_file() and not (out / "b" / "policy.json").exists()
    assert not (out / "deployment.json").exists()
    # the rerun reuses a (and b would run: here it is made quick)
    plan = write_plan(tmp_path, {"a": {"args": []}, "b": {"after": ["a"], "args": []}})
    rerun = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out))
    assert rerun.returncode == 0 and "a: reused" in rerun.stdout


def test_dry_run_prints_the_plan_and_runs_nothing(tmp_path):
    out = tmp_path / "o"
    proc = run_cli("--robot", "acrobot", "--out", str(out), "--seed", "3", "--dry-run")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == ("report (after nothing): python -m controllers.mcpilco.train --robot acrobot --variant report "
                        f"--seed 3 --out {out}/report")
    assert lines[3].startswith("head (after global): ") and f"--init {out}/global/policy.npz" in lines[3]
    assert lines[4:] == ["deploy recovery_policy: head: trials/trial_0.npz",
                         "deploy policy: robust: the trial with the highest validation avg"]
    assert not out.exists()  # nothing written, not even the folder
    # a finished step is marked, and the steps after an unfinished one are not
    steps = {"a": {"args": []}, "b": {"after": ["a"], "args": []}}
    plan = write_plan(tmp_path, steps)
    assert run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out)).returncode == 0
    (out / "a" / "policy.json").unlink()
    lines = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--dry-run").stdout.splitlines()
    assert "would be reused" not in lines[0] and "would be reused" not in lines[1]


def test_a_second_pipeline_on_the_same_out_is_refused(tmp_path):
    """While a pipeline runs, another on its --out is a one-line error (exit 2) naming the first's pid, and the
    first is not disturbed; once it has finished, the folder is free again. --dry-run does not take the lock."""
    import time

    out = tmp_path / "o"
    plan = write_plan(tmp_path, {"a": {"args": ["--sleep", "60"]}})
    first = subprocess.Popen([sys.executable, "-m", "controllers.mcpilco.learning.pipeline", "--robot", "acrobot", "--plan",
                              str(plan), "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "a" / "console.log").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        second = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out))
        assert second.returncode == 2 and second.stderr.count("\n") == 1, second.stderr
        assert f"another controllers.mcpilco.learning.pipeline (pid {first.pid}) is writing there" in second.stderr
        dry = run_cli("--robot", "acrobot", "--plan", str(plan), "--out", str(out), "--dry-run")
        assert dry.returncode == 0 and dry.stdout.startswith("a (after nothing)")
        assert first.poll() is None  # still running
    finally:
        first.kill()
        first.communicate(timeout=60)
    quick = write_plan(tmp_path, {"a": {"args": []}})
    assert run_cli("--robot", "acrobot", "--plan", str(quick), "--out", str(out)).returncode == 0
