"""Property-based tests (hypothesis) of the CLI, ``scoring.run.main(argv)`` called in process, over generated
parameter files, trajectory CSVs, flag combinations and controller outputs (a few also as subprocesses):
never a traceback; exit status 0 with complete outputs, or 2 with one line naming the problem.

Runs use a tiny copy of stage v2 (25 steps, 9 robustness runs) so that hundreds of examples fit in a minute.
Profiles: ``DPBENCH_HYPOTHESIS_PROFILE=ci`` (set by .ci/run) runs 200 examples per strategy, derandomised;
the default ``dev`` profile runs 25.
"""

from __future__ import annotations

import copy
import io
import itertools
import json
import math
import os
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scoring.run import PERF_KEYS, main
from simulator.parameters import KEYS
from simulator.stage import load_stage
from simulator.trajectory import CSV_COLUMNS
from tests.cli import FIXTURES, SCORE_KEYS, cli

settings.register_profile("ci", max_examples=200, deadline=None, derandomize=True, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("dev", max_examples=25, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("DPBENCH_HYPOTHESIS_PROFILE", "dev"))

_counter = itertools.count()


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A folder for the examples' files, with the tiny stage and a valid trajectory and parameter file."""
    folder = tmp_path_factory.mktemp("properties")
    raw = copy.deepcopy(load_stage("v2").raw)
    raw["name"], raw["t_final"] = "tiny", 0.05
    rob = raw["robustness"]
    rob["model"]["parameters"] = rob["model"]["parameters"][:2]
    rob["model"]["n_values"] = 1
    for key in ("measurement_noise", "torque_noise"):
        rob[key].update(n=2, repetitions=1)
    rob["responsiveness"]["n"] = rob["delay"]["n"] = rob["perturbation"]["n_profiles"] = 1
    (folder / "tiny.yml").write_text(yaml.safe_dump(raw))
    T = np.arange(25) * 0.002
    table = np.column_stack([T, np.zeros((25, 6))])
    np.savetxt(folder / "traj.csv", table, delimiter=",", header=",".join(CSV_COLUMNS), comments="")
    load_stage("v2").robot_parameters("pendubot").save(folder / "pendubot.yml")
    return folder


def fresh(work: Path, name: str) -> Path:
    return work / f"{next(_counter):05d}_{name}"


def run_main(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def check(rc: int, stdout: str, stderr: str, out: Path | None = None, criteria: str = "all",
          trajectory: bool = False) -> None:
    """The promise: 0 with complete outputs (3 when the nominal run failed in the controller), or 2 with one line;
    never a traceback."""
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr
    assert rc in (0, 2, 3), (rc, stderr)
    if rc == 2:
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0], stderr
        return
    if rc == 3:
        assert "the nominal run failed" in stderr and "--allow-failure" in stderr, stderr
    if trajectory:
        perf = json.loads(stdout)
        assert set(perf) == set(PERF_KEYS)
        return
    scores = json.loads((out / "scores.json").read_text())
    assert SCORE_KEYS <= set(scores)
    if criteria in ("all", "performance"):
        assert set(scores["performance"]) == set(PERF_KEYS)
        # the trajectory, unless the nominal run's worker died twice (then there is none to write)
        assert (out / "trajectory.csv").is_file() or scores["nominal_failure"].startswith("worker died")
    if criteria in ("all", "robustness"):
        assert len(scores["robustness"]) == 7
        rows = (out / "robustness_runs.csv").read_text().strip().splitlines()
        assert len(rows) == 1 + 9  # tiny stage: 2 model, 2 + 2 noise, 1 responsiveness, 1 delay, 1 pulse runs
    if criteria == "all":
        assert scores["average"] is not None


# ------------------------------------------------------------------------------------------------ parameter files
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2.0, max_value=2.0),
    st.sampled_from([0, 0.0, -1, 1e300, -1e300, 1e-300, 6, 6.0]),
    st.integers(min_value=-10, max_value=10),
)
ODD_VALUES = st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.lists(st.integers(), max_size=2))


@st.composite
def parameter_documents(draw) -> bytes:
    robot = draw(st.sampled_from(["pendubot", "acrobot"]))
    data: object = load_stage("v2").robot_parameters(robot).to_dict()
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=4, unique=True)):
        data[key] = draw(NUMBERS | ODD_VALUES)
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=2, unique=True)):
        data.pop(key, None)
    if draw(st.booleans()) and draw(st.booleans()):
        data[draw(st.text(min_size=1, max_size=5))] = 1.0
    kind = draw(st.sampled_from(["yaml", "yaml", "yaml", "list", "text", "bytes", "empty"]))
    if kind == "list":
        data = list(data.values())
    if kind == "text":
        return draw(st.text(max_size=40)).encode()
    if kind == "bytes":
        return draw(st.binary(max_size=40))
    if kind == "empty":
        return b""
    return yaml.safe_dump(data, allow_unicode=True).encode()


@given(doc=parameter_documents(), robot=st.sampled_from(["pendubot", "acrobot"]),
       controller=st.sampled_from([None, "lqr"]))
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_parameter_files(work, doc, robot, controller):
    path = fresh(work, "params.yml")
    path.write_bytes(doc)
    tiny = str(work / "tiny.yml")
    if controller is None:
        rc, so, se = run_main(["--trajectory", str(work / "traj.csv"), "--robot", robot, "--params", str(path),
                               "--stage", tiny])
        check(rc, so, se, trajectory=True)
    else:
        out = fresh(work, "out")
        rc, so, se = run_main(["--controller", controller, "--robot", robot, "--params", str(path), "--stage", tiny,
                               "--criteria", "performance", "--out", str(out), "--no-plots", "--quiet"])
        check(rc, so, se, out, "performance")


# ------------------------------------------------------------------------------------------------ trajectory CSVs
@st.composite
def trajectory_documents(draw) -> bytes:
    columns = list(CSV_COLUMNS)
    if draw(st.integers(0, 4)) == 0:
        columns = draw(st.permutations(columns))
    if draw(st.integers(0, 4)) == 0:
        columns = columns[: draw(st.integers(0, len(columns)))]
    if draw(st.integers(0, 5)) == 0:
        columns = [*columns, "extra"]
    n = draw(st.integers(0, 40))
    dt = draw(st.sampled_from([0.002, 0.002, 0.002, 0.0, -0.002, 0.01]))
    T = np.arange(n) * dt
    body = np.zeros((n, len(columns)))
    if "time" in columns:
        body[:, columns.index("time")] = T
    for _ in range(draw(st.integers(0, 3))):
        if n and columns:
            body[draw(st.integers(0, n - 1)), draw(st.integers(0, len(columns) - 1))] = draw(NUMBERS.filter(
                lambda v: isinstance(v, float)))
    lines = [",".join(columns)] + [",".join(repr(float(v)) for v in row) for row in body]
    if draw(st.integers(0, 6)) == 0 and n:
        lines[draw(st.integers(1, n))] = draw(st.text(max_size=12).filter(lambda s: "\n" not in s and "\r" not in s))
    text = "\n".join(lines) + ("\n" if draw(st.booleans()) else "")
    if draw(st.integers(0, 8)) == 0:
        return draw(st.binary(max_size=30)) + text.encode()
    if draw(st.integers(0, 10)) == 0:
        return b""
    return text.encode()


@given(doc=trajectory_documents(), robot=st.sampled_from(["pendubot", "acrobot"]))
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_trajectory_files(work, doc, robot):
    path = fresh(work, "traj.csv")
    path.write_bytes(doc)
    rc, so, se = run_main(["--trajectory", str(path), "--robot", robot, "--stage", str(work / "tiny.yml")])
    check(rc, so, se, trajectory=True)
    if rc == 0:
        assert all(v is None or math.isfinite(v) for v in json.loads(so).values())


# ------------------------------------------------------------------------------------------------ flag combinations
@st.composite
def flag_lists(draw, work: Path) -> tuple[list[str], Path, str]:
    out = fresh(work, "out")
    argv: list[str] = []
    mode = draw(st.sampled_from(["controller"] * 6 + ["trajectory", "both", "neither"]))
    controller = draw(st.sampled_from(["lqr", "lqr", "nope", f"{FIXTURES / 'zero_batch.py'}:CONTROLLER",
                                       f"{FIXTURES / 'zero_batch.py'}:MISSING", "missing.py:C",
                                       f"{FIXTURES / 'exit_at_import.py'}:CONTROLLER"]))
    if mode in ("controller", "both"):
        argv += ["--controller", controller]
    if mode in ("trajectory", "both"):
        argv += ["--trajectory", draw(st.sampled_from([str(work / "traj.csv"), str(work / "none.csv")]))]
    robot = draw(st.sampled_from(["pendubot", "acrobot", "acrobot", "cartpole", None]))
    if robot is not None:
        argv += ["--robot", robot]
    criteria = draw(st.sampled_from(["all", "performance", "robustness", "bogus", None]))
    if criteria is not None:
        argv += ["--criteria", criteria]
    argv += ["--stage", draw(st.sampled_from([str(work / "tiny.yml")] * 5 + ["v9", str(work / "nostage.yml")]))]
    for flag, values in (("--seed", ["0", "7", "-1", "x", "1e3"]), ("--jobs", ["0", "1", "2", "-3", "two"]),
                         ("--params", [str(work / "pendubot.yml"), str(work / "absent.yml")])):
        if draw(st.booleans()):
            argv += [flag, draw(st.sampled_from(values))]
    for _ in range(draw(st.integers(0, 2))):
        argv += ["--set", draw(st.sampled_from(["failure_value=0.5", "cost_to_go_cut=10", "Q=1,1,1,1", "R=[1, 1]",
                                                "goal=x", "unknown=1", "failure_value", "cost_to_go_cut=null"]))]
    out_kind = draw(st.sampled_from(["new", "new", "new", "file", "under_file"]))
    if out_kind != "new":
        afile = fresh(work, "afile")
        afile.write_text("not a folder")
        out = afile if out_kind == "file" else afile / "sub"
    argv += ["--out", str(out), "--no-plots", "--quiet"]
    if draw(st.integers(0, 20)) == 0:
        argv.append(draw(st.sampled_from(["--bogus", "extra", "--robot"])))
    return argv, out, criteria or "all"


@given(data=st.data())
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_flag_combinations(work, data):
    argv, out, criteria = data.draw(flag_lists(work))
    rc, so, se = run_main(argv)
    check(rc, so, se, out, criteria, trajectory="--trajectory" in argv)


@given(data=st.data())
@settings(max_examples=4, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_flag_combinations_as_subprocesses(work, data):
    argv, out, criteria = data.draw(flag_lists(work))
    proc = cli(*argv, timeout=120)
    check(proc.returncode, proc.stdout, proc.stderr, out, criteria, trajectory="--trajectory" in argv)


# ------------------------------------------------------------------------------------------------ controller outputs
ACTIONS = ["ok", "nan", "inf", "shape3", "scalar", "none", "text", "list", "int", "raise", "exit", "kill",
           "value:1e308", "value:-7.5", "value:3"]


@st.composite
def controller_files(draw, work: Path) -> Path:
    kind = draw(st.sampled_from(["plain", "batch", "factory"]))
    script = draw(st.dictionaries(st.integers(-1, 30), st.sampled_from(ACTIONS), max_size=4))
    path = fresh(work, "ctl.py")
    path.write_text(f"from tests.fixtures.scripted_controller import make\n\n"
                    f"CONTROLLER = make({kind!r}, {script!r})\n")
    return path


@given(data=st.data(), robot=st.sampled_from(["pendubot", "acrobot"]), jobs=st.sampled_from(["1", "2"]),
       criteria=st.sampled_from(["all", "all", "performance", "robustness"]))
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_controller_outputs(work, data, robot, jobs, criteria):
    path = data.draw(controller_files(work))
    out = fresh(work, "out")
    rc, so, se = run_main(["--controller", f"{path}:CONTROLLER", "--robot", robot, "--stage", str(work / "tiny.yml"),
                           "--jobs", jobs, "--criteria", criteria, "--out", str(out), "--no-plots", "--quiet",
                           "--allow-failure"])
    # notes about retried workers and the controller's faults go to stderr on success; an error is one line
    check(rc, so, "" if rc == 0 else se, out, criteria)
    assert "Traceback" not in se
    assert rc == 0  # every scripted fault is a controller fault: runs fail, the benchmark completes
