"""A controller's scores next to the stored baseline results (``leaderboard/results``) and the published v2 numbers
(``leaderboard/published_v2.yml``): the table ``python -m scoring.run`` prints. The scoring library itself reads no
leaderboard files; only its CLI calls this."""

from __future__ import annotations

import functools
import json
from importlib import resources
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def stored_scores(robot: str, name: str, results: Path = RESULTS) -> dict[str, Any] | None:
    """The stored ``scores.json`` of a registered controller, or None."""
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
    seeds = scores.get("seeds")
    return f"mean of {len(seeds)} seeds" if seeds else f"seed {scores.get('seed')}"


def comparison_table(robot: str, label: str, scores: dict[str, Any]) -> str:
    """This controller next to the stored baseline results and the published ones."""
    from controllers.registry import BASELINES, is_available

    table = published().get(robot, {})

    def fmt(v: Any) -> str:
        return "   -  " if v is None else f"{v:6.3f}"

    lines = [f"{'controller':<28} {'perf.':>6} {'rob.':>6} {'avg.':>6}   source"]
    perf = (scores.get("performance") or {}).get("realai_score")
    rob = (scores.get("robustness") or {}).get("overall")
    this = "this run" + (f" ({_seeds_text(scores)})" if scores.get("seeds") else "")
    lines.append(f"{label:<28} {fmt(perf)} {fmt(rob)} {fmt(scores.get('average'))}   {this}")
    for name in BASELINES:
        if name == label:
            continue
        stored = stored_scores(robot, name)
        if stored is not None:
            p = (stored.get("performance") or {}).get("realai_score")
            r = (stored.get("robustness") or {}).get("overall")
            lines.append(f"{name:<28} {fmt(p)} {fmt(r)} {fmt(stored.get('average'))}   ours (stored, "
                         f"{_seeds_text(stored)})")
        else:
            state = "not computed (python -m leaderboard.build)" if is_available(name) else "not implemented yet"
            lines.append(f"{name:<28} {fmt(None)} {fmt(None)} {fmt(None)}   ours: {state}")
    for name, row in table.items():
        avg = (row["performance"] + row["robustness"]) / 2
        lines.append(f"{name + ' (published)':<28} {fmt(row['performance'])} {fmt(row['robustness'])} {fmt(avg)}   reference v2")
    return "\n".join(lines)
