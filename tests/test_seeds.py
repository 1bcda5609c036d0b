"""Seeds as an axis: several seeds give, per seed, exactly what single-seed runs give, and the deterministic sweeps
are simulated once for all of them."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scoring
from scoring.api import parse_seeds
from scoring.robustness import DETERMINISTIC, SHARED, run_definitions
from scoring.runner import build_jobs, rows_to_csv
from simulator.common import HarnessError
from simulator.stage import load_stage
from tests.cli import assert_one_line_error, cli
from tests.small_stage import small_stage_file


def test_seed_lists_parse_and_bad_ones_are_one_line_errors():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,3,7") == [0, 3, 7]
    assert parse_seeds("5,0-2") == [5, 0, 1, 2]
    for bad in ("3-1", "a", "1,1", "-2", ""):
        with pytest.raises(HarnessError):
            parse_seeds(bad)
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--seeds", "3-1"), "--seeds")
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--seed", "1", "--seeds", "0-2"),
                          "not both")


def test_deterministic_run_definitions_do_not_depend_on_the_seed():
    stage = load_stage("v2")
    p = stage.robot_parameters("pendubot")
    a, b = run_definitions(stage, p, 0), run_definitions(stage, p, 12345)
    det = [(x, y) for x, y in zip(a, b) if x.criterion in DETERMINISTIC]
    assert len(det) == 210 + 21 + 21
    assert all((x.params, x.disturbances, x.value) == (y.params, y.disturbances, y.value) for x, y in det)
    # the stochastic ones do (perturbation profiles are drawn from the seed)
    pert = [(x, y) for x, y in zip(a, b) if x.criterion == "perturbation"]
    assert not all(np.array_equal(x.disturbances.pulses.profile, y.disturbances.pulses.profile) for x, y in pert)
    jobs = build_jobs(stage, p, [0, 1, 2])
    assert len(jobs) == 252 + 3 * 470
    assert sum(j.label.startswith(SHARED) for j in jobs) == 252


def test_seeds_0_4_give_the_single_seed_values_byte_for_byte_and_run_the_deterministic_sweeps_once(
        tmp_path, monkeypatch):
    stage = str(small_stage_file(tmp_path))
    simulated: list[str] = []  # the criterion of every run actually simulated, counted where it is simulated
    from scoring import runner

    real_chunk = runner.simulate_chunk

    def counting_chunk(controller, runs, stage_, seed=None, progress=None):
        simulated.extend(j.run.criterion for j in runs)
        return real_chunk(controller, runs, stage_, seed, progress)

    monkeypatch.setattr(runner, "simulate_chunk", counting_chunk)
    multi = scoring.evaluate("mcpilco", "pendubot", stage=stage, seeds="0-4", jobs=1, progress=False,
                             out=tmp_path / "multi", plots=False)
    n_det = sum(c in DETERMINISTIC for c in simulated)
    n_sto = len(simulated) - n_det
    assert n_det == 3 * 10 + 3 + 3  # once, not five times
    assert n_sto == 5 * (2 * 3 * 4 + 4)
    assert multi.simulated == len(simulated)
    singles = {}
    for s in range(5):
        simulated.clear()
        singles[s] = scoring.evaluate("mcpilco", "pendubot", stage=stage, seeds=[s], jobs=1, progress=False,
                                      out=tmp_path / f"single{s}", plots=False)
        assert len(simulated) == 3 * 10 + 3 + 3 + 2 * 3 * 4 + 4
    on_disk = json.loads((tmp_path / "multi" / "scores.json").read_text())
    assert on_disk["seeds"] == [0, 1, 2, 3, 4]
    for s in range(5):
        single = json.loads((tmp_path / f"single{s}" / "scores.json").read_text())
        assert "per_seed" not in single and single["seeds"] == [s]
        assert json.dumps(on_disk["per_seed"][str(s)]) == json.dumps(single["robustness"])
        assert on_disk["performance"] == single["performance"]
        # the runs themselves: the seed's rows of the several-seed file are the single run's rows
        own = [r for r in multi.rows if r["seed"].split("/", 1)[0] in (str(s), SHARED)]
        own.sort(key=lambda r: r["run"])
        relabelled = [dict(r, seed=r["seed"].replace(SHARED, str(s), 1)) for r in own]
        assert rows_to_csv(relabelled) == rows_to_csv(singles[s].rows)
    values = [singles[s].robustness["overall"] for s in range(5)]
    assert on_disk["mean"]["overall"] == float(np.mean(values))
    assert on_disk["std"]["overall"] == float(np.std(values, ddof=1))
    assert on_disk["min"]["overall"] == min(values) and on_disk["max"]["overall"] == max(values)
    assert on_disk["robustness"] == on_disk["mean"]
    # the shared deterministic rows are written once, with a seed label that says so
    csv_lines = (tmp_path / "multi" / "robustness_runs.csv").read_text().splitlines()[1:]
    shared = [line for line in csv_lines if f",{SHARED}/" in line]
    assert len(shared) == 36 and len(csv_lines) == 36 + 5 * 28


def test_cli_seeds_writes_the_same_files_as_the_api_and_error_bars(tmp_path):
    stage = str(small_stage_file(tmp_path, reps=2, profiles=2))
    proc = cli("--controller", "mcpilco", "--robot", "pendubot", "--stage", stage, "--seeds", "0,3", "--jobs", "1",
               "--out", str(tmp_path / "cli"), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "over 2 seeds" in proc.stdout and "simulated" in proc.stdout
    ev = scoring.evaluate("mcpilco", "pendubot", stage=stage, seeds=(0, 3), jobs=1, progress=False)
    assert (tmp_path / "cli" / "scores.json").read_text() == ev.to_json()
    assert (tmp_path / "cli" / "robustness_runs.csv").read_text() == rows_to_csv(ev.rows)
    assert (tmp_path / "cli" / "score_plot.png").stat().st_size > 1000
    ev.save(tmp_path / "saved", plots=False)  # Evaluation.save writes the CLI's files
    for name in ("scores.json", "robustness_runs.csv", "trajectory.csv"):
        assert (tmp_path / "saved" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    assert list(ev.runs.columns)[:6] == ["run", "criterion", "parameter", "value", "repetition", "seed"]
    assert len(ev.runs) == len(ev.rows)
    assert set(ev.per_seed) == {0, 3}
