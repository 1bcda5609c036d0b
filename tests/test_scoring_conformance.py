"""End-to-end conformance of the harness with the reference (conformance data read in place)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from simulator.trajectory import read_trajectory_csv

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def run_cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "scoring.run", *args], capture_output=True, text=True, cwd=cwd,
                          check=False)


def test_published_mcpilco_policy_reproduces_published_run(conformance, tmp_path):
    proc = run_cli("--controller", f"{FIXTURES / 'reference_mcpilco.py'}:CONTROLLER", "--robot", "pendubot",
                   "--criteria", "performance", "--out", str(tmp_path), "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    ours = read_trajectory_csv(tmp_path / "trajectory.csv")
    ref = read_trajectory_csv(conformance / "published_trajectories" / "pendubot" / "mcpilco" / "sim_swingup.csv")
    np.testing.assert_array_equal(ours.T, ref.T)
    assert np.abs(ours.X - ref.X).max() <= 1e-6
    assert np.abs(ours.U - ref.U).max() <= 1e-6
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert round(scores["performance"]["realai_score"], 4) == 0.4798
    assert scores["robustness"] is None


@pytest.mark.parametrize("name", ["mcpilco", "ilqr_tvlqr_lqr", "ar_eapo"])
def test_trajectory_mode_prints_published_scores(conformance, name):
    folder = conformance / "published_trajectories" / "pendubot" / name
    proc = run_cli("--trajectory", str(folder / "sim_swingup.csv"), "--robot", "pendubot")
    assert proc.returncode == 0, proc.stderr
    perf = json.loads(proc.stdout)
    published = np.loadtxt(folder / "scores.csv", delimiter=",", skiprows=1)
    assert perf["realai_score"] == pytest.approx(published[-1], rel=1e-9)
    assert perf["energy"] == pytest.approx(published[2], rel=1e-9)


@pytest.mark.parametrize(
    "args,message",
    [
        (["--controller", "nonesuch", "--robot", "pendubot"], "unknown controller 'nonesuch'"),
        (["--controller", "lqr", "--robot", "cartpole"], "unknown robot 'cartpole'"),
        (["--controller", "lqr", "--robot", "pendubot", "--stage", "v7"], "unknown stage 'v7'"),
        (["--controller", "missing.py:X", "--robot", "pendubot"], "does not exist"),
        (["--trajectory", "missing.csv", "--robot", "pendubot"], "cannot read trajectory"),
        (["--robot", "pendubot"], "exactly one of"),
        (["--controller", "lqr", "--robot", "pendubot", "--jobs", "x"], "invalid int value"),
    ],
)
def test_bad_input_one_line_exit_2(args, message, tmp_path):
    proc = run_cli(*args, "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_reference_riccati_deterministic_subscores(conformance):
    """Published deterministic robustness sub-scores of the Riccati baseline: 11/210, 18/21, 3/21 exactly."""
    sys.path.insert(0, str(FIXTURES))
    try:
        from reference_riccati import make
    finally:
        sys.path.remove(str(FIXTURES))
    from scoring.robustness import run_definitions, sub_scores
    from scoring.runner import simulate_chunk
    from simulator.stage import load_stage

    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    runs = [r for r in run_definitions(stage, params, 0) if r.criterion in ("model", "u_responsiveness", "delay")]
    scores = sub_scores(simulate_chunk(make(), runs, stage, 0), stage)
    assert round(scores["model"], 6) == 0.052381
    assert round(scores["u_responsiveness"], 6) == 0.857143
    assert round(scores["delay"], 6) == 0.142857
