"""The one result type of :func:`scoring.evaluate`, for every stage kind (v2, v3, hw), and its ``scores.json``.

``scores.json`` (docs/guide.md, "scores.json field by field") has the same head on every stage: ``robot``,
``controller`` (a registered name or ``<file stem>.<NAME>``), ``stage``, ``stage_sha256``, ``kind`` (v2, v3 or hw)
and ``seeds`` (a list, one seed or several); then the stage's own results: v2 ``performance``, ``robustness``,
``average`` (and ``per_seed``, ``mean``, ``std``, ``min``, ``max`` over several seeds), v3 ``v3``, hw ``hw``;
``set`` (the options changed), ``nominal_failure`` / ``error`` when something failed, and ``machine``.
"""

from __future__ import annotations

import dataclasses
import html
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from scoring.outputs import json_safe
from simulator.common import write_atomic
from simulator.errors import HarnessError, shown

PERF_KEYS = ("swingup_success", "swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost",
             "realai_score")
ROB_KEYS = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation", "overall")
#: the per-run table of each kind: the columns of ``Evaluation.runs``
V3_RUN_COLUMNS = ("seed", "repetition", "uptime", "score", "n_swingups", "n_resets", "failure")
HW_RUN_COLUMNS = ("experiment", "success", "score", "swingup_time", "energy", "torque_cost", "torque_smoothness",
                  "velocity_cost", "failure")


def controller_label(spec: str) -> str:
    """The ``controller`` field: a registered name as it is, ``path/file.py:NAME`` as ``file.NAME``."""
    if ":" in spec and spec.split(":", 1)[0].endswith(".py"):
        path, name = spec.rsplit(":", 1)
        return f"{Path(path).stem}.{name}"
    return spec


def scores_head(robot: str, label: str, stage: Any, seeds: list[int]) -> dict[str, Any]:
    """The fields every stage's ``scores.json`` starts with, in this order."""
    return {"robot": robot, "controller": label, "stage": stage.name, "stage_sha256": stage.sha256,
            "kind": stage.kind, "seeds": [int(s) for s in seeds]}


def seed_statistics(per_seed: Mapping[int, Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """mean, std (sample, ddof=1; 0 for one seed), min and max of every sub-score over the seeds."""
    stats: dict[str, dict[str, float]] = {"mean": {}, "std": {}, "min": {}, "max": {}}
    for key in ROB_KEYS:
        v = np.array([float(s[key]) for s in per_seed.values()])
        stats["mean"][key] = float(np.mean(v))
        stats["std"][key] = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
        stats["min"][key] = float(np.min(v))
        stats["max"][key] = float(np.max(v))
    return stats


def _num(v: Any, digits: int = 3) -> str:
    return "-" if v is None else f"{float(v):.{digits}f}"


@dataclasses.dataclass(repr=False)
class Evaluation:
    """The result of :func:`scoring.evaluate` on any stage.

    ``kind``: the stage's kind (v2, v3, hw); ``scores``: the ``scores.json`` content; ``score``: the stage's headline
    number (v2: the average of performance and robustness; v3: the mean uptime score; hw: the mean experiment score);
    ``runs``: one row per run (pandas DataFrame: v2 the robustness runs, v3 the repetitions, hw the experiments).
    v2: ``performance`` (the nominal run's criteria and RealAI score; None without that criterion), ``robustness``
    (the sub-scores of one seed or their mean over the seeds), ``average``, ``per_seed`` ({seed: sub-scores}),
    ``mean`` / ``std`` / ``min`` / ``max`` over the seeds (std: sample, ddof=1), :meth:`sub_scores` (the rule from
    runs to sub-scores), ``simulated`` (robustness runs simulated by this call). v3 / hw: ``v3`` / ``hw``, the
    stage's summary. ``trajectory``: the nominal run (v2), the first run (v3) or the best experiment (hw)."""

    robot: str
    controller: str
    stage: str
    seeds: list[int]
    criteria: str
    scores: dict[str, Any]
    rows: list[dict[str, Any]] | None
    trajectory: Any
    params: Any
    notes: list[str]
    simulated: int
    success_fraction: float = 0.5
    kind: str = "v2"

    # ---------------------------------------------------------------------------------------------- stage v2
    @property
    def performance(self) -> dict[str, Any] | None:
        return self.scores.get("performance")

    @property
    def robustness(self) -> dict[str, float] | None:
        return self.scores.get("robustness")

    @property
    def average(self) -> float | None:
        return self.scores.get("average")

    @property
    def per_seed(self) -> dict[int, dict[str, float]]:
        if self.robustness is None:
            return {}
        if "per_seed" in self.scores:
            return {int(k): v for k, v in self.scores["per_seed"].items()}
        return {self.seeds[0]: self.robustness}

    def _stat(self, key: str) -> dict[str, float] | None:
        if self.robustness is None:
            return None
        return self.scores.get(key) or seed_statistics(self.per_seed)[key]

    @property
    def mean(self) -> dict[str, float] | None:
        return self._stat("mean")

    @property
    def std(self) -> dict[str, float] | None:
        return self._stat("std")

    @property
    def min(self) -> dict[str, float] | None:
        return self._stat("min")

    @property
    def max(self) -> dict[str, float] | None:
        return self._stat("max")

    # ---------------------------------------------------------------------------------------------- v3 / hw
    @property
    def v3(self) -> dict[str, Any] | None:
        return self.scores.get("v3")

    @property
    def hw(self) -> dict[str, Any] | None:
        return self.scores.get("hw")

    @property
    def score(self) -> float | None:
        """The stage's headline number (class docstring)."""
        if self.kind == "v3":
            return self.v3["score_mean"]
        if self.kind == "hw":
            return self.hw["mean"]
        if self.average is not None:
            return self.average
        if self.performance is not None:
            return self.performance["realai_score"]
        return (self.robustness or {}).get("overall")

    # ---------------------------------------------------------------------------------------------- runs
    @property
    def runs(self) -> Any:
        """One row per run (pandas DataFrame). Stage v2: the ``robustness_runs.csv`` columns, one row per
        robustness run, ``success`` its final-state success; :meth:`sub_scores` turns them into the sub-scores."""
        import pandas as pd

        from scoring.robustness import RUN_COLUMNS

        columns = {"v3": V3_RUN_COLUMNS, "hw": HW_RUN_COLUMNS}.get(self.kind, RUN_COLUMNS)
        return pd.DataFrame(self.rows or [], columns=list(columns))

    def sub_scores(self, runs: Any = None) -> dict[str, float]:
        """The robustness sub-scores computed from ``runs`` (default: :attr:`runs`; a DataFrame with its columns,
        e.g. a filtered copy), by the rule ``scores.json`` is made with: model, responsiveness, delay and
        perturbation = the share of their runs that succeed; measurement and torque noise = the share of their
        levels where more than ``success_fraction`` (0.5) of the repetitions succeed (so not the share of
        successful runs); overall = the mean of the six. Several seeds: the mean over the seeds' sub-scores (the
        shared deterministic runs count for each seed). Equal to :attr:`robustness` for the runs as they are."""
        from scoring.jobs import seed_rows
        from scoring.robustness import scores_of_rows

        if self.kind != "v2" or self.rows is None:
            raise ValueError(f"sub_scores: this evaluation (stage {self.stage}, criteria {self.criteria}) has no "
                             "robustness runs")
        rows = self.rows if runs is None else runs.to_dict("records")
        per_seed = {s: scores_of_rows(seed_rows(rows, s, len(self.seeds)), self.success_fraction)
                    for s in self.seeds}
        if len(self.seeds) == 1:
            return per_seed[self.seeds[0]]
        return seed_statistics(per_seed)["mean"]

    # ---------------------------------------------------------------------------------------------- notebook
    def summary(self) -> list[tuple[str, str]]:
        """(name, value) of the headline numbers: what ``repr`` and the notebook's table show."""
        if self.kind == "v3":
            p = self.v3
            n = p["repetitions"] * len(self.seeds)
            return [("score (uptime / t_final)", f"{p['score_mean']:.3f} ± {p['score_std']:.3f} over {n} runs"),
                    ("range", f"{p['score_min']:.3f}–{p['score_max']:.3f}"),
                    ("swing-ups per run", f"{p['swingups_mean']:.1f}"), ("failed runs", str(p["n_failed"]))]
        if self.kind == "hw":
            p = self.hw
            return [("successes", f"{p['successes']}/{p['n_experiments']}"), ("best", _num(p["best"])),
                    ("mean", _num(p["mean"]))]
        out = []
        if self.performance is not None:
            out.append(("performance (RealAI)", _num(self.performance["realai_score"])))
        if self.robustness is not None:
            spread = (lambda k: f" ± {self.std[k]:.3f}") if len(self.seeds) > 1 else (lambda k: "")
            out += [(k, _num(self.robustness[k]) + spread(k)) for k in ROB_KEYS]
        if self.average is not None:
            out.append(("average", _num(self.average)))
        return out

    def __repr__(self) -> str:
        seeds = f"seed {self.seeds[0]}" if len(self.seeds) == 1 else f"{len(self.seeds)} seeds"
        if self.kind == "v2":
            parts = [f"{k} {v}" for k, v in self.summary() if k in ("performance (RealAI)", "overall", "average")]
        else:
            parts = [f"{k} {v}" for k, v in self.summary()[:2 if self.kind == "v3" else 3]]
        notes = f", {len(self.notes)} notes" if self.notes else ""
        return (f"<Evaluation {self.controller} on {self.robot}, stage {self.stage} ({seeds}): "
                f"{', '.join(parts)}{notes}>")

    def _repr_html_(self) -> str:
        esc = html.escape
        rows = "".join(f"<tr><td>{esc(k)}</td><td>{esc(v)}</td></tr>" for k, v in self.summary())
        notes = "".join(f"<li>{esc(n)}</li>" for n in self.notes)
        seeds = ", ".join(map(str, self.seeds))
        return (f"<div><b>{esc(self.controller)}</b> on {esc(self.robot)}, stage {esc(self.stage)} "
                f"(seeds {esc(seeds)})<table>{rows}</table>" + (f"<ul>{notes}</ul>" if notes else "") + "</div>")

    def compare(self) -> Any:
        """A pandas DataFrame of this result next to the stored results and the published rows of the same robot
        and stage (any kind): the rows of the table ``python -m scoring.run`` prints (:func:`scoring.compare`)."""
        from scoring.comparison import compare

        return compare(self)

    # ---------------------------------------------------------------------------------------------- files
    def to_json(self) -> str:
        """The text of ``scores.json``."""
        return json.dumps(json_safe(self.scores), indent=2) + "\n"

    def save(self, out: str | Path, plots: bool = True, nominal_plots: bool = True, skip: Iterable[str] = ()) -> Path:
        """Write the files ``python -m scoring.run`` writes into ``out`` (``nominal_plots=False``: all but the
        plots of the nominal run, :meth:`plot_nominal`; ``skip``: criteria whose robustness figure is drawn).
        Stages v3 and hw: ``scores.json`` and the per-run table (their plots are drawn by the evaluation)."""
        from scoring.chunks import rows_to_csv

        if isinstance(out, bool) or not isinstance(out, (str, os.PathLike)) or not str(out):
            raise HarnessError(f"Evaluation.save: out must be a folder's path, got {shown(out)}")
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise HarnessError(f"Evaluation.save: {shown(str(out))} exists and is not a folder")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise HarnessError(f"Evaluation.save: cannot create {shown(str(out))} ({err.strerror or err})") from None
        if self.kind != "v2":
            _write_stage_runs(self, out)
            write_atomic(out / "scores.json", self.to_json())
            return out
        if self.trajectory is not None:
            self.trajectory.save_csv(out / "trajectory.csv")
        if self.rows is not None:
            write_atomic(out / "robustness_runs.csv", rows_to_csv(self.rows))
        write_atomic(out / "scores.json", self.to_json())
        if plots:
            self.plot(out, nominal_plots, skip)
        return out

    def plot(self, out: str | Path, nominal_plots: bool = True, skip: Iterable[str] = ()) -> None:
        """The robustness plots (score_plot.png with min-max error bars over several seeds; ``skip``: criteria
        whose figure is drawn already) and, with ``nominal_plots``, timeseries.png and swingup.gif
        (:meth:`plot_nominal`)."""
        from scoring.plots import plot_robustness

        out = Path(out)
        if self.rows is not None and self.kind == "v2":
            spread = None
            if len(self.seeds) > 1:
                spread = {k: (self.min[k], self.max[k]) for k in ROB_KEYS}
            plot_robustness(self.rows, self.robustness, self.params, out, self.success_fraction, spread=spread,
                            n_seeds=len(self.seeds), skip=tuple(skip))
        if nominal_plots:
            self.plot_nominal(out)

    def plot_nominal(self, out: str | Path) -> None:
        """timeseries.png and swingup.gif of the nominal run (nothing without it)."""
        if self.trajectory is not None:
            plot_nominal(self.trajectory, self.params, Path(out))


def _write_stage_runs(ev: Evaluation, out: Path) -> None:
    columns = V3_RUN_COLUMNS if ev.kind == "v3" else HW_RUN_COLUMNS
    lines = [",".join(columns)] + [",".join(repr(r[k]) if isinstance(r[k], float) else str(r[k]) for k in columns)
                                   for r in ev.rows or []]
    write_atomic(out / ("v3_runs.csv" if ev.kind == "v3" else "hw_experiments.csv"), "\n".join(lines) + "\n")


def plot_nominal(traj: Any, params: Any, out: Path) -> None:
    from scoring.animation import animate_swingup
    from scoring.plots import plot_timeseries

    plot_timeseries(traj, params, out / "timeseries.png")
    animate_swingup(traj, params, out / "swingup.gif")
