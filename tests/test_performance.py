"""Performance criteria and RealAI score (benchmark.md C.7): published pendubot v2 entries and edge cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from scoring.performance import (
    PERFORMANCE_KEYS,
    ScoringError,
    performance_criteria,
    realai_score,
    score_trajectory,
    swingup_time,
)
from simulator.stage import load_stage
from simulator.trajectory import Trajectory
from tests.conformance import conformance_dir, conformance_path, missing

PUBLISHED = conformance_dir() / "published_trajectories" / "pendubot"
ENTRIES = sorted(p.name for p in PUBLISHED.glob("*") if (p / "sim_swingup.csv").exists())
SCORES_COLUMNS = {
    "Swingup Success": "swingup_success",
    "Swingup Time [s]": "swingup_time",
    "Energy [J]": "energy",
    "Torque Cost[N²m²]": "torque_cost",
    "Torque Smoothness [Nm]": "torque_smoothness",
    "Velocity Cost [m²/s²]": "velocity_cost",
    "RealAI Score": "realai_score",
}

STAGE = load_stage("v2")
PARAMS = STAGE.robot_parameters("pendubot")
PERF = STAGE.performance
L = PARAMS.l1 + PARAMS.l2


def test_published_entries_present() -> None:
    conformance_path("published_trajectories", "pendubot")
    assert len(ENTRIES) == 7


@pytest.mark.parametrize("entry", ENTRIES or ["<absent>"])
def test_published_pendubot_scores(entry: str) -> None:
    if not ENTRIES:
        missing(PUBLISHED)
    ref = pd.read_csv(PUBLISHED / entry / "scores.csv").iloc[0]
    got = score_trajectory(PUBLISHED / entry / "sim_swingup.csv", PARAMS)
    assert got["swingup_success"] == int(ref["Swingup Success"]) == 1
    # exact: a sample of the float-accumulated time grid
    assert got["swingup_time"] == ref["Swingup Time [s]"]
    for column, key in SCORES_COLUMNS.items():
        assert got[key] == pytest.approx(float(ref[column]), rel=1e-9, abs=0.0), key
    json.dumps(got, allow_nan=False)


# ---------------------------------------------------------------------------------------------- synthetic runs
def _grid(n: int = 5000) -> np.ndarray:
    return STAGE.time_grid()[:n]


def _run(up: np.ndarray, T: np.ndarray | None = None) -> Trajectory:
    """A trajectory hanging (q = 0) where ``up`` is False and upright (q1 = π) where True, zero torque."""
    T = _grid(len(up)) if T is None else T
    X = np.zeros((len(up), 4))
    X[up, 0] = np.pi
    return Trajectory(T=T, X=X, U=np.zeros((len(up), 2)))


def _crit(traj: Trajectory) -> dict:
    return performance_criteria(*traj.rows(), PARAMS, PERF)


def test_never_up_is_failure() -> None:
    crit = _crit(_run(np.zeros(5000, bool)))
    T = _grid()
    assert crit["swingup_time"] == T[-1]
    assert crit["swingup_success"] == 0 and crit["n_swingups"] == 0 and crit["uptime"] == 0.0
    assert realai_score(crit, PERF) == 0.0


def test_up_only_at_last_sample_is_failure() -> None:
    up = np.zeros(5000, bool)
    up[-1] = True  # the last sample is never inspected
    crit = _crit(_run(up))
    assert crit["swingup_time"] == _grid()[-1] and crit["swingup_success"] == 0


def test_up_at_last_two_samples_succeeds_at_second_to_last() -> None:
    up = np.zeros(5000, bool)
    up[-2:] = True
    crit = _crit(_run(up))
    T = _grid()
    assert crit["swingup_time"] == T[-2] and crit["swingup_success"] == 1


def test_up_from_sample_0_returns_sample_1() -> None:
    for first in (0, 1):
        up = np.zeros(5000, bool)
        up[first:] = True
        crit = _crit(_run(up))
        # index 0 is never selected
        assert crit["swingup_time"] == _grid()[1] and crit["swingup_success"] == 1


def test_has_to_stay_takes_last_entry_into_up() -> None:
    up = np.zeros(5000, bool)
    up[1000:2000] = True  # a first swing-up that falls back
    up[3000:] = True
    crit = _crit(_run(up))
    T = _grid()
    assert crit["swingup_time"] == T[3000]
    assert crit["n_swingups"] == 2
    assert crit["uptime"] == pytest.approx(
        np.sum(np.diff(T)[1000:2000]) + np.sum(np.diff(T)[3000:]), rel=1e-12
    )


def test_height_threshold_is_strict() -> None:
    T = _grid()
    q_at = np.arccos(-0.9)  # h = 0.9 (l1 + l2) up to rounding; h grows with q1 on (0, π)
    X = np.zeros((5000, 4))
    X[2500:, 0] = q_at + 1e-9
    crit = performance_criteria(T, X, np.zeros((5000, 2)), PARAMS, PERF)
    assert crit["swingup_time"] == T[2500]
    X[2500:, 0] = q_at - 1e-9
    crit = performance_criteria(T, X, np.zeros((5000, 2)), PARAMS, PERF)
    assert crit["swingup_time"] == T[-1] and crit["swingup_success"] == 0


def test_short_trajectory_gives_inf_and_json_convention() -> None:
    up = np.ones(4900, bool)  # T[-1] = 9.798 < 0.99 * 10
    crit = _crit(_run(up))
    assert math.isinf(crit["swingup_time"]) and crit["swingup_success"] == 0
    assert realai_score(crit, PERF) == 0.0 and realai_score(crit, PERF, "v1") == 0.0
    out = score_trajectory(_run(up), PARAMS)
    assert out["swingup_time"] == _grid(4900)[-1] and out["realai_score"] == 0.0
    json.dumps(out, allow_nan=False)
    # 0.99 t_final exactly is long enough
    T = np.linspace(0.0, 9.9, 100)
    assert swingup_time(T, np.ones(100, bool), 10.0) == T[1]


def test_criteria_formulas_on_a_small_run() -> None:
    T = np.array([0.0, 0.5, 1.5, 2.0])
    X = np.array([[0.0, 0.0, 1.0, 2.0], [0.5, -1.0, -1.0, 0.0], [1.0, 1.0, 3.0, 1.0], [9.0, 9.0, 9.0, 9.0]])
    U = np.array([[1.0, -2.0], [0.5, 0.0], [-1.0, 1.0], [100.0, 100.0]])
    c = performance_criteria(T, X, U, PARAMS, PERF, t_final=2.0)
    assert c["energy"] == pytest.approx(0.5 * 1 + 1 * 2 + 0.5 * 0.5 + 2 * 0 + 8 * 1 + 8 * 1)
    assert c["torque_cost"] == pytest.approx(0.5 * 5 + 1.0 * 0.25 + 0.5 * 2)
    assert c["velocity_cost"] == pytest.approx(0.5 * 5 + 1.0 * 1 + 0.5 * 10)
    assert c["torque_smoothness"] == pytest.approx(np.std([-0.5, -1.5, 101]) + np.std([2.0, 1.0, 99.0]))
    assert c["max_torque"] == 100.0
    assert c["integrated_torque"] == pytest.approx(0.5 * 3 + 1.0 * 0.5 + 0.5 * 2)


def _success(**values: float) -> dict:
    return {"swingup_success": 1, "max_torque": 0.0, "integrated_torque": 0.0} | values


def test_realai_v2_and_v1_formulas() -> None:
    c = _success(swingup_time=2.0, energy=6.0, torque_cost=2.0, torque_smoothness=0.01, velocity_cost=40.0)
    # every criterion at a tenth of its normalisation
    assert realai_score(c, PERF) == pytest.approx(1.0 - math.tanh(0.1 * math.pi))
    assert realai_score(c, PERF, "v1") == pytest.approx(0.5)
    weights = {**PERF["weights"], "energy": 0.0, "max_torque": 2.0}
    cfg = {**PERF, "weights": weights}
    c["max_torque"] = 0.25
    expected = 1.0 - (4 * math.tanh(0.1 * math.pi) + math.tanh(0.5 * math.pi)) / 5
    assert realai_score(c, cfg) == pytest.approx(expected)
    assert realai_score({**c, "swingup_success": 0}, cfg) == 0.0
    with pytest.raises(ScoringError):
        realai_score(c, PERF, "v3")


def test_score_trajectory_keys_and_bad_shapes() -> None:
    out = score_trajectory(_run(np.zeros(5000, bool)), PARAMS)
    assert list(out)[: len(PERFORMANCE_KEYS)] == list(PERFORMANCE_KEYS)
    with pytest.raises(ScoringError):
        performance_criteria(np.zeros(3), np.zeros((3, 4)), np.zeros((2, 2)), PARAMS)
