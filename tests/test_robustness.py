import copy

import numpy as np
import pytest
import yaml

from scoring.robustness import (
    CRITERIA,
    final_state_success,
    free_cost,
    par_list,
    run_definitions,
    sub_scores,
    wrap_top,
)
from scoring.runner import rows_to_csv, run_robustness
from simulator.stage import load_stage

STAGE = load_stage("v2")
P = STAGE.robot_parameters("pendubot")


def test_722_runs_in_reference_order():
    runs = run_definitions(STAGE, P, seed=0)
    assert len(runs) == 722
    counts = {c: sum(r.criterion == c for r in runs) for c in CRITERIA}
    assert counts == {"model": 210, "measurement_noise": 210, "u_noise": 210, "u_responsiveness": 21, "delay": 21,
                      "perturbation": 50}
    model = [r for r in runs if r.criterion == "model"]
    assert [model[21 * i].parameter for i in range(10)] == ["Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2"]
    m1r1 = [r for r in model if r.parameter == "m1r1"]
    np.testing.assert_allclose([r.params.m1 * r.params.r1 for r in m1r1], np.linspace(0.75, 1.25, 21) * P.m1 * P.r1)
    assert all(r.params.m1 == P.m1 for r in m1r1)
    m2 = [r for r in model if r.parameter == "m2"]
    assert all(r.params.r2 == P.r2 for r in m2) and m2[0].params.m2 == pytest.approx(0.75 * P.m2)
    assert next(r.value for r in model if r.parameter == "b1") == -0.1
    assert [r.params.Ir for r in model if r.parameter == "Ir"][-1] == 1e-4
    delays = [r.disturbances.delay.steps(STAGE.dt) for r in runs if r.criterion == "delay"]
    assert delays == list(range(21))
    noise = [r for r in runs if r.criterion == "measurement_noise"]
    assert noise[-1].value == 0.5 and noise[-1].disturbances.measurement_noise.mode == "vel"


def test_par_list_reference_semantics():
    np.testing.assert_allclose(par_list(2.0, 0.75, 1.25, 20), np.linspace(0.75, 1.25, 21) * 2.0)
    np.testing.assert_array_equal(par_list(0.0, 0.75, 1.25, 21), np.zeros(21))


def test_perturbation_profiles_depend_on_seed_only():
    a = run_definitions(STAGE, P, seed=3)
    b = run_definitions(STAGE, P, seed=3)
    c = run_definitions(STAGE, P, seed=4)
    pa, pb, pc = (r[-1].disturbances.pulses.profile for r in (a, b, c))
    np.testing.assert_array_equal(pa, pb)
    assert not np.array_equal(pa, pc)


def test_success_rule_is_strict_and_wrapped():
    g, eps = STAGE.goal, STAGE.robustness["success_epsilon"]
    X = np.array([[np.pi, 0, 0, 0], [3 * np.pi + 0.3, 2 * np.pi - 0.3, 0.9, -0.9], [np.pi + 0.35, 0, 0, 0],
                  [np.pi, 0, 1.0, 0], [-np.pi, 0.1, 0, 0]])
    np.testing.assert_array_equal(final_state_success(X, g, eps), [True, True, False, False, True])
    assert wrap_top(np.array([[-0.1, np.pi, 0, 0]]))[0, 1] == -np.pi


def test_free_cost_formula():
    X = np.zeros((1, 3, 4))
    X[0, :, 0] = np.pi
    X[0, 2, 2] = 1.0
    U = np.ones((1, 2, 2))
    cost = free_cost(X, U, STAGE.goal, STAGE.robustness["cost"])
    assert cost[0] == pytest.approx(2 * 2 / 2 + 10.0)


def _rows(criterion, values, successes):
    return [{"criterion": criterion, "value": v, "success": s} for v, s in zip(values, successes)]


def test_sub_score_rules():
    rows = []
    rows += _rows("model", range(210), [True] * 11 + [False] * 199)
    # level 0: 6/10 counts, level 1: exactly 5/10 does not (strict > 0.5)
    rows += _rows("measurement_noise", [0.0] * 10 + [0.025] * 10, [True] * 6 + [False] * 4 + [True] * 5 + [False] * 5)
    rows += _rows("u_noise", [0.0] * 10, [True] * 10)
    rows += _rows("u_responsiveness", range(21), [True] * 18 + [False] * 3)
    rows += _rows("delay", range(21), [True] * 3 + [False] * 18)
    rows += _rows("perturbation", range(50), [False] * 50)
    s = sub_scores(rows, STAGE)
    assert s["model"] == 11 / 210 and s["measurement_noise"] == 0.5 and s["u_noise"] == 1.0
    assert s["u_responsiveness"] == 18 / 21 and s["delay"] == 3 / 21 and s["perturbation"] == 0.0
    assert s["overall"] == pytest.approx((11 / 210 + 0.5 + 1 + 18 / 21 + 3 / 21) / 6)


def mini_stage(tmp_path):
    """Stage v2 with a 1 s horizon and fewer sweep values: fast tests of the machinery."""
    raw = copy.deepcopy(load_stage("v2").raw)
    raw["name"] = "mini"
    raw["t_final"] = 0.5
    rob = raw["robustness"]
    rob["model"]["n_values"] = 3
    for key in ("measurement_noise", "torque_noise"):
        rob[key].update(n=3, repetitions=4)
    rob["responsiveness"]["n"] = 3
    rob["delay"]["n"] = 3
    rob["perturbation"]["n_profiles"] = 4
    path = tmp_path / "mini.yml"
    path.write_text(yaml.safe_dump(raw))
    return load_stage(path)


CONTROLLER_FILE = '''
import numpy as np

class Damped:
    """Plain per-run controller with internal state (counts its calls)."""
    def reset(self):
        self.calls = 0
    def get_control(self, t, x):
        self.calls += 1
        return np.array([-0.5 * x[2] + 0.01 * (self.calls % 7), 0.0])

CONTROLLER = Damped()
'''


def test_jobs_and_resume_give_identical_results(tmp_path, monkeypatch):
    monkeypatch.setattr("scoring.runner.CHUNK_RUNS", 20)
    stage = mini_stage(tmp_path)
    path = tmp_path / "ctrl.py"
    path.write_text(CONTROLLER_FILE)
    spec = f"{path}:CONTROLLER"
    one = run_robustness(spec, "pendubot", P, stage, 5, jobs=1, checkpoint=tmp_path / "c1", progress_bar=False)
    two = run_robustness(spec, "pendubot", P, stage, 5, jobs=2, checkpoint=tmp_path / "c2", progress_bar=False)
    assert len(one) == 30 + 12 + 12 + 3 + 3 + 4
    assert rows_to_csv(one) == rows_to_csv(two)
    # resume: drop one finished chunk, rerun -> the same bytes, only that chunk recomputed
    chunk = sorted((tmp_path / "c1").glob("chunk_*.json"))
    assert len(chunk) == 4  # a plain controller's 64 runs in equal chunks of at most 20: 4 x 16 (scoring.chunks)
    chunk[2].unlink()
    again = run_robustness(spec, "pendubot", P, stage, 5, jobs=1, checkpoint=tmp_path / "c1", progress_bar=False)
    assert rows_to_csv(again) == rows_to_csv(one)
    other_seed = run_robustness(spec, "pendubot", P, stage, 6, jobs=1, checkpoint=tmp_path / "c1", progress_bar=False)
    assert rows_to_csv(other_seed) != rows_to_csv(one)
