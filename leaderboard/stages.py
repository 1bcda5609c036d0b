"""The leaderboards of the stages without robustness sweeps: ``python -m leaderboard.build --stage v3|hw``.

Every registered controller (``controllers.registry.CONTROLLERS``) is scored on the stage on each robot
(:func:`scoring.stages_cli.evaluate_stage`, the code behind ``python -m scoring.run --stage v3|hw``) into
``<out>/results/<stage>/<robot>/<controller>/``, beside the v2 results of ``<out>/results/<robot>/``. A stored
result is reused while its inputs are unchanged (``inputs.json``: a hash of the stage file, the seeds, the number
of runs, the harness code, the stage's scoring code and the controller's declared input files). A controller that
cannot be built or run on the stage gets a failure row scored 0 (its reason in the table), never a crash.

Tables: ``<out>/tables/<stage>_<robot>.md|csv``; charts ``<out>/charts/<stage>_<robot>_scores.png``; the stage's
page of the site ``<out>/site/<stage>.html`` (and one page per controller under ``<out>/site/<stage>/<robot>/``).
v3 rows: the mean ± std over all runs (seeds x repetitions) of the uptime score and of the swing-up count, beside
the published v3 rows (``published_v3.yml``, one unseeded run each). hw rows: successes, best and mean score over the
experiments, beside the published real-robot results (``published_hw.yml``), marked "measured on the robot".
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from leaderboard.site import build_stage_site, refresh_other_pages
from leaderboard.store import input_fingerprint
from leaderboard.tables import csv_text, markdown
from scoring.board import published, read_json, results_root, stored_results
from scoring.comparison import stage_table
from simulator.common import HarnessError, one_line, write_atomic
from simulator.stage import Stage

#: the scoring code of these stages (besides store.COMMON, which every result depends on)
STAGE_CODE = ["scoring/v3.py", "scoring/v3_resets.py", "scoring/hw.py", "scoring/stages_cli.py"]
#: what one evaluation writes into its folder (cleared before a failure row is written)
OUTPUTS = ("scores.json", "v3_runs.csv", "hw_experiments.csv", "trajectory.csv", "v3_timeseries.png",
           "v3_uptime.png", "hw_scores.png", "timeseries.png", "swingup.gif")
def default_runs(stage: Stage) -> int:
    return int(stage.v3["repetitions"] if stage.kind == "v3" else stage.hw["n_experiments"])


def failure_scores(name: str, robot: str, stage: Stage, seeds: list[int], runs: int, reason: str) -> dict:
    """The scores.json of a controller that could not be built or run on the stage: every run scored 0."""
    from scoring.machine import machine

    if stage.kind == "v3":
        part: dict[str, Any] = {k: 0.0 for k in ("score_mean", "score_std", "score_min", "score_max", "uptime_mean",
                                                 "swingups_mean", "swingups_std")}
        part |= {"n_failed": runs * len(seeds), "controller_passive_limit": float(stage.v3["controller_passive_limit"]),
                 "repetitions": runs}
    else:
        part = {"successes": 0, "n_experiments": runs, "best": 0.0, "mean": 0.0}
    return {"robot": robot, "controller": name, "stage": stage.name, "stage_sha256": stage.sha256, "kind": stage.kind,
            "seeds": seeds, stage.kind: part, "error": reason, "machine": machine()}


def score_one(name: str, robot: str, folder: Path, stage: Stage, seeds: list[int], runs: int | None,
              force: bool, spec: str | None = None) -> dict:
    """Stored scores when their inputs are unchanged, else a fresh evaluation (a failure row if it fails).
    ``spec``: a user's ``path/file.py:NAME`` shown as ``name``, scored afresh every time."""
    from scoring.machine import reuse_note

    n_runs = default_runs(stage) if runs is None else runs
    if spec is not None:
        print(f"[{stage.name} {robot}/{name}] scoring {spec} ...", flush=True)
        return _evaluated(spec, name, robot, folder, stage, seeds, runs, n_runs)
    key = f"{stage.kind}:{stage.name}:{stage.sha256}:runs={n_runs}"
    fp = input_fingerprint(name, robot, key, seeds[0] if len(seeds) == 1 else seeds, extra_files=STAGE_CODE)
    inputs, stored = read_json(folder / "inputs.json"), read_json(folder / "scores.json")
    if not force and inputs and stored and inputs.get("fingerprint") == fp:
        print(f"[{stage.name} {robot}/{name}] unchanged, reusing stored result{reuse_note(stored)}")
        return stored
    print(f"[{stage.name} {robot}/{name}] scoring ...", flush=True)
    t0 = time.perf_counter()
    scores = _evaluated(name, name, robot, folder, stage, seeds, runs, n_runs)
    record = {"fingerprint": fp, "stage": stage.name, "stage_sha256": stage.sha256, "runs": n_runs,
              "wall_s": round(time.perf_counter() - t0, 1)}
    record |= {"seed": seeds[0]} if len(seeds) == 1 else {"seeds": seeds}
    write_atomic(folder / "inputs.json", json.dumps(record, indent=1) + "\n")
    return scores




def _evaluated(spec: str, name: str, robot: str, folder: Path, stage: Stage, seeds: list[int], runs: int | None,
               n_runs: int) -> dict:
    """:func:`scoring.stages_cli.evaluate_stage` into ``folder``, or a failure row scored 0 if it fails."""
    from controllers.registry import is_file_spec
    from scoring.stages_cli import evaluate_stage

    try:
        return evaluate_stage(spec, robot, stage, seeds, folder, plots=True, quiet=not sys.stderr.isatty(),
                              runs=runs, file_spec=is_file_spec(spec))
    except HarnessError as err:  # e.g. a controller that cannot be built for this stage's plant
        reason = one_line(err)
        print(f"[{stage.name} {robot}/{name}] failed ({reason}); scored 0", file=sys.stderr)
        for f in OUTPUTS:
            (folder / f).unlink(missing_ok=True)
        scores = failure_scores(name, robot, stage, seeds, n_runs, reason)
        write_atomic(folder / "scores.json", json.dumps(scores, indent=1))
        return scores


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


def scores_chart(stage: Stage, robot: str, results: dict[str, dict], path: Path) -> Path:
    fig = scores_figure(stage, robot, results)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def scores_figure(stage: Stage, robot: str, results: dict[str, dict]) -> Any:
    """Bars of ours (v3: mean ± std; hw: mean score, successes at the bottom) and the published rows (hatched); the
    names upright below the bars (no two overprint), constrained layout (nothing leaves the figure)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    bars = chart_bars(stage, robot, results)
    fig = Figure(figsize=(8, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = np.arange(len(bars))
    for is_pub, style in ((False, {"color": "#3b75af", "label": "ours"}),
                          (True, {"color": "white", "edgecolor": "grey", "hatch": "//",
                                  "label": "published v3" if stage.kind == "v3" else "measured on the robot"})):
        idx = [i for i, b in enumerate(bars) if b[4] == is_pub]
        if idx:
            err = [bars[i][2] for i in idx]
            ax.bar(x[idx], [bars[i][1] for i in idx], 0.7, yerr=None if None in err else err, capsize=3, **style)
    for i, b in enumerate(bars):
        if b[3]:
            ax.annotate(b[3], (i, 0.01), ha="center", fontsize=7)
    ax.set_xticks(x, [b[0] for b in bars], rotation=90, fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("score (uptime / t_final)" if stage.kind == "v3" else "mean score")
    ax.set_title(f"{robot}: stage {stage.name}" + (" (mean ± std over the runs)" if stage.kind == "v3" else
                                                   " (successes at the bottom)"))
    ax.legend(fontsize=8, loc="upper right")
    return fig


# -------------------------------------------------------------------------------------------------------- build
def build_stage(stage: Stage, robots: list[str], names: list[str], out: Path, seeds: list[int], runs: int | None,
                force: bool, users: dict[str, str] | None = None) -> int:
    """Score, tabulate and publish one v3 / hw stage (module docstring). Returns the exit status. ``users``:
    {label: path/file.py:NAME} of a user's controllers, scored afresh beside the stored rows (those of ``out``,
    else the repository's)."""
    from controllers.registry import CONTROLLERS, is_available
    from leaderboard.store import ROOT

    users = users or {}
    # the robots not asked for keep their stored results on the page and in the tables
    stored = stored_results(out, stage, list(dict.fromkeys([*robots, *stage.robots])))
    if users:
        repo = stored_results(ROOT / "leaderboard", stage, list(stored))
        stored = {robot: res or repo[robot] for robot, res in stored.items()}
    results = {robot: res for robot, res in stored.items() if res or robot in robots}
    for robot in robots:
        for name in CONTROLLERS:
            if name not in names:  # not asked for: its stored result (if any) stays in the tables
                continue
            if not is_available(name):
                print(f"[{stage.name} {robot}/{name}] not implemented yet, left out")
                continue
            folder = results_root(out, stage) / robot / name
            results[robot][name] = score_one(name, robot, folder, stage, seeds, runs, force)
        for label, spec in users.items():
            folder = results_root(out, stage) / robot / label
            results[robot][label] = score_one(label, robot, folder, stage, seeds, runs, force, spec=spec)
        results[robot] = {n: results[robot][n] for n in [*CONTROLLERS, *users] if n in results[robot]}
    for robot, res in results.items():
        header, rows = stage_table(stage, res, robot)
        write_atomic(out / "tables" / f"{stage.name}_{robot}.md", markdown(header, rows))
        write_atomic(out / "tables" / f"{stage.name}_{robot}.csv", csv_text(header, rows))
        scores_chart(stage, robot, res, out / "charts" / f"{stage.name}_{robot}_scores.png")
    pages = build_stage_site(out / "site", results_root(out, stage), out / "charts", stage, results)
    pages += refresh_other_pages(out, stage.name)
    print(f"wrote {len(pages)} pages; open {out / 'site' / f'{stage.name}.html'}")
    return 0


def check_runs(stage: Stage, repetitions: int | None, experiments: int | None) -> int | None:
    """The number of runs asked for (None: the stage file's), or a one-line error for a flag of another stage."""
    if repetitions is not None and stage.kind != "v3":
        raise HarnessError(f"--repetitions is for a v3-kind stage, not {stage.name} (kind {stage.kind})")
    if experiments is not None and stage.kind != "hw":
        raise HarnessError(f"--experiments is for an hw-kind stage, not {stage.name} (kind {stage.kind})")
    runs = repetitions if repetitions is not None else experiments
    if runs is not None and runs < 1:
        raise HarnessError(f"--{'repetitions' if repetitions is not None else 'experiments'} must be >= 1, got {runs}")
    return runs
