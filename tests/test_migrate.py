"""``python -m leaderboard.migrate`` brings old scores.json files to the one schema with every value unchanged, leaves
files in it alone, and ``--check`` says what would change (real subprocess); the stored results are in it."""

from __future__ import annotations

import json
import subprocess
import sys

from leaderboard.migrate import migrate, migrated
from tests.cli import ROOT, env

OLD_V2 = {"robot": "pendubot", "controller": "x", "stage": "v2", "stage_sha256": "ab", "seed": 3,
          "performance": {"realai_score": 0.1234567890123456789}, "robustness": None, "average": None, "machine": {}}
OLD_V3 = {"robot": "acrobot", "controller": "/home/u/my_ctl.py:CONTROLLER", "stage": "v3", "stage_sha256": "cd",
          "kind": "v3", "seeds": [0, 1], "v3": {"score_mean": 0.25}, "machine": {}}


def test_old_files_get_the_head_and_keep_their_values(tmp_path):
    for name, content, indent in (("a", OLD_V2, 2), ("b", OLD_V3, 1)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "scores.json").write_text(json.dumps(content, indent=indent) + "\n")
    check = subprocess.run([sys.executable, "-m", "leaderboard.migrate", "--check", str(tmp_path)], cwd=ROOT,
                           env=env(), capture_output=True, text=True, timeout=120, check=False)
    assert check.returncode == 1 and check.stdout.count("would migrate") == 2, check
    assert migrate([tmp_path]) == [tmp_path / "a" / "scores.json", tmp_path / "b" / "scores.json"]
    v2 = json.loads((tmp_path / "a" / "scores.json").read_text())
    assert list(v2)[:6] == ["robot", "controller", "stage", "stage_sha256", "kind", "seeds"]
    assert v2["kind"] == "v2" and v2["seeds"] == [3] and "seed" not in v2
    assert v2["performance"] == OLD_V2["performance"]  # the same float, bit for bit
    assert json.loads((tmp_path / "b" / "scores.json").read_text())["controller"] == "my_ctl.CONTROLLER"
    assert migrate([tmp_path]) == []  # in the schema now: untouched


def test_the_stored_results_are_in_the_schema():
    files = sorted((ROOT / "leaderboard" / "results").rglob("scores.json"))
    assert len(files) >= 40
    for path in files:
        scores = json.loads(path.read_text())
        assert migrated(scores) == scores and "seed" not in scores, path
