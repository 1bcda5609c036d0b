"""The user guide's Python API example (docs/guide.md) runs as written and gives the scores.json the CLI gives."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.cli import ROOT, cli, env


def guide_example() -> str:
    text = (ROOT / "docs" / "guide.md").read_text()
    block = text.split("<!-- api-example:start -->", 1)[1].split("<!-- api-example:end -->", 1)[0]
    code = block.split("```python", 1)[1].split("```", 1)[0]
    assert "scoring.evaluate(" in code and "score_trajectory(" in code
    return code


def test_guide_api_example_gives_the_cli_scores(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(guide_example())
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env(), capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    printed = proc.stdout.splitlines()
    assert printed[-1] == str(252 + 2 * 470)  # ev.simulated
    out = tmp_path / "results" / "cli"
    done = cli("--controller", "mcpilco", "--robot", "pendubot", "--seeds", "0,1", "--jobs", "2", "--no-plots",
               "--quiet", "--out", "results/cli", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    api_scores = (tmp_path / "results" / "api" / "scores.json").read_bytes()
    assert api_scores == (out / "scores.json").read_bytes()
    assert (tmp_path / "results" / "api" / "robustness_runs.csv").read_bytes() == \
        (out / "robustness_runs.csv").read_bytes()
    assert os.path.getsize(tmp_path / "results" / "api" / "trajectory.csv") > 0
