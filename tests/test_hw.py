"""The hardware-like stage: identified plant, pulses acting on both joints, the controller's passive torque 0,
noise and delay from the stage file, the real-hardware score formula, seeded experiments."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from controllers.base import ZeroController
from scoring.hw import evaluate_hw, experiment_disturbances, simulate_hw
from scoring.performance import realai_score
from simulator.stage import load_stage

STAGE = load_stage("hw")


def test_the_plant_is_the_identified_model_and_controllers_get_the_design_model():
    p = STAGE.robot_parameters("pendubot")
    assert (p.Ir, p.gr, p.b1, p.b2, p.cf1, p.cf2) == (6.287203962819607e-05, 6.0, 0.001, 0.001, 0.16, 0.12)
    assert p.torque_limit == (6.0, 0.0)
    c = STAGE.controller_parameters("acrobot")
    assert (c.Ir, c.b1, c.cf2, c.torque_limit) == (0.0, 0.0, 0.0, (0.0, 6.0))


def test_real_hardware_score_formula():
    crit = {"swingup_success": 1, "swingup_time": 2.0, "energy": 9.0, "torque_cost": 3.0, "torque_smoothness": 0.1,
            "velocity_cost": 150.0, "max_torque": 5.0, "integrated_torque": 1.0}
    norms = (("swingup_time", 20.0), ("energy", 60.0), ("torque_cost", 100.0), ("torque_smoothness", 4.0),
             ("velocity_cost", 400.0))
    expected = 1.0 - sum(math.tanh(math.pi * crit[k] / n) for k, n in norms) / 5.0
    assert realai_score(crit, STAGE.performance) == pytest.approx(expected, rel=1e-15)
    assert realai_score(crit | {"swingup_success": 0}, STAGE.performance) == 0.0


def test_experiments_have_four_pulses_two_per_joint_seeded():
    d1, _ = experiment_disturbances(STAGE, 0, 10)
    d2, _ = experiment_disturbances(STAGE, 0, 10)
    d3, _ = experiment_disturbances(STAGE, 1, 10)
    for a, b in zip(d1, d2):
        np.testing.assert_array_equal(a.pulses.profile, b.pulses.profile)
    assert not np.array_equal(d1[0].pulses.profile, d3[0].pulses.profile)
    assert not np.array_equal(d1[0].pulses.profile, d1[1].pulses.profile)
    for d in d1:
        prof = d.pulses.profile
        assert prof.shape == (2, 5000) and 0.2 <= np.max(np.abs(prof)) <= 0.5 + 1e-12
        assert d.measurement_noise.sigma == 0.05 and d.measurement_noise.mode == "vel"
        assert d.delay.steps(STAGE.dt) == 2 and d.responsiveness.k == 1.0


def test_pulses_act_on_the_passive_joint_and_the_controller_torque_there_is_clipped(tmp_path):
    class Both(ZeroController):  # asks for torque on both joints
        def get_control_batch(self, t, x):
            return np.full((len(x), 2), 0.7)

    run = simulate_hw(Both(), "pendubot", n_experiments=2)
    U, prof = run.result.U, experiment_disturbances(STAGE, 0, 2)[0]
    idx = (run.result.T[:-1] / STAGE.dt).astype(int)  # the pulse index int(t / dt) of B.2
    for e in range(2):
        # applied passive torque = the pulse + the controller's 0.7 Nm clipped to the passive motor's 0.5 Nm
        np.testing.assert_allclose(U[e, :, 1], 0.5 + prof[e].pulses.profile[1, idx], atol=1e-15)
    # without the passive-joint pulses the motion differs: they act physically
    raw = copy.deepcopy(STAGE.raw)
    raw["hw"]["pulses"]["on_both_joints"] = False
    st_path = tmp_path / "hw_copy.yml"
    st_path.write_text(yaml.safe_dump(raw))
    other = simulate_hw(Both(), "pendubot", stage=str(st_path), n_experiments=2)
    assert np.max(np.abs(other.result.X[0] - run.result.X[0])) > 1e-3


def test_measurement_noise_and_delay_reach_the_controller():
    run = simulate_hw(ZeroController(), "acrobot", n_experiments=1)
    Xm, X = run.result.X_meas[0], run.result.X[0]
    np.testing.assert_array_equal(Xm[10:, :2], X[8:-3, :2])  # positions: the true state 2 steps back, no noise
    noise = Xm[10:, 2:] - X[8:-3, 2:]
    assert 0.045 < noise.std() < 0.055


def test_evaluate_hw_is_seeded_and_writes_its_outputs(tmp_path):
    a = evaluate_hw("tvlqr", "pendubot", seed=3, n_experiments=3, out=tmp_path)
    b = evaluate_hw("tvlqr", "pendubot", seed=3, n_experiments=3)
    assert a == b and a["stage_sha256"] == STAGE.sha256 and a["n_experiments"] == 3
    assert a["best"] == max(r["score"] for r in a["experiments"])
    assert a["mean"] == pytest.approx(np.mean([r["score"] for r in a["experiments"]]))
    assert a["successes"] == sum(r["success"] for r in a["experiments"])
    for name in ("hw_experiments.csv", "trajectory.csv", "hw_scores.png", "timeseries.png", "swingup.gif"):
        assert (tmp_path / name).stat().st_size > 0


def test_published_files_are_marked_and_complete():
    from tests.cli import ROOT

    hw = yaml.safe_load((ROOT / "leaderboard" / "published_hw.yml").read_text())
    assert hw["measured_on"] == "real robot"
    assert hw["pendubot"]["mcpilco"] == {"successes": 10, "experiments": 10, "best": 0.691, "mean": 0.644}
    assert set(hw["acrobot"]) == {"ar_eapo", "mcpilco", "history_sac"}
    v3 = yaml.safe_load((ROOT / "leaderboard" / "published_v3.yml").read_text())
    assert v3["pendubot"]["vimppi"]["score"] == 0.799 and v3["acrobot"]["mcpilco"]["score"] == 0.307
    assert v3["controller_passive_limit"] == 6.0
