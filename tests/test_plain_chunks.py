"""A plain (unbatched) controller behind the trust boundary: its process checks a step's answers together when they
are all float arrays and one by one otherwise (the same faults either way), and its benchmark is split into equal
chunks (its cost is the same per run), with the same rows as the criteria's chunks give (docs/speed.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.sandbox_child import Server
from scoring.chunks import chunks
from scoring.jobs import build_jobs
from scoring.runner import Benchmark
from simulator.stage import load_stage
from tests.small_stage import small_stage_file


class RowDependent:
    """Row i's answer is decided by x[0] == i: a float array, a list, a bool array, a raise, float32, a wrong
    shape, an int array."""

    def get_control(self, t, x):
        kind = int(x[0])
        if kind == 0:
            return np.array([0.25 * t, -1.0])
        if kind == 1:
            return [0.5, 0.125]
        if kind == 2:
            return np.array([True, False])
        if kind == 3:
            raise ValueError("row three")
        if kind == 4:
            return np.array([0.5, 0.25], dtype=np.float32)
        if kind == 5:
            return np.zeros(3)
        return np.array([2, 3])


def test_a_plain_step_fails_exactly_the_rows_with_bad_answers():
    server = Server(RowDependent(), Path("/nonexistent"))
    assert server.reset(7, False) == {}
    X = np.zeros((7, 4))
    X[:, 0] = np.arange(7)
    out, faults = server.step(2.0, X, None)
    assert sorted(faults) == [2, 3, 5]
    assert "torques of type bool" in faults[2] and "row three" in faults[3] and "shape (3,)" in faults[5]
    assert all(f.startswith("t=2.000 s: ") for f in faults.values())
    np.testing.assert_array_equal(out, [[0.5, -1.0], [0.5, 0.125], [0, 0], [0, 0], [0.5, 0.25], [0, 0], [2, 3]])
    out, faults = server.step(3.0, X, np.array([True, False, True, True, True, True, True]))  # failed rows rest
    assert faults == {}
    np.testing.assert_array_equal(out, [[0.75, -1.0], [0, 0], [0, 0], [0, 0], [0.5, 0.25], [0, 0], [2, 3]])


def test_all_float_answers_are_taken_as_they_are():
    class Copying:
        def get_control(self, t, x):
            return x[:2] * 2.0

    server = Server(Copying(), Path("/nonexistent"))
    server.reset(5, False)
    X = np.random.default_rng(3).normal(size=(5, 4))
    out, faults = server.step(0.0, X, None)
    assert faults == {}
    np.testing.assert_array_equal(out, X[:, :2] * 2.0)


def test_even_chunks_split_the_run_list_into_equal_consecutive_parts():
    stage = load_stage("v2")
    runs = build_jobs(stage, stage.robot_parameters("pendubot"), [0])
    assert [len(c) for c in chunks(runs)] == [210, 210, 210, 92]
    even = chunks(runs, even=True)
    assert [len(c) for c in even] == [180, 181, 180, 181]
    assert [i for c in even for i in c] == list(range(len(runs)))
    assert [len(c) for c in chunks(runs[:10], 4, even=True)] == [3, 3, 4]


CONTROLLERS = """import numpy as np

class PD:
    def get_control(self, t, x):
        return np.array([-0.3 * x[2] - 0.1 * x[0], 0.05 * x[3]])

class PDBatch:
    def reset_batch(self, n):
        pass

    def get_control_batch(self, t, X):
        return np.stack([-0.3 * X[:, 2] - 0.1 * X[:, 0], 0.05 * X[:, 3]], axis=1)

PLAIN = PD()
BATCH = PDBatch()
"""


def test_a_plain_file_controller_gets_equal_chunks_and_the_rows_of_the_criteria_chunks(tmp_path):
    """The same control law, plain and batched, in chunks of at most 8 runs on two workers: the plain one's
    chunks are equal (7 x 7-8 runs), the batched one's the criteria's; both give the same rows."""
    (tmp_path / "pd.py").write_text(CONTROLLERS)
    stage = load_stage(str(small_stage_file(tmp_path, reps=2, profiles=2)))
    params = stage.robot_parameters("pendubot")
    runs = build_jobs(stage, params, [0])
    assert [len(c) for c in chunks(runs, 8)] != [len(c) for c in chunks(runs, 8, even=True)]
    got = {}
    for name in ("PLAIN", "BATCH"):
        with Benchmark(f"{tmp_path / 'pd.py'}:{name}", "pendubot", params, stage, 0, jobs=2, progress_bar=False,
                       chunk_runs=8) as bench:
            bench.prepare()
            got[name] = (bench.even, bench.fingerprint()["chunks"], bench.robustness(tmp_path / f"ck_{name}"))
    assert got["PLAIN"][:2] == (True, [[c[0], c[-1]] for c in chunks(runs, 8, even=True)])
    assert got["BATCH"][:2] == (False, [[c[0], c[-1]] for c in chunks(runs, 8)])
    assert len(got["PLAIN"][2]) == len(runs) and got["PLAIN"][2] == got["BATCH"][2]
