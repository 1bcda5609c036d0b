"""The validation runs of the MC-PILCO deployment choices (controllers/mcpilco/learning/validate.py) and the training CLI's
input checks."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.mcpilco.learning import validate
from scoring.robustness import run_definitions
from simulator.stage import load_stage


def test_validation_runs_are_seeded_and_not_benchmark_runs():
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    a = validate.validation_runs(stage, params, 5, 2, seed=0)
    b = validate.validation_runs(stage, params, 5, 2, seed=0)
    c = validate.validation_runs(stage, params, 5, 2, seed=1)
    assert [r["value"] for r in a] == [r["value"] for r in b]
    assert [r["value"] for r in a] != [r["value"] for r in c]
    assert len(a) == 2 + 6 * 5
    bench = run_definitions(stage, params, 0)
    grid = {(r.criterion, round(r.value, 12)) for r in bench if r.criterion != "perturbation"}
    ours = {(r["family"], round(r["value"], 12)) for r in a if r["family"] not in ("performance", "perturbation")}
    assert not grid & ours  # continuous levels: none on the benchmark's grid
    # the validation pulses are not the benchmark's pulse profiles
    bp = [r.disturbances.pulses.profile for r in bench if r.criterion == "perturbation"]
    vp = [r["dist"].pulses.profile for r in a if r["family"] == "perturbation"]
    assert not any(np.array_equal(x, y) for x in vp for y in bp)
    # the performance runs use perturbed plants, not the nominal one
    assert all(r["params"] != params for r in a if r["family"] == "performance")


def test_perf_spread_scales_the_performance_plants():
    """--perf-spread s: the performance runs' factors lie in [1 - s, 1 + s]; s = 0.03 is the historical
    U(0.97, 1.03) draw bit for bit; the robustness runs do not depend on it."""
    stage = load_stage("v2")
    params = stage.robot_parameters("acrobot")
    old = validate.validation_runs(stage, params, 2, 20, seed=3)
    g = validate._rng(3, 100, 4)
    f = g.uniform(0.97, 1.03, 6)
    assert old[4]["params"].m1 == params.m1 * f[0] and old[4]["params"].I2 == params.I2 * f[5]
    for s in (0.01, 0.003):
        new = validate.validation_runs(stage, params, 2, 20, seed=3, perf_spread=s)
        ratio = np.array([[r["params"].m1 / params.m1, r["params"].I2 / params.I2] for r in new[:20]])
        assert np.all(np.abs(ratio - 1.0) <= s + 1e-15) and np.abs(ratio - 1.0).max() > 0.5 * s
        assert [r["value"] for r in new[20:]] == [r["value"] for r in old[20:]]
    zero = validate.validation_runs(stage, params, 2, 3, seed=3, perf_spread=0.0)
    assert all(r["params"] == params for r in zero[:3])


def test_every_option_sees_the_same_noise_draws():
    """The runs' noise generators are copied per evaluation: a grid row does not depend on the rows before it."""
    from controllers.registry import make_controller

    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    runs = validate.validation_runs(stage, params, 3, 1, seed=0)
    make = lambda: make_controller("mcpilco", "pendubot")
    first = validate.evaluate(make, runs, stage)
    assert validate.evaluate(make, runs, stage) == first
    # the performance run swings up: success 1, and the quality (mean over successes) is then the mean score
    assert first["perf_success"] == 1.0 and first["perf_quality"] == first["perf"] > 0.0



def test_performance_runs_alone():
    """n 0: only performance runs; their row is the one they have among robustness runs, the families NaN."""
    from controllers.registry import make_controller

    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    make = lambda: make_controller("mcpilco", "pendubot")
    alone = validate.evaluate(make, validate.validation_runs(stage, params, 0, 2, seed=0), stage)
    mixed = validate.evaluate(make, validate.validation_runs(stage, params, 1, 2, seed=0), stage)
    assert alone["perf"] == mixed["perf"] > 0.0 and alone["perf_success"] == mixed["perf_success"]
    assert all(np.isnan(alone[f]) for f in validate.FAMILIES) and np.isnan(alone["avg"])

def test_validate_cli_bad_input_exits_2(capsys):
    assert validate.main(["--robot", "pendubot", "--n", "0"]) == 2
    assert "error:" in capsys.readouterr().err
    assert validate.main(["--robot", "pendubot", "--rho-factors", "a,b"]) == 2
    assert validate.main(["--robot", "pendubot", "--rate-limits", "-1"]) == 2
    assert validate.main(["--robot", "pendubot", "--lqr-steps", "x"]) == 2
    assert validate.main(["--robot", "pendubot", "--lqr-Rs", "0"]) == 2
    assert validate.main(["--robot", "pendubot", "--lqr-Qs", "1,1,1"]) == 2
    assert "--lqr-Qs" in capsys.readouterr().err
    assert validate.main(["--robot", "pendubot", "--lqr-Qs", "none;1,1,-1,1"]) == 2
    assert validate.main(["--robot", "pendubot", "--lqr-Qs", "1,a,1,1"]) == 2
    assert validate.main(["--robot", "pendubot", "--recovery-afters", "2"]) == 2  # no --recovery-policy
    assert "--recovery-policy" in capsys.readouterr().err
    assert validate.main(["--robot", "pendubot", "--recovery-policy", "/nonexistent.npz",
                          "--recovery-afters", "2"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert validate.main(["--robot", "pendubot", "--hold-modes", "zoh,foh"]) == 2
    assert validate.main(["--robot", "pendubot", "--perf-spread", "-0.01"]) == 2
    assert "--perf-spread" in capsys.readouterr().err


def test_train_cli_bad_init_exits_2(tmp_path, capsys, torch_globals):
    from controllers.mcpilco import train

    with pytest.raises(SystemExit) as exc:
        train.main(["--robot", "pendubot", "--init", str(tmp_path / "missing.npz"), "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        train.main(["--robot", "pendubot", "--variant", "fast"])
    assert exc.value.code == 2


def test_hold_modes_grid_rows_are_paired(tmp_path):
    """--hold-modes none,zoh,ramp: three rows on the same runs; zoh equals the policy json's default (a policy
    without hold_mode), the ramp differs."""
    import json

    out = tmp_path / "v.json"
    assert validate.main(["--robot", "pendubot", "--n", "2", "--n-perf", "2", "--rho-factors", "4", "--holds", "10",
                          "--hold-modes", "none,zoh,ramp", "--out", str(out)]) == 0
    table = json.loads(out.read_text())["table"]
    assert [r["hold_mode"] for r in table] == [None, "zoh", "ramp"]
    keys = ("perf", *validate.FAMILIES)
    assert {k: table[0][k] for k in keys} == {k: table[1][k] for k in keys}
    assert table[2]["perf"] != table[1]["perf"]


def test_lqr_q_grid_rows(tmp_path):
    """--lqr-Qs none;<lqr.yml's diagonal>;<another>: 'none' and lqr.yml's Q given explicitly are the same
    stabiliser (same rows, bit for bit); another Q is another stabiliser with its own computed ROA."""
    import json

    from controllers.registry import controller_config

    q = controller_config("lqr", "pendubot")["Q"]
    other = [q[0], q[1], q[2] / 2, q[3] / 2]
    out = tmp_path / "v.json"
    grid = ";".join(["none", ",".join(map(str, q)), ",".join(map(str, other))])
    assert validate.main(["--robot", "pendubot", "--n", "2", "--n-perf", "2", "--rho-factors", "4", "--holds", "10",
                          "--lqr-Qs", grid, "--out", str(out)]) == 0
    table = json.loads(out.read_text())["table"]
    assert [r["lqr_Q"] for r in table] == [None, q, other]
    keys = ("perf", *validate.FAMILIES)
    assert {k: table[0][k] for k in keys} == {k: table[1][k] for k in keys}
    assert {k: table[2][k] for k in keys} != {k: table[1][k] for k in keys}


def test_no_lqr_rows_run_the_recovery_grid_with_a_recovery_policy(tmp_path):
    """--no-lqr-too with --recovery-policy: the policy-only rows try every recovery option (none: no recovery
    policy at all); without --recovery-policy they keep the deployed recovery options (keys absent)."""
    import json

    from controllers.mcpilco.deployment.deploy import POLICY_DIR

    rec = POLICY_DIR / "pendubot" / "mcpilco_global" / "policy.npz"
    out = tmp_path / "v.json"
    assert validate.main(["--robot", "pendubot", "--n", "1", "--n-perf", "1", "--rho-factors", "4", "--holds", "10",
                          "--recovery-policy", str(rec), "--recovery-afters", "none,1.5", "--no-lqr-too",
                          "--out", str(out)]) == 0
    table = json.loads(out.read_text())["table"]
    no_lqr = [r for r in table if not r["use_lqr"]]
    assert [(r["recovery_after"], r["recovery_policy"]) for r in no_lqr] == [(None, None), (1.5, str(rec.resolve()))]
    assert [r["recovery_after"] for r in table if r["use_lqr"]] == [None, 1.5]
    assert validate.main(["--robot", "pendubot", "--n", "1", "--n-perf", "1", "--rho-factors", "4", "--holds", "10",
                          "--no-lqr-too", "--out", str(out)]) == 0
    no_lqr = [r for r in json.loads(out.read_text())["table"] if not r["use_lqr"]]
    assert len(no_lqr) == 1 and "recovery_after" not in no_lqr[0]
