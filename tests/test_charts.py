"""The leaderboard charts read: on the stored results of both robots (and with a user's row and several seeds)
no text leaves the figure and no two texts overprint (bounding boxes from the real renderer)."""

from __future__ import annotations

import itertools
import json

import pytest
from matplotlib.text import Text

from leaderboard.charts import performance_figure, robustness_figure
from scoring.board import published
from tests.cli import ROOT


def stored(robot: str) -> dict[str, dict]:
    folder = ROOT / "leaderboard" / "results" / robot
    return {p.parent.name: json.loads(p.read_text()) for p in sorted(folder.glob("*/scores.json"))}


def texts(fig) -> list:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [(t.get_text(), t.get_window_extent(renderer)) for t in fig.findobj(Text)
            if t.get_visible() and t.get_text().strip()]


def check(fig) -> None:
    found = texts(fig)
    bbox = fig.bbox
    for text, box in found:
        assert bbox.x0 - 0.5 <= box.x0 and box.x1 <= bbox.x1 + 0.5 and bbox.y0 - 0.5 <= box.y0 and \
            box.y1 <= bbox.y1 + 0.5, f"{text!r} leaves the figure: {box} not in {bbox}"
    for (a, box_a), (b, box_b) in itertools.combinations(found, 2):
        assert not box_a.overlaps(box_b), f"{a!r} and {b!r} overprint"


@pytest.mark.parametrize("robot", ["pendubot", "acrobot"])
def test_stored_charts_have_no_clipped_or_overprinted_text(robot):
    results = stored(robot)
    assert len(results) >= 6
    check(robustness_figure(robot, results))
    check(performance_figure(robot, results, published().get(robot, {})))


@pytest.mark.parametrize("kind", ["v3", "hw"])
def test_stage_charts_have_no_clipped_or_overprinted_text(kind):
    from leaderboard.stages import scores_figure
    from scoring.board import stored_results
    from simulator.stage import load_stage

    stage = load_stage(kind)
    for robot, res in stored_results(ROOT / "leaderboard", stage, ["pendubot", "acrobot"]).items():
        assert len(res) >= 6
        check(scores_figure(stage, robot, res))


def test_same_point_shares_one_label_and_many_rows_fit():
    results = stored("pendubot")
    zero = next(s for s in results.values() if s["average"] == 0.0)
    crowded = {**results, **{f"user_{i}": zero for i in range(3)}}
    fig = performance_figure("pendubot", crowded, published()["pendubot"])
    check(fig)
    labels = [t for t, _ in texts(fig) if "user_0" in t]
    assert len(labels) == 1 and "user_2" in labels[0]  # the points at (0, 0) share one label
    check(robustness_figure("pendubot", crowded))
