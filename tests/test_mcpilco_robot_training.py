"""MC-PILCO learns a robot through simulator.robot.Robot (issue 29): the robot's clock is the record's robot time,
the budget stops the run, the learner never builds the true plant, a user's stage file end to end (train, then
score the deployment it wrote), the stabiliser learnt on the model, and bad input (one line, exit 2)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import torch

from controllers.mcpilco import train
from controllers.mcpilco.learning import stabiliser
from controllers.mcpilco.learning.data import RobotTrials, passive_effect
from controllers.mcpilco.learning.settings import recipe
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from simulator import plant
from simulator.robot import Robot, sealed_plant
from simulator.stage import Stage, load_stage

ROOT = Path(__file__).resolve().parents[1]
VAL01 = ROOT / "benchmarks" / "plants" / "validation" / "val01.yml"


def tiny(tmp_path: Path) -> Path:
    """0.5 s of random torques, 0.5 s of the initial policy, 2 trials of 1 s, 3 optimisation steps, 8 particles,
    a stabiliser checked from 4 states over 0.5 s."""
    path = tmp_path / "tiny.yml"
    path.write_text("""common:
  explore_seconds: 0.5
  init_seconds: 0.5
  trial_seconds: 1.0
  n_trials: 2
  steps: [3]
  check_particles: 8
  model: {n_inducing: 10, hyper_max_points: 50, hyper_steps: 5}
  opt: {n_particles: 8, horizon: 6, compile: false}
  stabiliser: {levels: [0.5, 1.0], n_starts: 4, seconds: 0.5}
""")
    return path


def user_stage(tmp_path: Path) -> Path:
    """A user's robot: a copy of a validation build's stage file under the user's own name."""
    path = tmp_path / "my_robot.yml"
    path.write_text(VAL01.read_text().replace("name: val01", "name: my_robot"))
    return path


def run_train(tmp_path: Path, *extra: str, robot: str = "pendubot", stage: str | None = None) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    out = tmp_path / "out"
    train.main(["--robot", robot, "--stage", stage or str(user_stage(tmp_path)), "--out", str(out),
                "--settings", str(tiny(tmp_path)), "--no-compile", *extra])
    return out


def test_the_budget_stops_the_run_at_n_seconds_and_the_record_is_the_robots_clock(tmp_path):
    """Budget 2.2 s: 0.5 s exploration + 0.5 s initial run + trial 1 (1 s) + trial 2 cut to the 0.2 s left."""
    out = run_train(tmp_path, "--budget", "2.2")
    dep = json.loads((out / "deployment.json").read_text())
    meta = json.loads((out / "policy.json").read_text())
    assert dep["robot_time_s"] == pytest.approx(2.2, abs=1e-12) == dep["robot"]["robot_time_s"]
    assert dep["robot"]["budget_s"] == 2.2 and dep["robot"]["trials"] == 4
    assert [r["seconds"] for r in dep["robot"]["runs"]] == pytest.approx([0.5, 0.5, 1.0, 0.2])
    assert meta["own_interaction_s"] == dep["robot_time_s"]
    assert [h["seconds"] for h in meta["history"]] == pytest.approx([1.0, 0.2])
    assert dep["command"].startswith("python -m controllers.mcpilco.train --robot pendubot --stage")
    assert dep["seed"] == 0 and dep["commit"] and dep["wall_time_s"] >= 0


def test_a_budget_that_ends_before_the_trials_leaves_one_line_and_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run_train(tmp_path, "--budget", "0.8")  # exploration 0.5 s, the initial run cut to 0.3 s, no trial
    assert exc.value.code == 2
    lines = [x for x in capsys.readouterr().err.replace("\r", "\n").splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and "no time for a trial" in lines[0], lines


def test_training_under_the_seal_never_builds_the_true_plant(tmp_path, monkeypatch):
    """The whole run inside sealed_plant(): building the true plant outside the Robot would raise. And the seal is
    live: the stage's own constructor refuses there, and the Robot was the one that built it (counted calls)."""
    calls = {"inside": 0}
    original = Stage.robot_parameters

    def counting(self, robot):
        calls["inside"] += 1
        return original(self, robot)

    stage = user_stage(tmp_path)  # loaded for the first time under the seal: its check does not hand out the plant
    monkeypatch.setattr(Stage, "robot_parameters", counting)
    with sealed_plant():
        out = run_train(tmp_path, "--budget", "3", stage=str(stage))
        from simulator.errors import TruePlantAccess

        with pytest.raises(TruePlantAccess):
            load_stage(stage).robot_parameters("pendubot")
    assert calls["inside"] == 2  # one Robot built in the training run, and the refused call above
    assert (out / "deployment.yml").is_file()


def test_a_user_stage_file_end_to_end_train_then_score_the_deployment(tmp_path):
    """The command on a user's stage file writes a deployment that the scoring command runs (real subprocesses)."""
    stage = user_stage(tmp_path)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "controllers.mcpilco.train", "--robot", "acrobot", "--stage", str(stage), "--out",
           str(out), "--settings", str(tiny(tmp_path)), "--no-compile", "--budget", "3", "--seed", "4"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("deployment.yml", "deployment.json", "policy.npz", "policy.json", "trials/trial_1.npz"):
        assert (out / name).is_file(), name
    dep = json.loads((out / "deployment.json").read_text())
    assert dep["seed"] == 4 and dep["robot_time_s"] == pytest.approx(3.0) and dep["robot"]["stage"] == "my_robot"
    proc = subprocess.run([sys.executable, "-m", "scoring.run", "--controller", "mcpilco", "--robot", "acrobot",
                           "--stage", str(stage), "--set", f"deployment={out}", "--out", str(tmp_path / "res")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "successful experiments" in proc.stdout + proc.stderr


def test_the_deployment_builds_the_learnt_stabiliser_and_refuses_another_robots_file(tmp_path):
    from controllers.mcpilco.deployment.learnt import LearntLQR
    from controllers.registry import make_controller
    from simulator.errors import DeploymentOptionsError

    out = run_train(tmp_path, "--budget", "3")
    design = load_stage(VAL01).controller_parameters("pendubot")
    ctrl = make_controller("mcpilco", "pendubot", params=design, overrides={"deployment": str(out)})
    dep = (out / "deployment.yml").read_text()
    assert isinstance(ctrl.second, LearntLQR) and "stabiliser_K" in dep
    assert ctrl.second.torque_limit.tolist() == [6.0, 0.5]  # both motors: the passive one within the stage's limit
    assert ctrl.second.K[1].any()  # the passive joint's motor is used
    assert ctrl.recovery is None if hasattr(ctrl, "recovery") else True
    with pytest.raises(DeploymentOptionsError, match="is for pendubot, not acrobot"):
        make_controller("mcpilco", "acrobot", params=design, overrides={"deployment": str(out)})
    with pytest.raises(DeploymentOptionsError, match="no deployment.yml"):
        make_controller("mcpilco", "pendubot", params=design, overrides={"deployment": str(tmp_path / "nowhere")})


@pytest.mark.parametrize("case", ["no_plant", "budget_zero", "budget_negative", "other_robots_init",
                                  "budget_off_a_robot"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, case):
    out = tmp_path / "out"
    stage = str(VAL01)
    extra: list[str] = []
    if case == "no_plant":  # a stage file without its plant (no model, no build)
        text = VAL01.read_text()
        cut = text[: text.index("model:")] + text[text.index("robots:"):]
        (tmp_path / "noplant.yml").write_text(cut)
        stage = str(tmp_path / "noplant.yml")
    elif case == "budget_zero":
        extra = ["--budget", "0"]
    elif case == "budget_negative":
        extra = ["--budget", "-5"]
    elif case == "other_robots_init":
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco_report" / "policy.npz", tmp_path / "p.npz")
        shutil.copy(ROOT / "trained_policies" / "acrobot" / "mcpilco_report" / "policy.json", tmp_path / "p.json")
        extra = ["--init", str(tmp_path / "p.npz")]
    elif case == "budget_off_a_robot":
        stage, extra = "v2", ["--budget", "10"]
    proc = subprocess.run([sys.executable, "-m", "controllers.mcpilco.train", "--robot", "pendubot", "--stage", stage,
                           "--out", str(out), *extra], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          check=False)
    err = proc.stderr.strip()
    assert proc.returncode == 2, err
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    assert not (out / "policy.npz").exists()


def test_robot_trials_are_the_robots_measured_trials_and_take_the_passive_motor_out_of_the_data():
    """A trial through RobotTrials is the Robot's own (same seed, same measured states and commands), its clock
    counts it; a two-input controller's passive command is taken out of the transitions by the design model."""
    src = RobotTrials(Robot(VAL01, "pendubot", budget_s=5.0, seed=3))
    ref = Robot(VAL01, "pendubot", budget_s=5.0, seed=3)

    class Both:
        two_inputs = True

        def __call__(self, X):
            return np.column_stack([np.full(len(X), 0.8), np.full(len(X), -0.3)])

    trial = src.run(Both(), 1.0)
    by_hand = ref.run(lambda t, X: np.column_stack([np.full(len(X), 0.8), np.full(len(X), -0.3)]), 1.0)
    assert np.array_equal(trial.X, by_hand.x[0]) and np.array_equal(trial.U, by_hand.u[0][:, 0])
    assert src.seconds == 1.0 and np.all(by_hand.u[0][:, 1] == -0.3)
    X, _, Xn = trial.transitions()
    design = src.design
    np.testing.assert_array_equal(Xn, by_hand.x[0][1:] - passive_effect(design, X, by_hand.u[0], 0.02))
    assert np.abs(Xn - by_hand.x[0][1:]).max() > 1e-4  # the passive command moved the robot; it is taken out
    with pytest.raises(ValueError, match="at rest"):
        src.run(Both(), 1.0, x0=np.zeros(4))


def test_the_stabiliser_of_a_model_without_data_is_the_design_models_lqr():
    """With no GP (the prior mean alone: the design model), the finite differences give the design model's
    linearisation at the top with both motors (up to the differences' and the speed integration's error), and the
    discrete LQR on it stabilises that linear model; the switch level is one of the levels tried."""
    design = load_stage(VAL01).controller_parameters("pendubot")
    rec = recipe("hw", "pendubot")
    model = SpeedIntegrationModel(design, rec.model)
    cfg = rec.stabiliser
    A, B = stabiliser.linearise(model, cfg.dx, cfg.du)
    both = design.replace(tl2=6.0)
    Ac, Bc = plant.linear_matrices(np.array([math.pi, 0, 0, 0]), np.zeros(2), both)
    Ts = rec.model.Ts
    Ad = scipy.linalg.expm(Ac * Ts)
    np.testing.assert_allclose(A, Ad, atol=0.05 * np.abs(Ad).max())
    np.testing.assert_allclose(B[2:], Ts * Bc[2:], rtol=0.05, atol=1e-3)
    stab = stabiliser.learnt_stabiliser(model, (6.0, 0.5), cfg)
    assert np.abs(np.linalg.eigvals(A - B @ stab.K)).max() < 1.0
    assert stab.level in cfg.levels and stab.K[1].any()
    X = torch.as_tensor(np.array([[math.pi + 0.01, 0.0, 0.0, 0.0]]))
    assert np.isfinite(stabiliser.model_step(model, X, torch.zeros(1, 2)).numpy()).all()


def test_the_same_seed_gives_the_same_files(tmp_path):
    """Two runs of the command with one seed write the same policy, transitions and deployment, byte for byte (the
    robot's streams and the training's from the seed; single-threaded float64 torch)."""
    a = run_train(tmp_path / "a", "--budget", "2.2", "--seed", "3")
    b = run_train(tmp_path / "b", "--budget", "2.2", "--seed", "3")
    for name in ("policy.npz", "transitions.npz", "deployment.yml", "trials/trial_2.npz"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def _tiny_with(tmp: Path, **stab: object) -> Path:
    """The tiny settings with the stabiliser keys ``stab`` (tmp/tiny.yml)."""
    import yaml

    tmp.mkdir(parents=True, exist_ok=True)
    settings = yaml.safe_load(tiny(tmp).read_text())
    settings["common"]["stabiliser"].update(stab)
    (tmp / "tiny.yml").write_text(yaml.safe_dump(settings))
    return tmp / "tiny.yml"


def _train_with(tmp: Path, budget: str, **stab: object) -> Path:
    settings = _tiny_with(tmp, **stab)
    out = tmp / "out"
    train.main(["--robot", "pendubot", "--stage", str(user_stage(tmp)), "--out", str(out), "--settings",
                str(settings), "--no-compile", "--budget", budget])
    return out


def test_trial_level_makes_the_trials_switch_earlier_and_leaves_the_deployment_the_models(tmp_path):
    """Recipe key stabiliser.trial_level (the recipe's: 8): the trials switch to their stabiliser at the larger of
    it and the model's level (recorded per trial); without held_seconds the deployment keeps the level the model of
    all data validates. Off (null): the trials switch at the model's level."""
    assert recipe("hw", "pendubot").stabiliser.trial_level == 8.0
    off = _train_with(tmp_path / "off", "3.5", trial_level=None, held_seconds=None, choose_held=False)
    out = _train_with(tmp_path / "on", "3.5", trial_level=50.0, held_seconds=None, choose_held=False)
    trials_off = [e for e in json.loads((off / "policy.json").read_text())["history"] if e["trial"] >= 1]
    trials_on = [e for e in json.loads((out / "policy.json").read_text())["history"] if e["trial"] >= 1]
    assert len(trials_on) == len(trials_off) == 2
    assert all(e["stabiliser_level"] <= 1.0 for e in trials_off)  # the tiny recipe's levels: 0.5, 1
    assert all(e["stabiliser_level"] == 50.0 for e in trials_on)
    assert not any("end_value" in e for e in trials_on)
    assert "rho: 50" not in (out / "deployment.yml").read_text()
    rec = json.loads((out / "deployment.json").read_text())["stabiliser"]
    assert rec["level"] <= 1.0 and "model_level" not in rec


def test_held_level_is_the_largest_level_a_trial_held_below_every_level_a_trial_lost():
    """stabiliser.held_level: a trial held the robot from its switch level if it stayed on the stabiliser at least
    held_seconds and ended inside the level; one that switched and ended outside lost it; trials that never switched
    say nothing."""
    def e(level, on, end):
        return {"stabiliser_level": level, "stabilised_s": on, "end_value": end}

    assert stabiliser.held_level([e(8.0, 3.4, 0.2), e(8.0, 3.0, 1.0), e(1.0, 0.0, 90.0)], 1.0) == 8.0
    assert stabiliser.held_level([e(2.0, 3.0, 0.1), e(8.0, 3.0, 9.0)], 1.0) == 2.0  # lost at 8
    assert stabiliser.held_level([e(8.0, 3.0, 0.1), e(4.0, 2.0, 5.0)], 1.0) is None  # lost at 4: 8 is not below it
    assert stabiliser.held_level([e(8.0, 0.5, 0.1)], 1.0) is None  # on the stabiliser too short to count
    assert stabiliser.held_level([e(8.0, 0.0, 0.1), {"trial": 1}], 1.0) is None  # never switched


def test_held_seconds_deploys_where_the_trials_held_and_records_the_models_level(tmp_path):
    """Recipe key stabiliser.held_seconds (the recipe's: 1 s): each trial records e^T S e at its end; the
    deployment's level is the larger of the model's (recorded as model_level) and held_level of the trials'
    records."""
    assert recipe("hw", "pendubot").stabiliser.held_seconds == 1.0
    out = _train_with(tmp_path, "3.5", trial_level=50.0, held_seconds=0.1)
    trials = [e for e in json.loads((out / "policy.json").read_text())["history"] if e["trial"] >= 1]
    assert len(trials) == 2 and all("end_value" in e and e["stabiliser_level"] == 50.0 for e in trials)
    rec = json.loads((out / "deployment.json").read_text())["stabiliser"]
    held = stabiliser.held_level(trials, 0.1)
    assert rec["level"] == max(rec["model_level"], held or 0.0) and rec["model_level"] <= 1.0
    assert f"rho: {json.dumps(rec['level'])}" in (out / "deployment.yml").read_text()


def test_held_trials_are_held_levels_evidence():
    """stabiliser.held_trials: the trials held_level takes its level from (those that held below every level a
    trial lost), in their order."""
    def e(k, level, on, end):
        return {"trial": k, "stabiliser_level": level, "stabilised_s": on, "end_value": end}

    trials = [e(1, 8.0, 0.0, 900.0), e(2, 8.0, 3.4, 0.2), e(3, 8.0, 0.5, 0.1), e(4, 8.0, 3.0, 1.0)]
    assert [t["trial"] for t in stabiliser.held_trials(trials, 1.0)] == [2, 4]
    assert stabiliser.held_trials(trials + [e(5, 8.0, 2.0, 30.0)], 1.0) == []  # trial 5 lost at 8
    assert [t["trial"] for t in stabiliser.held_trials([e(1, 2.0, 3.0, 0.1), e(2, 8.0, 3.0, 9.0)], 1.0)] == [1]


def test_choose_held_keeps_a_trial_that_held(tmp_path, monkeypatch):
    """Recipe key stabiliser.choose_held (the recipe's: true): where trials held the robot (held_trials) the
    in-model check chooses among them only; where none did, among all trials as before; without held_seconds it is
    refused."""
    from controllers.mcpilco.learning import loop
    from controllers.mcpilco.learning.settings import SettingsError

    assert recipe("hw", "acrobot").stabiliser.choose_held is True
    seen = []

    def only_trial_1(trials, held_seconds):
        seen.append([t["trial"] for t in trials])
        return [t for t in trials if t["trial"] == 1]

    monkeypatch.setattr(loop, "held_trials", only_trial_1)
    out = _train_with(tmp_path / "on", "3.5", trial_level=50.0, held_seconds=0.1, choose_held=True)
    assert seen == [[1, 2]]
    assert json.loads((out / "deployment.json").read_text())["chosen_trial"] == 1
    assert "the choice among the trials that held the robot: [1]" in (out / "train.log").read_text()
    history = json.loads((out / "policy.json").read_text())["history"]
    assert "model_check_cost" in history[0] and "model_check_cost" not in history[1]
    monkeypatch.setattr(loop, "held_trials", lambda trials, held_seconds: [])
    none = _train_with(tmp_path / "none", "3.5", trial_level=50.0, held_seconds=0.1, choose_held=True)
    assert all("model_check_cost" in e for e in json.loads((none / "policy.json").read_text())["history"]
               if e["trial"] >= 1 and e["t_up"] == e["t_up"])
    with pytest.raises(SettingsError, match="choose_held"):
        recipe("hw", "pendubot", {"stabiliser": {"held_seconds": None}})


def test_the_absorbing_switch_region_is_refused_on_a_robot():
    """region_rho_factor is stage v3's (on a robot the learnt stabiliser's region absorbing in the cost was tried and
    removed: docs/notebook/2026-12-24-acrobot-faster-swing-up.md)."""
    from controllers.mcpilco.learning.settings import SettingsError

    with pytest.raises(SettingsError, match="region_rho_factor must be null on stage hw"):
        recipe("hw", "acrobot", {"region_rho_factor": 1.0})

