"""Bad input to the real CLI (subprocess): a one-line error and exit status 2 before any work; --set options;
trajectory files at the edges."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import yaml

from simulator.stage import load_stage
from simulator.trajectory import CSV_COLUMNS
from tests.cli import FIXTURES, assert_complete, assert_one_line_error, cli

QUICK = ("--no-plots", "--quiet")
PERF = ("--criteria", "performance", *QUICK)


def params_file(tmp_path, robot="pendubot", **changes):
    data = load_stage("v2").robot_parameters(robot).to_dict() | changes
    path = tmp_path / f"params_{robot}.yml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_out_is_a_file_or_not_writable(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--out", str(afile), *PERF),
                          "exists and is not a folder")
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--out", str(afile / "sub"), *PERF),
                          "cannot write there")
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--out", "/proc/dpbench_out", *PERF),
                          "cannot write there")
    assert afile.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_out_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--out", str(folder), *PERF),
                          "cannot write there")


def test_params_not_utf8_or_lqr_unsolvable_or_other_robot(tmp_path):
    latin = tmp_path / "latin.yml"
    latin.write_bytes("m1: 0.6 # \u00e9".encode("latin-1"))
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--params", str(latin), "--out",
                              str(tmp_path / "o"), *PERF), "not a UTF-8 text file")
    big = params_file(tmp_path, m1=1e300, I1=1e300)  # physical (I1 >= m1 r1^2), yet no LQR solution
    err = assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--params", str(big), "--out",
                                    str(tmp_path / "o"), *PERF), "cannot be built", "LQR")
    assert "Warning" not in err
    # the same plant under a controller without an LQR: it diverges, a failed run and no numpy warnings
    proc = cli("--controller", f"{FIXTURES / 'zero_batch.py'}:CONTROLLER", "--robot", "pendubot", "--params",
               str(big), "--out", str(tmp_path / "z"), *PERF)
    assert_complete(proc, tmp_path / "z", "performance")
    assert "Warning" not in proc.stderr, proc.stderr
    pendubot = params_file(tmp_path)
    assert_one_line_error(cli("--controller", "lqr", "--robot", "acrobot", "--params", str(pendubot), "--out",
                              str(tmp_path / "o"), *PERF), "make a pendubot, not an acrobot")
    assert not (tmp_path / "o" / "scores.json").exists()


def write_policy(path, **changes):
    arrays = {"log_lengthscales": np.zeros(6), "centers": np.zeros((4, 6)), "linear_weights": np.zeros(4)}
    np.savez(path, **(arrays | changes))
    return path


@pytest.mark.parametrize("case", ["truncated", "empty", "json_list", "n_basis_text", "string_array",
                                  "complex_array"])
def test_corrupt_policy_files(tmp_path, case):
    path = write_policy(tmp_path / "policy.npz")
    if case == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "json_list":
        path.with_suffix(".json").write_text("[1, 2]")
    elif case == "n_basis_text":
        path.with_suffix(".json").write_text('{"n_basis": "four"}')
    elif case == "string_array":
        write_policy(path, centers=np.full((4, 6), "a"))
    else:
        write_policy(path, linear_weights=np.zeros(4) + 1j)
    expect = {"truncated": "not a readable npz", "empty": "is empty", "json_list": "must be a json object",
              "n_basis_text": "n_basis must be an integer", "string_array": "centers is not numeric",
              "complex_array": "linear_weights has complex values"}[case]
    proc = cli("--controller", "mcpilco", "--robot", "pendubot", "--set", f"policy={path}", "--out",
               str(tmp_path / "o"), *PERF)
    assert_one_line_error(proc, expect)


def test_set_overrides_options_with_their_declared_types(tmp_path):
    policy = write_policy(tmp_path / "my_policy.npz")
    out = tmp_path / "o"
    proc = cli("--controller", "mcpilco", "--robot", "pendubot", "--set", f"policy={policy}", "--set", "rho_factor=1",
               "--set", "use_lqr=false", "--set", "recovery_policy=null", "--out", str(out), *PERF)
    scores = assert_complete(proc, out, "performance")
    assert scores["set"] == {"policy": str(policy.resolve()), "rho_factor": 1.0, "use_lqr": False,
                             "recovery_policy": None}
    # the zero policy without LQR (and without the deployed recovery policy) applies zero torque: the pendulum
    # never moves
    assert scores["performance"]["energy"] == 0.0
    # no --out: the default results/<robot>/<controller> (its lock taken before these errors), under tmp_path, not
    # the checkout's results/ that other tests (pytest -n) and users share
    assert_one_line_error(cli("--controller", "mcpilco", "--robot", "pendubot", "--set", "rho_fator=1", *PERF,
                              cwd=tmp_path), "unknown option", "rho_factor")
    assert_one_line_error(cli("--controller", "mcpilco", "--robot", "pendubot", "--set", "rho_factor=big", *PERF,
                              cwd=tmp_path), "rho_factor", "expected float")
    assert_one_line_error(cli("--controller", "mcpilco", "--robot", "pendubot", "--set", "policy=nowhere.npz", *PERF,
                              cwd=tmp_path), "does not exist")
    assert_one_line_error(cli("--controller", "mcpilco", "--robot", "pendubot", "--set", "brake_head_gate=1.5", *PERF,
                              cwd=tmp_path), "brake_head_gate must be in (0, 1]")
    assert_one_line_error(cli("--controller", "mcpilco", "--robot", "acrobot", "--set", "balance_head_level=-2", *PERF,
                              cwd=tmp_path), "balance_head_level must be a positive number")
    assert_one_line_error(cli("--controller", "tvlqr", "--robot", "pendubot", "--set", "num_break", *PERF,
                              cwd=tmp_path), "KEY=VALUE")


def trajectory_csv(path, t_end=10.0, rows=None):
    T = np.arange(0.0, t_end - 1e-9, 0.002)
    table = np.column_stack([T, np.zeros((len(T), 6))])
    if rows is not None:
        table = rows(table)
    np.savetxt(path, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="")
    return path


def test_trajectory_files_at_the_edges(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    header = tmp_path / "header.csv"
    header.write_text(",".join(CSV_COLUMNS) + "\n")
    for path, expect in ((empty, "empty file"), (header, "no data rows")):
        err = assert_one_line_error(cli("--trajectory", str(path), "--robot", "pendubot"), expect)
        assert "Warning" not in err
    flat = trajectory_csv(tmp_path / "flat.csv", rows=lambda t: np.vstack([t[:10], t[9:]]))
    assert_one_line_error(cli("--trajectory", str(flat), "--robot", "pendubot"), "time column does not increase")
    short = trajectory_csv(tmp_path / "short.csv", t_end=5.0)
    proc = cli("--trajectory", str(short), "--robot", "pendubot")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    assert "warning" in proc.stderr and "before the stage's 10 s" in proc.stderr
    perf = json.loads(proc.stdout)
    assert perf["swingup_success"] == 0 and perf["realai_score"] == 0.0
