"""Comparison charts of the leaderboard: grouped bars of the six robustness criteria per controller, and
performance vs robustness (ours as filled markers, published v2 entries as open markers)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from leaderboard.tables import ROB_CRITERIA

LABELS = ["model", r"$\dot{q}$ noise", r"$\tau$ noise", r"$\tau$ response", "delay", "pert."]


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def robustness_bars(robot: str, results: dict[str, dict], path: Path) -> Path:
    names = [n for n, s in results.items() if s.get("robustness")]
    fig = Figure(figsize=(8, 3.6))
    ax = fig.add_axes((0.08, 0.16, 0.9, 0.72))
    width = 0.8 / max(len(names), 1)
    x = np.arange(len(ROB_CRITERIA))
    for i, name in enumerate(names):
        vals = [results[name]["robustness"][c] for c in ROB_CRITERIA]
        std = results[name].get("std")  # scored over several seeds: the bar is the mean, the error bar its std
        yerr = [std[c] for c in ROB_CRITERIA] if std else None
        ax.bar(x + (i - (len(names) - 1) / 2) * width, vals, width, label=name, yerr=yerr, capsize=2 if std else 0)
    ax.set_xticks(x, LABELS)
    ax.set_ylim(0, 1)
    ax.set_ylabel("Success Score")
    seeds = {len(results[n]["seeds"]) for n in names if len(results[n].get("seeds") or []) > 1}
    over = f", mean ± std over {'/'.join(map(str, sorted(seeds)))} seeds" if seeds else ""
    ax.set_title(f"{robot}: robustness criteria (ours{over})")
    if names:
        ax.legend(fontsize=8, ncols=min(len(names), 5), loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False)
        fig.subplots_adjust(bottom=0.3)
    return _save(fig, path)


def performance_vs_robustness(robot: str, results: dict[str, dict], published: dict[str, dict], path: Path) -> Path:
    fig = Figure(figsize=(5.5, 4.2))
    ax = fig.add_axes((0.12, 0.12, 0.84, 0.8))
    for name, s in results.items():
        if s.get("performance") and s.get("robustness"):
            p, r = s["performance"]["realai_score"], s["robustness"]["overall"]
            ax.scatter([p], [r], s=50, zorder=3)
            ax.annotate(name, (p, r), textcoords="offset points", xytext=(5, 4), fontsize=8)
    for name, s in published.items():
        ax.scatter([s["performance"]], [s["robustness"]], s=40, facecolors="none", edgecolors="grey", zorder=2)
        ax.annotate(name, (s["performance"], s["robustness"]), textcoords="offset points", xytext=(5, -9),
                    fontsize=7, color="grey")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("performance (RealAI v2)")
    ax.set_ylabel("robustness (overall)")
    ax.set_title(f"{robot}: ours (filled) vs published v2 (open)")
    ax.grid(alpha=0.3)
    return _save(fig, path)
