"""The tables of the stages without robustness sweeps (v3, hw): ours beside the published rows, and the bars of
their score charts (:mod:`leaderboard.stages` builds them; the site shows them)."""

from __future__ import annotations

import functools
from importlib import resources
from typing import Any

from leaderboard.tables import MEASURED, PUBLISHED_V3
from simulator.stage import Stage

PUBLISHED_FILE = {"v3": "published_v3.yml", "hw": "published_hw.yml"}


@functools.cache
def published(kind: str) -> dict[str, Any]:
    """The published rows of a stage kind (``published_v3.yml`` / ``published_hw.yml``; ships in the wheel)."""
    from simulator.yaml_loader import load_yaml

    if kind not in PUBLISHED_FILE:
        return {}
    text = resources.files("leaderboard").joinpath(PUBLISHED_FILE[kind]).read_text()
    return load_yaml(text, f"leaderboard/{PUBLISHED_FILE[kind]}") or {}


def _seeds_text(scores: dict) -> str:
    seeds = scores.get("seeds") or [0]
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {','.join(map(str, seeds))}"


def v3_table(results: dict[str, dict], pub: dict[str, dict], t_final: float) -> tuple[tuple[str, ...], list]:
    """Ours (mean ± std over the runs) and the published rows, by mean score (descending)."""
    from scoring.v3 import recovery_text

    header = ("Controller", f"Score (uptime / {t_final:g} s)", "Swing-ups per run", "Score range", "Runs",
              "Passive-joint limit [Nm]", "Control segments (scoring.v3.recovery)", "Source")
    limit = float(published("v3").get("controller_passive_limit", 6.0))
    rows = []
    for name, s in results.items():
        p = s["v3"]
        n = p["repetitions"] * len(s.get("seeds") or [0])
        note = "ours" + (f"; failed: {s['error']}" if s.get("error") else
                         f"; {p['n_failed']} runs failed (scored 0)" if p.get("n_failed") else "")
        rows.append((p["score_mean"], [
            name, f"{p['score_mean']:.3f} ± {p['score_std']:.3f}",
            f"{p['swingups_mean']:.1f} ± {p.get('swingups_std', 0.0):.1f}",
            f"{p['score_min']:.3f}–{p['score_max']:.3f}", f"{n} ({_seeds_text(s)})",
            f"{p['controller_passive_limit']:g}", recovery_text(p), note]))
    for name, p in pub.items():
        rows.append((float(p["score"]), [name + PUBLISHED_V3, f"{float(p['score']):.3f}", "", "", "1 (unseeded)",
                                         f"{limit:g}", "", "published (ICRA 2025), one run"]))
    rows.sort(key=lambda r: -r[0])
    return header, [r[1] for r in rows]


def hw_table(results: dict[str, dict], pub: dict[str, dict]) -> tuple[tuple[str, ...], list]:
    """Ours (simulated hardware-like stage) and the real-robot rows, by mean score then successes."""
    header = ("Controller", "Successes", "Best score", "Mean score", "Where")
    rows = []
    for name, s in results.items():
        p = s["hw"]
        where = f"simulated (hw stage, {_seeds_text(s)})" + (f"; failed: {s['error']}" if s.get("error") else "")
        rows.append(((p["mean"], p["successes"]), [name, f"{p['successes']}/{p['n_experiments']}", f"{p['best']:.3f}",
                                                   f"{p['mean']:.3f}", where]))
    for name, p in pub.items():
        rows.append(((float(p["mean"]), int(p["successes"])), [
            name + MEASURED, f"{p['successes']}/{p['experiments']}", f"{float(p['best']):.3f}",
            f"{float(p['mean']):.3f}", "measured on the robot (IROS 2024)"]))
    rows.sort(key=lambda r: (-r[0][0], -r[0][1]))
    return header, [r[1] for r in rows]


def stage_table(stage: Stage, results: dict[str, dict], robot: str) -> tuple[tuple[str, ...], list]:
    pub = published(stage.kind).get(robot, {})
    return v3_table(results, pub, stage.t_final) if stage.kind == "v3" else hw_table(results, pub)


def chart_bars(stage: Stage, robot: str, results: dict[str, dict]) -> list[tuple[str, float, float | None, str, bool]]:
    """(label, value, error, note, published) of each bar: ours (v3: mean score and std; hw: mean score, the success
    count as the note) in registry order, then the published rows."""
    pub = published(stage.kind).get(robot, {})
    bars: list[tuple[str, float, float | None, str, bool]] = []
    for name, s in results.items():
        p = s[stage.kind]
        if stage.kind == "v3":
            bars.append((name, p["score_mean"], p["score_std"], "", False))
        else:
            bars.append((name, p["mean"], None, f"{p['successes']}/{p['n_experiments']}", False))
    for name, p in pub.items():
        if stage.kind == "v3":
            bars.append((name + " (published)", float(p["score"]), None, "", True))
        else:
            bars.append((name + " (robot)", float(p["mean"]), None, f"{p['successes']}/{p['experiments']}", True))
    return bars
