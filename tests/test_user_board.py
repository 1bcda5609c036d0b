"""A user's controller joins the leaderboard: ``leaderboard.build --controllers path.py:NAME --label NAME`` scores
it and puts it in the tables and the site beside the stored rows (real build, real scoring, headless chromium).
The API's ``Evaluation.compare()`` beside the CLI's table: tests/test_one_api.py."""

from __future__ import annotations

import json
import re

import pytest

from leaderboard import build
from tests.cli import FIXTURES, ROOT
from tests.test_leaderboard import run_chromium

ZERO = f"{FIXTURES / 'zero_batch.py'}:CONTROLLER"


def test_user_controller_in_tables_and_site(tmp_path, capsys):
    out = tmp_path / "board"
    assert build.main(["--robots", "pendubot", "--controllers", ZERO, "--label", "mine", "--out", str(out),
                       "--jobs", "2"]) == 0, capsys.readouterr().err
    summary = (out / "tables" / "pendubot_summary.md").read_text()
    assert re.search(r"^\| mine \| 0\.000 \|", summary, re.MULTILINE), summary  # zero torque never swings up
    assert "| tvlqr |" in summary and "(published v2)" in summary  # the repository's stored rows beside it
    assert (out / "results" / "pendubot" / "mine" / "scores.json").is_file()
    assert not (ROOT / "leaderboard" / "results" / "pendubot" / "mine").exists()
    page = out / "site" / "pendubot" / "mine.html"
    assert page.is_file()
    dom = run_chromium((out / "site" / "index.html").as_uri(), tmp_path, "--dump-dom").stdout
    row = re.search(r'<table id="pendubot-summary">.*?</table>', dom, re.DOTALL).group(0)
    assert 'href="pendubot/mine.html">mine</a>' in row and ">tvlqr</a>" in row


def test_user_controller_on_the_hw_stage_page(tmp_path, capsys):
    out = tmp_path / "board"
    assert build.main(["--stage", "hw", "--experiments", "2", "--robots", "pendubot", "--controllers", ZERO,
                       "--label", "mine", "--out", str(out)]) == 0, capsys.readouterr().err
    table = (out / "tables" / "hw_pendubot.md").read_text()
    assert re.search(r"^\| mine \| 0/2 \|", table, re.MULTILINE), table
    assert "| mcpilco_hw |" in table and "(measured on the robot)" in table  # the stored and the robot's rows
    stored = json.loads((out / "results" / "hw" / "pendubot" / "mine" / "scores.json").read_text())
    assert stored["controller"] == "zero_batch.CONTROLLER"  # what was scored; "mine" is its name on the board
    dom = run_chromium((out / "site" / "hw.html").as_uri(), tmp_path, "--dump-dom").stdout
    assert 'href="hw/pendubot/mine.html">mine</a>' in dom, dom[:3000]


@pytest.mark.parametrize(("args", "message"), [
    (["--controllers", ZERO, ZERO.replace("CONTROLLER", "ZeroBatch"), "--label", "x"], "--label names one"),
    (["--controllers", ZERO, "--label", "tvlqr"], "taken by a registered controller"),
    (["--controllers", "nowhere/ctl.py:CONTROLLER"], "no such controller file"),
    (["--controllers", "nope"], "unknown controller 'nope'"),
])
def test_bad_user_controller_flags(tmp_path, capsys, args, message):
    assert build.main([*args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_user_controller_never_goes_into_the_repository_board(capsys):
    assert build.main(["--controllers", ZERO]) == 2
    assert "give --out DIR" in capsys.readouterr().err
