"""PNG plots of the benchmark results: the robustness figures of benchmark.md C.6 and a run's time series.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, no display, no global
state), small and at 100 dpi, and written atomically. Every function returns the path(s) it wrote.

The robustness plots read the per-run table of the sweeps, one row per simulation (a pandas DataFrame, or the
rows as dicts, as the harness has them: then pandas is not imported), with the columns ``criterion`` (model,
measurement_noise, u_noise, u_responsiveness, delay, perturbation), ``parameter``
(model: Ir, m1r1, I1, b1, cf1, m2r2, m2, I2, b2, cf2; otherwise sigma, k, delay, profile), ``value``,
``repetition``, ``success`` (bool) and ``cost`` (free cost, C.2; NaN for a diverged run). "rel. cost" is the cost
divided by the median cost at the first (smallest) measurement-noise level; when that median is missing, zero
or not finite, the median of all finite positive costs is used instead, and 1 when there is none.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from simulator.parameters import ModelParameters
from simulator.trajectory import Trajectory, read_trajectory_csv, write_atomic

DPI = 100
COST_LIMIT = 5.0  # costlim = [0, 5] of the reference plots
MODEL_PARAMETERS = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2")
SCORE_KEYS = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation")
SCORE_LABELS = ("model", r"$\dot{q}$ noise", r"$\tau$ noise", r"$\tau$ response", "delay", "pert.")
SCORE_COLOURS = ("red", "blue", "green", "purple", "orange", "magenta")
# criterion -> (file, figure title, subplot title, x label)
SWEEP_PLOTS = {
    "measurement_noise": ("meas_noise_robustness.png", "State Noise Robustness", "None", "Noise Variance"),
    "u_noise": ("u_noise_robustness.png", "Torque Noise Robustness", None, "Noise Variance"),
    "u_responsiveness": (
        "u_responsivenesses.png",
        "Motor Responsiveness Robustness",
        None,
        "Responsiveness Factor Amplitude",
    ),
    "delay": ("delay_robustness.png", "Time Delay Robustness", None, "Time Delay [s]"),
}


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    write_atomic(path, buf.getvalue())
    return path


def nominal_value(params: ModelParameters, name: str) -> float:
    """Nominal value of a model-sweep parameter (``m1r1`` = m1 r1 and ``m2r2`` = m2 r2 in kg m)."""
    if name == "m1r1":
        return params.m1 * params.r1
    if name == "m2r2":
        return params.m2 * params.r2
    return float(getattr(params, name))


#: a table of runs: a pandas DataFrame, a sequence of row dicts, or the columns made by :func:`_columns`
Runs = Any
_COLUMNS_KEY = "__columns__"


def _number(v: Any) -> float:
    """pandas' ``to_numeric(errors="coerce")`` of one cell: a float, NaN for what is not a number."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _columns(runs: Runs) -> dict[str, np.ndarray]:
    """The columns the figures read, as arrays: criterion and parameter (objects), value and cost (float; cost
    coerced, NaN where it is not a number), success (bool)."""
    if isinstance(runs, dict) and _COLUMNS_KEY in runs:
        return runs
    if hasattr(runs, "columns"):  # a DataFrame

        def get(c: str) -> np.ndarray:
            return runs[c].to_numpy()
    else:
        rows = list(runs)

        def get(c: str) -> np.ndarray:
            out = np.empty(len(rows), dtype=object)
            out[:] = [r.get(c) for r in rows]
            return out

    cost = get("cost")
    try:
        cost = np.asarray(cost, dtype=float)
    except (TypeError, ValueError):
        cost = np.array([_number(v) for v in cost], dtype=float)
    return {_COLUMNS_KEY: True, "criterion": np.asarray(get("criterion"), dtype=object),
            "parameter": np.asarray(get("parameter"), dtype=object), "value": np.asarray(get("value"), dtype=float),
            "success": np.asarray(get("success")).astype(bool), "cost": cost}


def noise_normaliser(runs: Runs) -> float | None:
    """Median free cost at the first measurement-noise level (it needs the measurement-noise runs only), or None
    when that is missing, zero or not finite."""
    cols = _columns(runs)
    cost = cols["cost"]
    mn = (cols["criterion"] == "measurement_noise") & np.isfinite(cost)
    if mn.any():
        values = cols["value"]
        first = mn & (values == values[mn].min())
        norm = float(np.median(cost[first]))
        if np.isfinite(norm) and norm > 0.0:
            return norm
    return None


def cost_normaliser(runs: Runs) -> float:
    """Median free cost at the first measurement-noise level, with the fallbacks of the module docstring."""
    norm = noise_normaliser(runs)
    if norm is not None:
        return norm
    cost = _columns(runs)["cost"]
    positive = cost[np.isfinite(cost) & (cost > 0.0)]
    return float(np.median(positive)) if len(positive) else 1.0


def _relative(runs: Runs, norm: float) -> dict[str, np.ndarray]:
    cols = _columns(runs)
    rel = cols["cost"] / norm
    return cols | {"rel": np.where(np.isfinite(rel), rel, np.nan)}


def _nanmedian(a: np.ndarray) -> float:
    """pandas' median of a group (NaN skipped; NaN when nothing is left)."""
    a = a[~np.isnan(a)]
    return float(np.median(a)) if len(a) else math.nan


def _ylim(values: np.ndarray, factor: float) -> tuple[float, float]:
    """(lower, upper): upper = min(5, factor max) (5 if nothing finite), lower = 0 if upper > 2 else 0.95."""
    finite = values[np.isfinite(values)]
    top = min(COST_LIMIT, factor * float(finite.max())) if len(finite) else COST_LIMIT
    if top <= 0.0:
        top = 1.0
    low = 0.0 if top > 2.0 else 0.95
    return (low if low < top else 0.0), top


def _cells(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left edges and widths of the cells between the midpoints of sorted values x (ends mirrored)."""
    if len(x) == 1:
        half = 0.5 * (abs(x[0]) if x[0] != 0.0 else 1.0)
        return x - half, np.array([2.0 * half])
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([x[0] - (mid[0] - x[0])], mid, [x[-1] + (x[-1] - mid[-1])]))
    return edges[:-1], np.diff(edges)


def _panel(ax, x: np.ndarray, y: np.ndarray, ok: np.ndarray, style: str, factor: float) -> None:
    """Cost dots/line over green (success) / red (failure) background cells, with the C.6 y-limits."""
    low, top = _ylim(y, factor)
    if len(x):
        left, width = _cells(x)
        colours = np.where(ok, "green", "red")
        ax.bar(left, top, width=width, align="edge", color=colours, alpha=0.1, linewidth=0)
        ax.plot(x, y, style, color="C0", markersize=4)
    ax.set_ylim(low, top)
    ax.set_ylabel("rel. cost")


def _model_figure(rel: dict[str, np.ndarray], params: ModelParameters, path: Path) -> Path:
    fig = _figure(8.0, 10.0)
    axes = fig.subplots(5, 2, squeeze=False)
    fig.suptitle("Model Robustness")
    model = rel["criterion"] == "model"
    for i, name in enumerate(MODEL_PARAMETERS):
        ax = axes[i % 5][i // 5]
        pick = np.flatnonzero(model & (rel["parameter"] == name))
        pick = pick[np.argsort(rel["value"][pick], kind="stable")]
        x = rel["value"][pick]
        _panel(ax, x, rel["rel"][pick], rel["success"][pick], "o", 1.1)
        ax.axvline(nominal_value(params, name), color="grey", linestyle="--")
        ax.set_xlabel(name, labelpad=1)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.94, wspace=0.25, hspace=0.5)
    return _save(fig, path)


def _sweep_figure(rel: dict[str, np.ndarray], criterion: str, out_dir: Path, success_fraction: float) -> Path:
    file, title, subtitle, xlabel = SWEEP_PLOTS[criterion]
    pick = rel["criterion"] == criterion
    # per level (sorted): the median relative cost (NaN skipped) and the fraction of successes
    x, group = np.unique(rel["value"][pick], return_inverse=True)
    costs, oks = rel["rel"][pick], rel["success"][pick].astype(float)
    med = np.array([_nanmedian(costs[group == g]) for g in range(len(x))], dtype=float)
    ok = np.array([oks[group == g].mean() for g in range(len(x))], dtype=float)
    fig = _figure(6.0, 4.0)
    ax = fig.subplots()
    fig.suptitle(title)
    if subtitle is not None:
        ax.set_title(subtitle)
    _panel(ax, x, med, ok > success_fraction, "o-", 1.0)
    ax.set_xlabel(xlabel)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.13, top=0.84 if subtitle else 0.88)
    return _save(fig, out_dir / file)


def plot_scores(scores: dict[str, float], path: str | Path,
                spread: dict[str, tuple[float, float]] | None = None, n_seeds: int = 1) -> Path:
    """``score_plot.png``: bar chart of the six robustness sub-scores (fractions in [0, 1]); over several seeds the
    bars are the means and ``spread`` ({criterion: (min, max)}) is drawn as error bars."""
    fig = _figure(6.0, 4.0)
    ax = fig.subplots()
    values = [float(scores.get(k, np.nan)) for k in SCORE_KEYS]
    yerr = None
    if spread is not None:
        yerr = np.clip([[v - spread[k][0], spread[k][1] - v] for k, v in zip(SCORE_KEYS, values)], 0.0, None).T
    ax.bar(np.arange(len(values)), np.nan_to_num(values), color=SCORE_COLOURS, yerr=yerr, capsize=4 if yerr is not None else 0)
    ax.set_xticks(np.arange(len(values)), SCORE_LABELS)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("Robustness Criteria")
    ax.set_ylabel("Success Score")
    if "overall" in scores and spread is not None:
        lo, hi = spread["overall"]
        ax.set_title(f"mean over {n_seeds} seeds (bars: min-max): overall {float(scores['overall']):.3f} "
                     f"[{lo:.3f}, {hi:.3f}]", fontsize=9)
    elif "overall" in scores:
        ax.set_title(f"overall {float(scores['overall']):.3f}")
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.14, top=0.91)
    return _save(fig, Path(path))


#: the criteria with a figure of their own
CRITERION_FIGURES = ("model", *SWEEP_PLOTS)


def _criterion_figure(rel: dict[str, np.ndarray], criterion: str, params: ModelParameters, out_dir: Path,
                      success_fraction: float) -> Path:
    if criterion == "model":
        return _model_figure(rel, params, out_dir / "model_robustness.png")
    return _sweep_figure(rel, criterion, out_dir, success_fraction)


def plot_robustness(
    runs: Runs,
    scores: dict[str, float],
    params: ModelParameters,
    out_dir: str | Path,
    success_fraction: float = 0.5,
    spread: dict[str, tuple[float, float]] | None = None,
    n_seeds: int = 1,
    skip: Sequence[str] = (),
) -> list[Path]:
    """The six robustness PNGs of C.6 in ``out_dir``: model_robustness, meas_noise_robustness, u_noise_robustness,
    u_responsivenesses, delay_robustness and score_plot. ``params`` is the nominal plant (dashed lines);
    a noise level is green when more than ``success_fraction`` of its repetitions succeed. ``skip``: criteria
    whose figure :func:`plot_criterion` has drawn already."""
    out_dir = Path(out_dir)
    runs = _columns(runs)
    rel = _relative(runs, cost_normaliser(runs))
    paths = [_criterion_figure(rel, c, params, out_dir, success_fraction) for c in CRITERION_FIGURES
             if c not in skip]
    paths.append(plot_scores(scores, out_dir / "score_plot.png", spread, n_seeds))
    return paths


def plot_criterion(runs: Runs, criterion: str, params: ModelParameters, out_dir: str | Path,
                   success_fraction: float = 0.5) -> Path | None:
    """The figure of one criterion (:data:`CRITERION_FIGURES`) from part of the runs, drawn while the others are
    computed: ``runs`` must hold all runs of that criterion and of the measurement-noise sweep, in run order. The
    same file as :func:`plot_robustness` draws from all runs; None (nothing drawn) when the cost normaliser
    needs the other runs too (:func:`cost_normaliser`'s fallbacks)."""
    runs = _columns(runs)
    norm = noise_normaliser(runs)
    if norm is None:
        return None
    return _criterion_figure(_relative(runs, norm), criterion, params, Path(out_dir), success_fraction)


def _state_panels(fig: Figure, T: np.ndarray, X: np.ndarray, U: np.ndarray, params: ModelParameters,
                  height_fraction: float, linewidth: float) -> tuple[Sequence, np.ndarray, float]:
    """Positions, velocities and torques in the first three of four shared-x panels; the fourth gets the
    end-effector height and the "up" line. Returns (axes, height [N], line height)."""
    h = -params.l1 * np.cos(X[:, 0]) - params.l2 * np.cos(X[:, 0] + X[:, 1])
    axes: Sequence = fig.subplots(4, 1, sharex=True)
    panels = (
        (X[:, 0:2], ("q1", "q2"), "position [rad]"),
        (X[:, 2:4], ("dq1", "dq2"), "velocity [rad/s]"),
        (U, ("u1", "u2"), "torque [Nm]"),
    )
    for ax, (data, names, label) in zip(axes, panels):
        for j, name in enumerate(names):
            ax.plot(T, data[:, j], label=name, linewidth=linewidth)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize="small")
    line = height_fraction * (params.l1 + params.l2)
    axes[3].plot(T, h, color="C2", linewidth=linewidth, label="end effector")
    axes[3].axhline(line, color="grey", linestyle="--", label=f"{line:.2f} m")
    axes[3].set_ylabel("height [m]")
    axes[3].set_xlabel("time [s]")
    return axes, h, line


def plot_timeseries(
    traj: Trajectory | str | Path,
    params: ModelParameters,
    path: str | Path,
    height_fraction: float = 0.9,
) -> Path:
    """``timeseries.png`` of one run: positions [rad], velocities [rad/s], torques [Nm] and the end-effector
    height [m] with the "up" line at ``height_fraction (l1 + l2)`` (0.45 m for stage v2), against time [s]."""
    traj = traj if isinstance(traj, Trajectory) else read_trajectory_csv(traj)
    T, X, U = traj.rows()
    fig = _figure(7.0, 8.0)
    axes, _, _ = _state_panels(fig, T, X, U, params, height_fraction, 1.0)
    axes[3].legend(loc="lower right", fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.06, top=0.98, hspace=0.12)
    return _save(fig, Path(path))


def plot_v3_timeseries(
    traj: Trajectory,
    params: ModelParameters,
    intervals: Sequence[tuple[float, float, int]],
    path: str | Path,
    height_fraction: float = 0.9,
) -> Path:
    """``v3_timeseries.png`` of one stage-v3 run: positions, velocities, torques and end-effector height against
    time, with the reset intervals (the PID driving to a random pose) shaded grey in every panel."""
    T, X, U = traj.rows()
    fig = _figure(10.0, 8.0)
    axes, h, line = _state_panels(fig, T, X, U, params, height_fraction, 0.7)
    axes[3].fill_between(T, -0.5, 0.5, where=h > line, color="C2", alpha=0.15, linewidth=0, label="up")
    end = float(T[-1])
    for ax in axes:
        for k, (a, b, _) in enumerate(intervals):
            ax.axvspan(a, min(b, end), color="grey", alpha=0.3, linewidth=0, label="reset" if k == 0 and ax is axes[3] else None)
        ax.grid(True, alpha=0.3)
    axes[3].legend(loc="lower right", fontsize="small", ncol=4)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.98, hspace=0.12)
    return _save(fig, Path(path))


def _score_bars(scores: np.ndarray, colours: Sequence[str], ticks: Sequence[str], xlabel: str, ylabel: str,
                mean: float, label: str, band: float | None, path: str | Path) -> Path:
    """Bars of per-run scores in [0, 1] with a line at ``mean`` (and a band of +- ``band``)."""
    fig = _figure(max(4.0, 0.35 * len(scores) + 2.0), 3.5)
    ax = fig.subplots()
    x = np.arange(len(scores))
    ax.bar(x, scores, color=list(colours))
    if band is not None:
        ax.axhspan(mean - band, mean + band, color="C1", alpha=0.2, linewidth=0)
    ax.axhline(mean, color="C1", label=label)
    ax.set_xticks(x)
    ax.set_xticklabels(ticks, rotation=90 if len(scores) > 12 else 0, fontsize="small")
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper right", fontsize="small")
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.2, top=0.96)
    return _save(fig, Path(path))


def plot_uptime_bars(summary: dict, path: str | Path) -> Path:
    """``v3_uptime.png``: the v3 score (uptime / t_final) of every repetition as bars, with the mean (line) and
    the mean +- std (band)."""
    runs = summary["runs"]
    mean, std = summary["score_mean"], summary["score_std"]
    return _score_bars(np.array([r["score"] for r in runs]), ["C0"] * len(runs),
                       [f"{r['seed']}/{r['repetition']}" for r in runs], "seed / repetition", "uptime / t_final",
                       mean, f"mean {mean:.3f} ± {std:.3f}", std, path)


def plot_experiment_scores(summary: dict, path: str | Path) -> Path:
    """``hw_scores.png``: the RealAI score of every hardware-like experiment (red: no swing-up), with the mean."""
    rows = summary["experiments"]
    label = f"mean {summary['mean']:.3f}, best {summary['best']:.3f}, {summary['successes']}/{len(rows)}"
    return _score_bars(np.array([r["score"] for r in rows]), ["C0" if r["success"] else "C3" for r in rows],
                       [str(r["experiment"]) for r in rows], "experiment", "RealAI score", summary["mean"], label,
                       None, path)
