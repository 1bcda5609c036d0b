"""One API for every stage: ``scoring.evaluate`` on v2, v3 and hw returns one Evaluation type whose scores.json
has the same head, the CLI prints the comparison table on every stage, the notebook repr is short, and
``Evaluation.sub_scores`` applies the rule that made the sub-scores (real evaluations, the real CLI)."""

from __future__ import annotations

import json

import pytest

import scoring
from leaderboard.compare import compare
from scoring.evaluation import Evaluation
from simulator.common import HarnessError
from tests.cli import FIXTURES, cli
from tests.small_stage import small_stage_file

HEAD = ["robot", "controller", "stage", "stage_sha256", "kind", "seeds"]
ZERO = f"{FIXTURES / 'zero_batch.py'}:CONTROLLER"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return str(small_stage_file(tmp_path_factory.mktemp("stage"), reps=3, profiles=2))


def test_every_stage_gives_one_type_and_one_head(small, tmp_path):
    evs = {"v2": scoring.evaluate("tvlqr", "pendubot", stage=small, progress=False, jobs=1),
           "v3": scoring.evaluate("tvlqr", "pendubot", stage="v3", runs=1, progress=False),
           "hw": scoring.evaluate("tvlqr", "pendubot", stage="hw", runs=2, progress=False, out=tmp_path / "hw")}
    for kind, ev in evs.items():
        assert type(ev) is Evaluation and ev.kind == kind and ev.seeds == [0]
        assert list(ev.scores)[:6] == HEAD and ev.scores["kind"] == kind and ev.scores["seeds"] == [0]
        assert ev.scores["controller"] == "tvlqr" and isinstance(ev.score, float)
        text = repr(ev)
        assert "\n" not in text and len(text) < 200 and "tvlqr" in text, text
        assert "<table>" in ev._repr_html_()
        assert len(ev.runs) == len(ev.rows) > 0
    assert evs["v3"].score == evs["v3"].v3["score_mean"] and evs["hw"].score == evs["hw"].hw["mean"]
    assert len(evs["hw"].runs) == 2 and list(evs["hw"].runs.columns)[:3] == ["experiment", "success", "score"]
    on_disk = json.loads((tmp_path / "hw" / "scores.json").read_text())
    assert on_disk == json.loads(evs["hw"].to_json())
    table = compare(evs["hw"])
    assert "tvlqr (this run)" in set(table["Controller"]) and table["Where"].str.contains("robot").any()


def test_sub_scores_follow_the_rule_of_the_scores(small):
    ev = scoring.evaluate("tvlqr", "pendubot", stage=small, seeds=[0, 1], progress=False, jobs=1)
    assert ev.sub_scores() == ev.robustness == ev.sub_scores(ev.runs)
    one = scoring.evaluate("tvlqr", "pendubot", stage=small, progress=False, jobs=1, criteria="robustness")
    runs = one.runs
    assert one.sub_scores(runs) == one.robustness
    noise = runs[runs["criterion"] == "measurement_noise"]
    by_level = noise.groupby("value")["success"].mean()
    assert one.sub_scores(runs)["measurement_noise"] == (by_level > 0.5).mean()  # levels, not runs
    failed = runs.assign(success=False)
    assert one.sub_scores(failed)["overall"] == 0.0
    with pytest.raises(ValueError, match="no robustness runs"):
        scoring.evaluate("tvlqr", "pendubot", stage="hw", runs=1, progress=False).sub_scores()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"stage": "hw", "seeds": [0, 1]}, "takes one seed"),
    ({"stage": "v3", "criteria": "performance"}, "criteria does not apply to stage v3"),
    ({"stage": "v3", "scheduler": "local"}, "scheduler does not apply"),
    ({"stage": "v2", "runs": 3}, "runs (repetitions or experiments) is for a v3 or hw stage"),
    ({"stage": "v3", "runs": 0}, "runs must be >= 1"),
])
def test_bad_stage_arguments_are_one_line_errors(kwargs, message):
    with pytest.raises(HarnessError) as err:
        scoring.evaluate("tvlqr", "pendubot", progress=False, **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("stage", ["v3", "hw"])
def test_cli_prints_the_comparison_table_on_every_stage(stage, tmp_path):
    extra = ["--seed", "0"]
    done = cli("--controller", ZERO, "--robot", "pendubot", "--stage", stage, "--no-plots", "--quiet", "--out",
               str(tmp_path / stage), *extra, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert any(ln.startswith("zero_batch.CONTROLLER (this run)") for ln in lines), done.stdout
    assert any("tvlqr" in ln for ln in lines)  # the stored rows of the same stage
    assert any(("published" if stage == "v3" else "measured on the robot") in ln for ln in lines)
    scores = json.loads((tmp_path / stage / "scores.json").read_text())
    assert list(scores)[:6] == HEAD and scores["controller"] == "zero_batch.CONTROLLER"
