"""MC-PILCO retraining on the hardware-like plant (the hw recipe, ``train --stage hw``)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.mcpilco import train
from controllers.mcpilco.learning import records
from controllers.mcpilco.learning.data import sensing
from controllers.mcpilco.policy.files import load_policy
from controllers.registry import controller_config
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage

ROOT = Path(__file__).resolve().parents[1]
HW = load_stage("hw")


def tiny_settings(tmp_path: Path) -> Path:
    """1 trial of 0.5 s after a 0.5 s run of the initial policy, 3 optimisation steps, 8 particles, no stabiliser."""
    path = tmp_path / "tiny.yml"
    path.write_text(f"""common:
  init_seconds: 0.5
  trial_seconds: 0.5
  n_trials: 1
  steps: [3]
  randomise: {ROOT / 'controllers' / 'mcpilco' / 'learning' / 'particles' / 'robust.yml'}
  stabiliser: null
  model: {{n_inducing: 10, hyper_max_points: 50, hyper_steps: 5}}
  opt: {{n_particles: 8, horizon: 6, compile: false}}
""")
    return path


def deployed(robot: str) -> Path:
    return (ROOT / controller_config("mcpilco", robot)["policy"]).resolve()


def test_stage_hw_from_the_robot_folder_trains_and_records(tmp_path):
    out = tmp_path / "out"
    train.main(["--robot", "pendubot", "--stage", "hw", "--init", "trained_policies/pendubot", "--out", str(out),
                "--settings", str(tiny_settings(tmp_path)), "--no-compile"])
    arrays, meta = load_policy(out / "policy.npz")
    trial, _ = load_policy(out / "trials" / "trial_1.npz")
    assert all(np.array_equal(arrays[k], trial[k]) for k in arrays)
    init = deployed("pendubot")  # the registry's mcpilco policy of the robot (deploy.yml)
    assert meta["init_policy"]["path"] == str(init.relative_to(ROOT))
    assert meta["init_policy"]["sha256"] == records.sha256(init)
    run_folder = init.parent.parent if init.parent.name == "trials" else init.parent  # a trial file or a policy.npz
    robust = json.loads((run_folder / "policy.json").read_text())
    assert meta["init_policy"]["commit"] == robust["commit"]  # the trial file's own training run
    assert meta["variant"] == "hw" and meta["stage"] == "hw" and meta["seed"] == 0
    assert meta["own_interaction_s"] == 1.0  # 0.5 s initial run + 1 trial of 0.5 s (the robot's clock)
    assert meta["interaction_s"] == 1.0 + robust["interaction_s"]
    assert meta["commit"] and meta["training_command"].startswith("python -m controllers.mcpilco.train --robot pendubot")
    assert meta["chosen_trial"] in (0, 1) and "validation" not in meta  # chosen in the learnt model
    assert [h["trial"] for h in meta["history"]][-1] == 1
    with np.load(out / "transitions.npz") as z:
        assert z["X"].shape == (50, 4) and z["U"].shape == (50,) and z["Xn"].shape == (50, 4)
    assert "use_lqr: false" in (out / "deployment.yml").read_text()  # no stabiliser: the policy alone


def test_shipped_transitions_beside_the_initial_policy_are_used(tmp_path):
    variant = tmp_path / "variant"
    variant.mkdir()
    shutil.copy(deployed("acrobot"), variant / "policy.npz")
    g = np.random.default_rng(3)
    np.savez(variant / "transitions.npz", X=g.normal(size=(30, 4)) * 0.1, U=g.normal(size=30) * 0.1,
             Xn=g.normal(size=(30, 4)) * 0.1)
    out = tmp_path / "out"
    train.main(["--robot", "acrobot", "--stage", "hw", "--init", str(variant), "--out", str(out),
                "--settings", str(tiny_settings(tmp_path)), "--no-compile", "--u-max", "3"])
    meta = json.loads((out / "policy.json").read_text())
    assert meta["init_policy"]["shipped_transitions"] == 30
    assert meta["u_max"] == 3.0 and meta["config"]["u_max"] == 3.0
    assert meta["history"][-1]["model"]["n"] == 30 + 25  # trial 1's model: shipped + the initial policy's run
    with np.load(out / "transitions.npz") as z:
        assert z["U"].shape == (30 + 50,)


def _bad(tmp_path: Path, kind: str) -> str:
    if kind == "missing":
        return str(tmp_path / "nowhere")
    if kind == "empty_folder":
        (tmp_path / "empty").mkdir()
        return str(tmp_path / "empty")
    if kind == "other_robot":
        return "trained_policies/acrobot"
    if kind == "not_npz":
        (tmp_path / "policy.txt").write_text("x")
        return str(tmp_path / "policy.txt")
    if kind == "corrupt_npz":
        (tmp_path / "policy.npz").write_bytes(b"PK\x03\x04 not a zip")
        return str(tmp_path / "policy.npz")
    if kind == "wrong_robot_json":
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco_report" / "policy.npz", tmp_path / "p.npz")
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco_report" / "policy.json", tmp_path / "p.json")
        return str(tmp_path / "p.npz")
    if kind == "other_robots_trial":  # its robot is in the json of the run it belongs to
        trials = tmp_path / "run" / "trials"
        trials.mkdir(parents=True)
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco" / "recovery_policy.npz", trials / "trial_0.npz")
        (trials / "trial_0.json").write_text(json.dumps({"u_max": 1.5, "trial": 0}))
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco" / "policy.json", tmp_path / "run" / "policy.json")
        return str(trials / "trial_0.npz")
    if kind == "corrupt_transitions":
        shutil.copy(deployed("pendubot"), tmp_path / "policy.npz")
        (tmp_path / "transitions.npz").write_bytes(b"garbage")
        return str(tmp_path)
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["missing", "empty_folder", "other_robot", "not_npz", "corrupt_npz",
                                  "wrong_robot_json", "other_robots_trial", "corrupt_transitions"])
def test_a_bad_init_is_a_one_line_error_with_exit_2(tmp_path, capsys, kind):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        train.main(["--robot", "pendubot", "--stage", "hw", "--init", _bad(tmp_path, kind), "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --init") and "\n" not in err, err
    assert not out.exists()  # nothing started


def test_bad_input_through_the_command_line(tmp_path, capsys, monkeypatch):
    """The real command: a missing --init exits 2 with one line; a --u-max over the stage's limit too, through the
    command's main in this process (from the same folder; a real command is a torch start-up of a few seconds)."""
    for i, extra in enumerate((["--init", str(tmp_path / "nowhere")],
                               ["--init", "trained_policies/pendubot", "--u-max", "7"])):
        argv = ["--robot", "pendubot", "--stage", "hw", *extra, "--out", str(tmp_path / "out")]
        if i == 0:
            proc = subprocess.run([sys.executable, "-m", "controllers.mcpilco.train", *argv], cwd=ROOT,
                                  capture_output=True, check=False, text=True, timeout=120)
            code, err = proc.returncode, proc.stderr
        else:
            monkeypatch.chdir(ROOT)
            capsys.readouterr()
            with pytest.raises(SystemExit) as exc:
                train.main(argv)
            code, err = exc.value.code, capsys.readouterr().err
        assert code == 2, err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_init_forms_resolve_to_the_expected_policy():
    assert records.resolve_init("pendubot", "trained_policies/pendubot").path == deployed("pendubot")
    assert records.resolve_init("acrobot", str(ROOT / "trained_policies" / "acrobot")).path == deployed("acrobot")
    report = records.resolve_init("pendubot", "trained_policies/pendubot/mcpilco_report")
    assert report.path == ROOT / "trained_policies" / "pendubot" / "mcpilco_report" / "policy.npz"
    npz = records.resolve_init("pendubot", "docs/notebook/mcpilco/records/pendubot/robust/trials/trial_2.npz")
    assert npz.path.name == "trial_2.npz" and npz.meta["variant"] == "robust" and npz.transitions is None


# ------------------------------------------------------------------ the shipped deployment (mcpilco_hw)
@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_mcpilco_hw_is_the_commands_output_within_the_budget(robot):
    """The registered mcpilco_hw is one run of ``train --stage hw --seed 0`` (issue 29): its record (the run's
    deployment.json) counts at most 60 s of robot time, by the robot's clock, and the registered options are the
    options that run wrote into its deployment.yml (the policy file the shipped copy of its policy)."""
    from controllers.mcpilco.deployment.deploy import deployment_file_options, options

    entry = json.loads((ROOT / "trained_policies" / "manifest.json").read_text())["files"][
        f"{robot}/mcpilco_hw/policy.npz"]
    run = ROOT / Path(entry["record"]).parent
    record = json.loads((run / "deployment.json").read_text())
    assert record["command"].startswith(f"python -m controllers.mcpilco.train --robot {robot} --stage hw")
    assert record["seed"] == entry["seed"] == 0 and record["robot_time_s"] == entry["robot_clock_s"] <= 60.0
    assert record["robot"]["robot_time_s"] == record["robot_time_s"] and record["wall_time_s"] <= 30 * 60
    registered = options(controller_config("mcpilco_hw", robot))
    written = deployment_file_options(str(run), robot)
    assert dataclasses.replace(registered, policy=None) == dataclasses.replace(written, policy=None)
    assert hashlib.sha256(Path(written.policy).read_bytes()).hexdigest() == entry["sha256"]
    assert written.stabiliser_K is not None and written.use_lqr  # the stabiliser learnt with the robot


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_learning_the_robot_raises_the_hw_score_over_the_v2_policy(robot):
    from scoring.hw import evaluate_hw

    v2 = evaluate_hw("mcpilco", robot, seed=0)
    hw = evaluate_hw("mcpilco_hw", robot, seed=0)
    assert hw["mean"] > v2["mean"], (hw["mean"], v2["mean"])


@pytest.mark.parametrize("robot, design_min", [("pendubot", 9), ("acrobot", 7)])  # measured 10/10, 8/10
def test_the_design_lqr_does_not_hold_the_hw_robot_up(robot, design_min):
    """Why the policy alone is a candidate: the project's LQR (built on the frictionless design model, as every
    controller on this stage) holds the design model from 10 starts near the top, but not the hw robot, whose
    passive-joint Coulomb friction it does not know (3 s, the stage's noise and delay)."""
    from controllers.registry import make_controller

    ctrl = make_controller("lqr", robot, params=HW.controller_parameters(robot))
    g = np.random.default_rng(0)
    starts = [np.array([np.pi, 0, 0, 0]) + g.normal(0, [0.05, 0.05, 0.2, 0.2]) for _ in range(10)]

    def upright(params) -> int:
        ok = 0
        for x0 in starts:
            res = simulate_batch(ctrl, params, [sensing(HW)], [np.random.default_rng(1)],
                                 config=SimConfig(t_final=3.0, x0=tuple(x0)))
            xf = res.X[0][-1]
            ok += abs(np.mod(xf[0], 2 * np.pi) - np.pi) < 0.1 and abs(xf[1]) < 0.1 and abs(xf[2]) < 1.0
        return ok

    assert upright(HW.controller_parameters(robot)) >= design_min
    assert upright(HW.robot_parameters(robot)) == 0
