"""Running the real ``python -m scoring.run`` in a subprocess, and what its outcome must look like."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
SCORE_KEYS = {"robot", "controller", "stage", "kind", "seeds", "performance", "robustness", "average"}


def env() -> dict[str, str]:
    e = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1",
             MPLBACKEND="Agg")
    e.pop("DPBENCH_DEBUG", None)
    return e


def cli(*args: str, timeout: float = 300, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scoring.run", *args], capture_output=True, text=True, cwd=cwd,
                          env=env(), timeout=timeout, check=False)


def popen(*args: str, cwd: Path = ROOT) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "scoring.run", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=env())


def sigint_state() -> str:
    """This (test) process's SIGINT disposition and blocked signals, for assertion messages."""
    return f"test process: SIGINT {signal.getsignal(signal.SIGINT)!r}, blocked {signal.pthread_sigmask(signal.SIG_BLOCK, [])}"


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """Exit status 2, no traceback, one line on stderr naming the problem (each fragment in it)."""
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], err[-2000:])
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert "error" in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    return err


def assert_complete(proc: subprocess.CompletedProcess, out: Path, criteria: str = "all") -> dict:
    """Exit status 0 and a complete scores.json (and 722 robustness rows where robustness was asked for)."""
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    scores = json.loads((out / "scores.json").read_text())
    assert SCORE_KEYS <= set(scores)
    if criteria in ("all", "performance"):
        assert set(scores["performance"]) >= {"swingup_success", "realai_score"}
    if criteria in ("all", "robustness"):
        assert len(scores["robustness"]) == 7 and len(read_rows(out)) == 722
    if criteria == "all":
        assert scores["average"] is not None
    return scores


def read_rows(out: Path) -> list[dict[str, str]]:
    with open(out / "robustness_runs.csv") as fh:
        return list(csv.DictReader(fh))
