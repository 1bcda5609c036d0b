"""``scoring.run --stage v3|hw`` through the real CLI: scores.json and outputs, file-spec controllers in a child
process (one that ends its process gives a one-line error and no scores), flags that do not apply."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"


def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "scoring.run", *args, "--quiet"], cwd=cwd, capture_output=True,
                          text=True, timeout=600, check=False)


def test_v3_registered_controller_writes_its_scores_and_plots(tmp_path):
    proc = cli("--controller", "tvlqr", "--robot", "pendubot", "--stage", "v3", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert scores["stage"] == "v3" and scores["kind"] == "v3" and len(scores["stage_sha256"]) == 64
    v3 = scores["v3"]
    assert v3["repetitions"] == 10 and 0.0 <= v3["score_min"] <= v3["score_mean"] <= v3["score_max"] <= 1.0
    rows = (tmp_path / "v3_runs.csv").read_text().splitlines()
    assert len(rows) == 11
    for name in ("trajectory.csv", "v3_timeseries.png", "v3_uptime.png", "swingup.gif"):
        assert (tmp_path / name).is_file(), name
    # the same seed gives the same scores, through the API too
    from scoring.v3 import evaluate_v3

    again = evaluate_v3("tvlqr", "pendubot", "v3", seeds=(0,))
    assert again["score_mean"] == v3["score_mean"]


def test_hw_file_spec_controller_runs_in_a_child_process(tmp_path):
    spec = f"{FIXTURES / 'zero_batch.py'}:CONTROLLER"
    proc = cli("--controller", spec, "--robot", "acrobot", "--stage", "hw", "--out", str(tmp_path), "--no-plots")
    assert proc.returncode == 0, proc.stderr
    hw = json.loads((tmp_path / "scores.json").read_text())["hw"]
    assert hw == {"successes": 0, "n_experiments": 10, "best": 0.0, "mean": 0.0}


def test_a_controller_that_kills_its_process_fails_its_runs_only(tmp_path):
    """Behind the trust boundary the controller's process ends, the harness does not: every experiment (each
    disturbed by pulses) fails, and the scores are written."""
    (tmp_path / "scores.json").write_text("{}")  # an earlier run's scores must not survive
    spec = f"{FIXTURES / 'exit_in_control.py'}:KILLER"
    proc = cli("--controller", spec, "--robot", "pendubot", "--stage", "hw", "--out", str(tmp_path), "--no-plots")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert scores["hw"]["successes"] == 0 and scores["hw"]["n_experiments"] == 10


def test_flags_that_do_not_apply_to_v3_are_one_line_errors(tmp_path):
    proc = cli("--controller", "lqr", "--robot", "pendubot", "--stage", "v3", "--criteria", "robustness",
               "--out", str(tmp_path))
    assert proc.returncode == 2 and "--criteria does not apply to stage v3" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_set_options_on_v3_and_hw_are_validated_and_recorded(tmp_path):
    """--set on a v3 / hw stage: a bad key or value is one line and exit 2 (it once crashed with an internal error),
    a valid one changes the controller and is recorded in scores.json as on stage v2."""
    for args, message in ((("--set", "foo=1"), "unknown option of 'lqr'"),
                          (("--set", "cost_to_go_cut=abc"), "--set cost_to_go_cut: expected float")):
        for stage in ("v3", "hw"):
            proc = cli("--controller", "lqr", "--robot", "acrobot", "--stage", stage, *args, "--no-plots",
                       "--out", str(tmp_path / f"bad_{stage}"))
            assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
            assert len(proc.stderr.strip().splitlines()) == 1
            assert not (tmp_path / f"bad_{stage}" / "scores.json").exists()
    base = cli("--controller", "lqr", "--robot", "acrobot", "--stage", "hw", "--no-plots", "--out", str(tmp_path / "a"))
    changed = cli("--controller", "lqr", "--robot", "acrobot", "--stage", "hw", "--no-plots", "--set", "failure_value=0.5",
                  "--out", str(tmp_path / "b"))
    assert base.returncode == 0 and changed.returncode == 0, changed.stderr
    a, b = (json.loads((tmp_path / d / "scores.json").read_text()) for d in ("a", "b"))
    assert "set" not in a and b["set"] == {"failure_value": 0.5}
    rows_a = (tmp_path / "a" / "hw_experiments.csv").read_text()
    rows_b = (tmp_path / "b" / "hw_experiments.csv").read_text()
    assert rows_a != rows_b  # the option reached the controller
