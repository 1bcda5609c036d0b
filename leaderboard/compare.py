"""A result next to the stored results (``leaderboard/results``) and the published rows of the same robot and
stage: the table ``python -m scoring.run`` prints on every stage, and :func:`compare` for the Python API.

    import scoring
    from leaderboard.compare import compare
    ev = scoring.evaluate("my_ctl.py:CONTROLLER", "pendubot", stage="v3")
    compare(ev)        # pandas DataFrame: this run, our stored rows, the published ones

(The scoring library reads no leaderboard files: the layers go scoring -> leaderboard, so the comparison lives
here and takes the :class:`~scoring.evaluation.Evaluation` or its ``scores.json`` content.)
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
THIS_RUN = " (this run)"


def stored_scores(robot: str, name: str, results: Path = RESULTS) -> dict[str, Any] | None:
    """The stored ``scores.json`` of a registered controller on stage v2, or None."""
    path = results / robot / name / "scores.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None
    return None


@functools.cache
def published() -> dict[str, Any]:
    """The published v2 table, read through importlib.resources (it ships in the wheel)."""
    from simulator.yaml_loader import load_yaml

    return load_yaml(resources.files("leaderboard").joinpath("published_v2.yml").read_text(),
                     "leaderboard/published_v2.yml") or {}


def _seeds_text(scores: dict[str, Any]) -> str:
    seeds = scores.get("seeds") or [scores.get("seed")]
    return f"mean of {len(seeds)} seeds" if len(seeds) > 1 else f"seed {seeds[0]}"


def _v2_rows(robot: str, label: str, scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    from controllers.registry import BASELINES, is_available

    header = ("controller", "perf.", "rob.", "avg.", "source")
    perf = (scores.get("performance") or {}).get("realai_score")
    rob = (scores.get("robustness") or {}).get("overall")
    this = "this run" + (f" ({_seeds_text(scores)})" if len(scores.get("seeds") or []) > 1 else "")
    rows: list[list[Any]] = [[label, perf, rob, scores.get("average"), this]]
    for name in BASELINES:
        if name == label:
            continue
        stored = stored_scores(robot, name)
        if stored is not None:
            rows.append([name, (stored.get("performance") or {}).get("realai_score"),
                         (stored.get("robustness") or {}).get("overall"), stored.get("average"),
                         f"ours (stored, {_seeds_text(stored)})"])
        else:
            state = "not computed (python -m leaderboard.build)" if is_available(name) else "not implemented yet"
            rows.append([name, None, None, None, f"ours: {state}"])
    for name, row in published().get(robot, {}).items():
        avg = (row["performance"] + row["robustness"]) / 2
        rows.append([name + " (published)", row["performance"], row["robustness"], avg, "reference v2"])
    return header, rows


def _stage_rows(robot: str, label: str, scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    """A v3 / hw result in the stage's leaderboard table (:func:`leaderboard.stage_tables.stage_table`), beside
    our stored rows of that stage (a stage file of another name has none) and the published ones."""
    from leaderboard.stage_tables import stage_table
    from leaderboard.store import stored_results
    from simulator.stage import load_stage

    stage = load_stage(scores["stage"]) if scores["stage"] in ("v3", "hw") else None
    results = {label + THIS_RUN: scores}
    if stage is not None and stage.sha256 == scores.get("stage_sha256"):
        stored = stored_results(RESULTS.parent, stage, [robot])[robot]
        results |= {name: s for name, s in stored.items() if name != label}
    if stage is None:
        stage = _KindOnly(scores)
    header, rows = stage_table(stage, results, robot)
    return tuple(header), [list(r) for r in rows]


class _KindOnly:
    """What :func:`stage_table` reads of a stage, for a stage file that is not stored here (v3 / hw kind)."""

    def __init__(self, scores: dict[str, Any]):
        self.kind, self.name = scores["kind"], scores["stage"]
        self.t_final = 60.0 if self.kind == "v3" else 10.0


def comparison(scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    """(header, rows) of a ``scores.json`` content next to the stored and published rows of its robot and stage;
    the first row (v2) or the row marked " (this run)" (v3, hw) is the result itself."""
    kind = scores.get("kind", "v2")
    if kind == "v2":
        return _v2_rows(scores["robot"], scores["controller"], scores)
    return _stage_rows(scores["robot"], scores["controller"], scores)


def compare(evaluation: Any) -> Any:
    """A pandas DataFrame of an :class:`~scoring.evaluation.Evaluation` (or its ``scores`` dict) next to the stored
    and published rows of the same robot and stage (:func:`comparison`)."""
    import pandas as pd

    scores = evaluation if isinstance(evaluation, dict) else evaluation.scores
    header, rows = comparison(scores)
    return pd.DataFrame(rows, columns=list(header))


def _cell(v: Any) -> str:
    if v is None:
        return "   -  "
    if isinstance(v, float):
        return f"{v:6.3f}"
    return str(v)


def comparison_table(robot: str, label: str, scores: dict[str, Any]) -> str:
    """:func:`comparison` as the text table the CLI prints (any stage kind)."""
    header, rows = comparison({**scores, "robot": robot, "controller": label})
    cells = [list(header)] + [[_cell(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    widths[0] = max(widths[0], 28)

    def line(r: list[str]) -> str:
        first = f"{r[0]:<{widths[0]}}"
        return " ".join([first, *(f"{v:>{w}}" if i < len(r) - 1 else v for i, (v, w) in
                                  enumerate(zip(r[1:], widths[1:]), start=1))]).rstrip()

    return "\n".join(line(r) for r in cells)
