"""The leaderboard's data, read: the stored results (``leaderboard/results``) and the published rows
(``leaderboard/published_{v2,v3,hw}.yml``), for :mod:`scoring.comparison` and the leaderboard's own tables.

These are data files beside the ``leaderboard`` package (it ships them in the wheel); they are found by their path
from this package, so no leaderboard code is imported here (the layers go scoring -> leaderboard).

A v2 result lives in ``<out>/results/<robot>/<controller>/scores.json``, a v3 or hw one in
``<out>/results/<stage>/<robot>/<controller>/scores.json`` (``<out>``: :data:`BOARD` for the repository's board).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from simulator.stage import Stage

#: the leaderboard's data folder (the ``leaderboard`` package's own folder, beside this one)
BOARD = Path(__file__).resolve().parents[1] / "leaderboard"
RESULTS = BOARD / "results"
PUBLISHED_FILE = {"v2": "published_v2.yml", "v3": "published_v3.yml", "hw": "published_hw.yml"}


@functools.cache
def published(kind: str = "v2") -> dict[str, Any]:
    """The published rows of a stage kind (``published_v2.yml`` / ``published_v3.yml`` / ``published_hw.yml``),
    {robot: {name: row}} ({} for a kind without any)."""
    from simulator.yaml_loader import load_yaml

    if kind not in PUBLISHED_FILE:
        return {}
    return load_yaml((BOARD / PUBLISHED_FILE[kind]).read_text(), f"leaderboard/{PUBLISHED_FILE[kind]}") or {}


def stored_scores(robot: str, name: str, results: Path = RESULTS) -> dict[str, Any] | None:
    """The stored ``scores.json`` of a registered controller on stage v2, or None."""
    path = results / robot / name / "scores.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None
    return None


def results_root(out: Path, stage: Stage) -> Path:
    """The folder of a v3 / hw stage's results under ``out``."""
    return out / "results" / stage.name


def read_json(path: Path) -> dict | None:
    """A stored JSON object, or None when the file is missing or unreadable (then it is rescored / left out)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def stored_results(out: Path, stage: Stage, robots: list[str]) -> dict[str, dict[str, dict]]:
    """``{robot: {controller: scores}}`` of the stored results of a v3 / hw stage under ``out``, in registry
    order."""
    from controllers.registry import CONTROLLERS

    res: dict[str, dict[str, dict]] = {}
    for robot in robots:
        res[robot] = {}
        for name in CONTROLLERS:
            scores = read_json(results_root(out, stage) / robot / name / "scores.json")
            if scores and isinstance(scores.get(stage.kind), dict):
                res[robot][name] = scores
    return res
