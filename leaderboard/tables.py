"""Leaderboard tables (Markdown and CSV) from result files: the report's Tables I/II, the performance criteria
table and the robustness table, with the published v2 entries as clearly marked reference rows."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from typing import Any

from scoring.comparison import MEASURED, PUBLISHED_V3

ROB_CRITERIA = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation")
ROB_HEADERS = ("Model [%]", "Velocity Noise [%]", "Torque Noise [%]", "Torque Step Response [%]", "Time delay [%]",
               "Perturbations [%]")
PUBLISHED = " (published v2)"
#: the suffixes of reference rows (not ours) in any stage's table: v2, v3, and the real-robot results
MARKED = (PUBLISHED, PUBLISHED_V3, MEASURED)


def _f(v: Any, digits: int) -> str:
    return "" if v is None else f"{float(v):.{digits}f}"


def _pm(s: dict, key: str, digits: int, scale: float = 1.0) -> str:
    """A robustness value of our result: ``mean ± std`` when it was scored over several seeds."""
    v = (s.get("robustness") or {}).get(key)
    std = (s.get("std") or {}).get(key)
    if v is None or std is None:
        return _f(None if v is None else scale * v, digits)
    return f"{scale * float(v):.{digits}f} ± {scale * float(std):.{digits}f}"


def _avg_pm(s: dict) -> str:
    std = (s.get("std") or {}).get("overall")
    if s.get("average") is None or std is None:
        return _f(s.get("average"), 3)
    return f"{float(s['average']):.3f} ± {0.5 * float(std):.3f}"  # the performance run has no seed


def seeds_note(results: dict[str, dict]) -> str:
    """One line saying over how many seeds our rows were scored (empty when every row has one seed)."""
    counts = sorted({len(s["seeds"]) for s in results.values() if len(s.get("seeds") or []) > 1})
    if not counts:
        return ""
    seeds = next(s["seeds"] for s in results.values() if len(s.get("seeds") or []) > 1)
    span = f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else ",".join(map(str, seeds))
    n = " / ".join(map(str, counts))
    return (f"Our robustness and average scores are the mean ± std (sample) over {n} seeds ({span}), ranked by the "
            "mean; the performance run has no randomness.")


def summary_rows(results: dict[str, dict], published: dict[str, dict]) -> list[list[str]]:
    """Controller | Perf. score | Rob. score | Avg. score, ours then published, sorted by average (descending)."""
    rows = []
    for name, s in results.items():
        perf = (s.get("performance") or {}).get("realai_score")
        rob = (s.get("robustness") or {}).get("overall")
        rows.append((s.get("average"), [name, _f(perf, 3), _pm(s, "overall", 3) if rob is not None else "",
                                        _avg_pm(s)]))
    for name, p in published.items():
        avg = 0.5 * (p["performance"] + p["robustness"])
        rows.append((avg, [name + PUBLISHED, _f(p["performance"], 3), _f(p["robustness"], 3), _f(avg, 3)]))
    rows.sort(key=lambda r: -(r[0] if r[0] is not None else -1.0))
    return [r[1] for r in rows]


def performance_rows(results: dict[str, dict], published: dict[str, dict]) -> list[list[str]]:
    rows = []
    for name, s in results.items():
        p = s.get("performance") or {}
        if not p:
            continue
        rows.append((p.get("realai_score", 0.0), [
            name, f"{int(p['swingup_success'])}/1", _f(p["swingup_time"], 2), _f(p["energy"], 2),
            _f(p["torque_cost"], 2), _f(p["torque_smoothness"], 3), _f(p["velocity_cost"], 2),
            _f(p["realai_score"], 3)]))
    for name, p in published.items():
        rows.append((p["performance"], [name + PUBLISHED, "1/1", _f(p["swingup_time"], 2), _f(p["energy"], 2),
                                        _f(p["torque_cost"], 2), _f(p["torque_smoothness"], 3),
                                        _f(p["velocity_cost"], 2), _f(p["performance"], 3)]))
    rows.sort(key=lambda r: -r[0])
    return [r[1] for r in rows]


def robustness_rows(results: dict[str, dict], published: dict[str, dict]) -> list[list[str]]:
    rows = []
    for name, s in results.items():
        r = s.get("robustness") or {}
        if not r:
            continue
        rows.append((r["overall"], [name] + [_pm(s, c, 1, 100.0) for c in ROB_CRITERIA] + [_pm(s, "overall", 3)]))
    for name, p in published.items():
        rows.append((p["robustness"], [name + PUBLISHED] + [_f(p[c], 1) for c in ROB_CRITERIA]
                     + [_f(p["robustness"], 3)]))
    rows.sort(key=lambda r: -r[0])
    return [r[1] for r in rows]


SUMMARY_HEADER = ("Controller", "Perf. score", "Rob. score", "Avg. score")
PERFORMANCE_HEADER = ("Controller", "Swingup Success", "Swingup Time [s]", "Energy [J]", "Torque Cost [N²m²]",
                      "Torque Smoothness [Nm]", "Velocity Cost [m²/s²]", "RealAI Score")
ROBUSTNESS_HEADER = ("Controller",) + ROB_HEADERS + ("Overall Robustness Score",)


def markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_text(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def all_tables(results: dict[str, dict], published: dict[str, dict]) -> dict[str, tuple[Sequence[str], list]]:
    return {
        "summary": (SUMMARY_HEADER, summary_rows(results, published)),
        "performance": (PERFORMANCE_HEADER, performance_rows(results, published)),
        "robustness": (ROBUSTNESS_HEADER, robustness_rows(results, published)),
    }
