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
    return _save(robustness_figure(robot, results), path)


def robustness_figure(robot: str, results: dict[str, dict]) -> Figure:
    """Grouped bars; the legend below the axes, inside the figure (constrained layout makes room for it)."""
    names = [n for n, s in results.items() if s.get("robustness")]
    rows = -(-len(names) // 4) if names else 0
    fig = Figure(figsize=(8, 3.6 + 0.22 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    width = 0.8 / max(len(names), 1)
    x = np.arange(len(ROB_CRITERIA))
    for i, name in enumerate(names):
        vals = [results[name]["robustness"][c] for c in ROB_CRITERIA]
        std = results[name].get("std")  # scored over several seeds: the bar is the mean, the error bar its std
        yerr = [std[c] for c in ROB_CRITERIA] if std else None
        ax.bar(x + (i - (len(names) - 1) / 2) * width, vals, width, label=name, yerr=yerr, capsize=2 if std else 0)
    ax.set_xticks(x, LABELS)
    ax.set_ylim(0, 1)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("Success Score")
    seeds = {len(results[n]["seeds"]) for n in names if len(results[n].get("seeds") or []) > 1}
    over = f", mean ± std over {'/'.join(map(str, sorted(seeds)))} seeds" if seeds else ""
    ax.set_title(f"{robot}: robustness criteria (ours{over})")
    if names:
        fig.legend(fontsize=8, ncols=min(len(names), 4), loc="outside lower center", frameon=False)
    return fig


def performance_vs_robustness(robot: str, results: dict[str, dict], published: dict[str, dict], path: Path) -> Path:
    return _save(performance_figure(robot, results, published), path)


#: where a point's label may go (offset points), tried in order until it overlaps nothing
_OFFSETS = [(dx * r, dy * r) for r in (5, 12, 20, 30) for dx, dy in
            ((1, 0.8), (1, -1.6), (-1, 0.8), (-1, -1.6), (0, 1.4), (0, -2.2))]


def performance_figure(robot: str, results: dict[str, dict], published: dict[str, dict]) -> Figure:
    """Ours filled, published open; points at the same place share one label, and each label goes to the first
    of :data:`_OFFSETS` where it overlaps no other label and stays inside the axes."""
    fig = Figure(figsize=(6, 4.6))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.11, 0.11, 0.85, 0.8))
    points: dict[tuple[float, float], list[tuple[str, bool]]] = {}
    for name, s in results.items():
        if s.get("performance") and s.get("robustness"):
            p, r = s["performance"]["realai_score"], s["robustness"]["overall"]
            ax.scatter([p], [r], s=50, zorder=3)
            points.setdefault((round(p, 3), round(r, 3)), []).append((name, False))
    for name, s in published.items():
        ax.scatter([s["performance"]], [s["robustness"]], s=40, facecolors="none", edgecolors="grey", zorder=2)
        points.setdefault((round(s["performance"], 3), round(s["robustness"], 3)), []).append((name, True))
    ax.set_xlim(-0.03, 1.03)
    ax.set_ylim(-0.03, 1.03)
    ax.set_xticks(np.linspace(0, 1, 6))
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_xlabel("performance (RealAI v2)")
    ax.set_ylabel("robustness (overall)")
    ax.set_title(f"{robot}: ours (filled) vs published v2 (open)")
    ax.grid(alpha=0.3)
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    placed: list = []
    for (p, r), labels in points.items():
        text = ", ".join(n for n, _ in labels)
        grey = all(pub for _, pub in labels)
        for dx, dy in _OFFSETS:
            ann = ax.annotate(text, (p, r), textcoords="offset points", xytext=(dx, dy), fontsize=7,
                              color="grey" if grey else "black", ha="left" if dx >= 0 else "right")
            box = ann.get_window_extent(renderer)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            if inside and not any(box.overlaps(b) for b in placed):
                placed.append(box)
                break
            ann.remove()
        else:  # nowhere free: the last try stays (the test of the stored charts says if that ever happens)
            placed.append(ax.annotate(text, (p, r), textcoords="offset points", xytext=_OFFSETS[0], fontsize=7)
                          .get_window_extent(renderer))
    return fig
