"""Conformance cannot vanish quietly: without the data the tests skip with the reason shown (``-rs``), and under
``DPBENCH_REQUIRE_CONFORMANCE`` (set by ``.ci/run``) they fail."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conformance import ENV_DIR, ENV_REQUIRED, ROOT


def run_pytest(tmp_path, **env):
    e = {k: v for k, v in os.environ.items() if k not in (ENV_DIR, ENV_REQUIRED)}
    e.update({ENV_DIR: str(tmp_path / "no_conformance"), **env})
    # the simulator's open-loop conformance test and the tvlqr test's published trajectory (an explicit skip now)
    tests = ["tests/test_simulator.py::test_open_loop_sine_matches_reference",
             "tests/test_tvlqr.py::test_reference_swingup_switch_time_and_published_trajectory"]
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *tests], capture_output=True,
                          text=True, cwd=ROOT, env=e, check=False, timeout=300)


def test_missing_conformance_skips_with_reason(tmp_path):
    proc = run_pytest(tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert "3 skipped" in proc.stdout and "SKIPPED" in proc.stdout
    assert f"conformance data not found at {tmp_path / 'no_conformance'}" in proc.stdout


def test_missing_conformance_fails_when_required(tmp_path):
    proc = run_pytest(tmp_path, **{ENV_REQUIRED: "1"})
    assert proc.returncode == 1, proc.stdout[-2000:]
    assert "3 errors" in proc.stdout and "missing conformance data is a failure" in proc.stdout  # fixtures fail


def test_ci_requires_conformance_and_shows_skip_reasons():
    assert f"export {ENV_REQUIRED}=1" in (ROOT / ".ci" / "run").read_text()
    assert '"-q -rs"' in (ROOT / "pyproject.toml").read_text()
