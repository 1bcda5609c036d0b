"""One API for every stage: ``scoring.evaluate`` on v2, v3 and hw returns one Evaluation type whose scores.json
has the same head, the CLI prints the comparison table on every stage, the notebook repr is short, and
``Evaluation.sub_scores`` applies the rule that made the sub-scores (real evaluations, the real CLI)."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

import scoring
from scoring.evaluation import Evaluation
from simulator.common import HarnessError
from tests.cli import FIXTURES, ROOT, cli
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
    table = evs["hw"].compare()
    assert "tvlqr (this run)" in set(table["Controller"]) and table["Where"].str.contains("robot").any()
    assert table.equals(scoring.compare(evs["hw"]))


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


def test_save_into_a_file_or_a_bad_path_is_a_harness_error(small, tmp_path):
    """Issue 33: Evaluation.save's bad arguments are one-line HarnessErrors (were FileExistsError / TypeError)."""
    ev = scoring.evaluate("lqr", "pendubot", stage=small, criteria="performance", progress=False, plots=False)
    a_file = tmp_path / "scores.txt"
    a_file.write_text("x")
    for out, message in ((a_file, "is not a folder"), (3, "must be a folder's path"), ("", "must be a folder's path"),
                         (a_file / "below", "cannot create")):
        with pytest.raises(HarnessError, match=message) as err:
            ev.save(out, plots=False)
        assert len(str(err.value).splitlines()) == 1
    assert a_file.read_text() == "x"
    assert (ev.save(tmp_path / "ok", plots=False) / "scores.json").is_file()


def _cell(v: object) -> str:
    """A DataFrame cell as the CLI's table shows it: numbers to 3 decimals, a missing one as '-'."""
    return "-" if v is None or (isinstance(v, float) and pd.isna(v)) else f"{v:.3f}" if isinstance(v, float) else str(v)


@pytest.mark.parametrize("stage", ["v2", "hw"])
def test_compare_is_the_table_the_cli_prints(stage, small, tmp_path):
    """``Evaluation.compare()`` and ``scoring.compare(ev)`` give one DataFrame: this result's row, our stored rows of
    the robot and stage (read here from leaderboard/results) and the published ones (from the published_*.yml),
    cell for cell what ``python -m scoring.run`` prints for the same controller and stage (v2: a small v2-kind
    stage file, compared with the stored v2 results; hw: the hw stage, its 10 experiments)."""
    from controllers.registry import BASELINES

    stage_arg = small if stage == "v2" else "hw"
    ev = scoring.evaluate(ZERO, "pendubot", stage=stage_arg, progress=False, plots=False, jobs=1)
    table = ev.compare()
    assert isinstance(table, pd.DataFrame) and table.equals(scoring.compare(ev)) and table.equals(scoring.compare(ev.scores))
    results = ROOT / "leaderboard" / "results"
    published = yaml.safe_load((ROOT / "leaderboard" / f"published_{stage}.yml").read_text())["pendubot"]
    names = list(table.iloc[:, 0])
    if stage == "v2":
        assert list(table.columns) == ["controller", "perf.", "rob.", "avg.", "source"]
        this = table.iloc[0]
        assert this["controller"] == "zero_batch.CONTROLLER" and this["source"] == "this run"
        assert (this["perf."], this["rob."], this["avg."]) == (ev.performance["realai_score"],
                                                               ev.robustness["overall"], ev.average)
        stored = {n: json.loads((results / "pendubot" / n / "scores.json").read_text()) for n in BASELINES
                  if (results / "pendubot" / n / "scores.json").is_file()}
        assert len(stored) >= 4 and names[1:1 + len(BASELINES)] == list(BASELINES)
        for n, s in stored.items():
            row = table.iloc[names.index(n)]
            assert row["source"].startswith("ours (stored") and row["avg."] == s["average"]
            assert row["perf."] == s["performance"]["realai_score"] and row["rob."] == s["robustness"]["overall"]
        assert names[1 + len(BASELINES):] == [f"{n} (published)" for n in published]
    else:
        assert list(table.columns) == ["Controller", "Successes", "Best score", "Mean score", "Where"]
        this = table[table["Controller"] == "zero_batch.CONTROLLER (this run)"]
        assert len(this) == 1 and this.iloc[0]["Mean score"] == f"{ev.hw['mean']:.3f}"
        assert this.iloc[0]["Successes"] == f"{ev.hw['successes']}/{ev.hw['n_experiments']}"
        stored = {p.parent.name: json.loads(p.read_text()) for p in (results / "hw" / "pendubot").glob("*/scores.json")}
        assert len(stored) >= 4 and set(stored) | {"zero_batch.CONTROLLER (this run)"} == {
            n for n in names if not n.endswith("(measured on the robot)")}
        for n, s in stored.items():
            assert table.iloc[names.index(n)]["Mean score"] == f"{s['hw']['mean']:.3f}"
        assert sorted(n for n in names if n.endswith("(measured on the robot)")) == sorted(
            f"{n} (measured on the robot)" for n in published)
    done = cli("--controller", ZERO, "--robot", "pendubot", "--stage", stage_arg, "--jobs", "1", "--no-plots",
               "--quiet", "--out", str(tmp_path / "cli"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.split()[:1] == [table.columns[0]])
    printed = lines[start:start + 1 + len(table)]
    assert [ln.split() for ln in printed] == [" ".join(table.columns).split()] + [
        " ".join(_cell(v) for v in row).split() for row in table.itertuples(index=False)]
