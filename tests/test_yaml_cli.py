"""Hostile and careless YAML through the real CLI (``python -m scoring.run`` in a subprocess): a repeated key and
a "billion laughs" (nested aliases standing for 9**9 values) in a stage file's ``name`` and ``x0``, in ``--set
Q=`` and in ``--params`` end in a one-line error with exit status 2, no traceback. The child runs under an
address-space limit of 1 GiB and a time limit: expanding the value (5.7 GB and 51 s before the loader refused
aliases) fails the test instead of hanging it."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli import ROOT, assert_one_line_error, env

MEMORY_LIMIT = 1 << 30  # bytes of address space for the child (a complete lqr benchmark runs in it)
TIME_LIMIT = 120.0  # s: far above the ~2 s the CLI takes, far below what expanding the value takes


def laughs(levels: int = 9) -> str:
    """A flow sequence of nested anchored lists and, last, an alias of the deepest: 9**levels strings in all."""
    lists = [f"&l0 [{', '.join(['lol'] * 9)}]"]
    lists += [f"&l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels + 1)]
    return f"[{', '.join(lists)}, *l{levels}]"


def limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run_limited(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scoring.run", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env(), timeout=TIME_LIMIT, check=False, preexec_fn=limited)


def stage_text(change: str, value: str) -> str:
    """Stage v2's file with the line of key ``change`` replaced by ``change: value``."""
    lines = (ROOT / "simulator" / "stages" / "v2.yml").read_text().splitlines()
    at = [i for i, line in enumerate(lines) if line.startswith(f"{change}:")]
    assert len(at) == 1, change
    lines[at[0]] = f"{change}: {value}"
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("key", ["name", "x0"])
def test_a_billion_laughs_in_a_stage_file_is_a_one_line_error(tmp_path, key):
    path = tmp_path / "laughs.yml"
    path.write_text(stage_text(key, laughs()))
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--stage", str(path), "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, f"stage file {path}: not valid yaml (aliases are not allowed")
    assert not (tmp_path / "o").exists()


def test_a_billion_laughs_in_a_set_value_is_a_one_line_error(tmp_path):
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--set", f"Q={laughs()}",
                       "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, "--set Q: not valid yaml (aliases are not allowed")


def test_a_billion_laughs_in_a_parameter_file_is_a_one_line_error(tmp_path):
    path = tmp_path / "params.yml"
    path.write_text(f"m1: {laughs()}\n")
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--params", str(path), "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, f"{path}: not valid yaml (aliases are not allowed")


def test_a_repeated_key_in_a_stage_file_is_a_one_line_error(tmp_path):
    path = tmp_path / "twice.yml"
    path.write_text(stage_text("dt", "0.002") + "dt: 0.001\n")
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--stage", str(path), "--out", str(tmp_path / "o"))
    line = len(path.read_text().splitlines())
    assert_one_line_error(proc, f"stage file {path}: not valid yaml (repeated key 'dt' at line {line}, column 1)")


def test_a_repeated_key_in_a_parameter_file_or_a_set_value_is_a_one_line_error(tmp_path):
    path = tmp_path / "params.yml"
    path.write_text((ROOT / "simulator" / "data" / "design_C.1_model_1.0.yml").read_text() + "m1: 0.7\n")
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--params", str(path), "--out", str(tmp_path / "o"))
    assert_one_line_error(proc, f"{path}: not valid yaml (repeated key 'm1'")
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--set", "Q={a: 1, a: 2}", "--out",
                       str(tmp_path / "o"))
    assert_one_line_error(proc, "--set Q: not valid yaml (repeated key 'a' at line 1, column 8)")


def test_the_limits_leave_room_for_a_real_benchmark(tmp_path):
    """The memory limit does not fail the CLI by itself: a whole (nominal) run of the lqr fits in it."""
    proc = run_limited("--controller", "lqr", "--robot", "pendubot", "--criteria", "performance", "--out",
                       str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (Path(tmp_path) / "o" / "scores.json").is_file()
