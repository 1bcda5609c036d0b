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

import csv
import functools
import json
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Any

from leaderboard.tables import MEASURED, PUBLISHED_V3
from simulator.common import HarnessError, one_line, write_atomic
from simulator.stage import Stage

#: the scoring code of these stages (besides build.COMMON, which every result depends on)
STAGE_CODE = ["scoring/v3.py", "scoring/v3_resets.py", "scoring/hw.py", "scoring/stages_cli.py"]
#: what one evaluation writes into its folder (cleared before a failure row is written)
OUTPUTS = ("scores.json", "v3_runs.csv", "hw_experiments.csv", "trajectory.csv", "v3_timeseries.png",
           "v3_uptime.png", "hw_scores.png", "timeseries.png", "swingup.gif")
PUBLISHED_FILE = {"v3": "published_v3.yml", "hw": "published_hw.yml"}


@functools.cache
def published(kind: str) -> dict[str, Any]:
    """The published rows of a stage kind (``published_v3.yml`` / ``published_hw.yml``; ships in the wheel)."""
    from simulator.yaml_loader import load_yaml

    if kind not in PUBLISHED_FILE:
        return {}
    text = resources.files("leaderboard").joinpath(PUBLISHED_FILE[kind]).read_text()
    return load_yaml(text, f"leaderboard/{PUBLISHED_FILE[kind]}") or {}


def default_runs(stage: Stage) -> int:
    return int(stage.v3["repetitions"] if stage.kind == "v3" else stage.hw["n_experiments"])


def results_root(out: Path, stage: Stage) -> Path:
    return out / "results" / stage.name


def failure_scores(name: str, robot: str, stage: Stage, seeds: list[int], runs: int, reason: str) -> dict:
    """The scores.json of a controller that could not be built or run on the stage: every run scored 0."""
    if stage.kind == "v3":
        part: dict[str, Any] = {k: 0.0 for k in ("score_mean", "score_std", "score_min", "score_max", "uptime_mean",
                                                 "swingups_mean", "swingups_std")}
        part |= {"n_failed": runs * len(seeds), "controller_passive_limit": float(stage.v3["controller_passive_limit"]),
                 "repetitions": runs}
    else:
        part = {"successes": 0, "n_experiments": runs, "best": 0.0, "mean": 0.0}
    return {"robot": robot, "controller": name, "stage": stage.name, "stage_sha256": stage.sha256, "kind": stage.kind,
            "seeds": seeds, stage.kind: part, "error": reason}


def read_json(path: Path) -> dict | None:
    """A stored JSON object, or None when the file is missing or unreadable (then it is rescored / left out)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def score_one(name: str, robot: str, folder: Path, stage: Stage, seeds: list[int], runs: int | None,
              force: bool) -> dict:
    """Stored scores when their inputs are unchanged, else a fresh evaluation (a failure row if it fails)."""
    from leaderboard.build import input_fingerprint
    from scoring.stages_cli import evaluate_stage

    n_runs = default_runs(stage) if runs is None else runs
    key = f"{stage.kind}:{stage.name}:{stage.sha256}:runs={n_runs}"
    fp = input_fingerprint(name, robot, key, seeds[0] if len(seeds) == 1 else seeds, extra_files=STAGE_CODE)
    inputs, stored = read_json(folder / "inputs.json"), read_json(folder / "scores.json")
    if not force and inputs and stored and inputs.get("fingerprint") == fp:
        print(f"[{stage.name} {robot}/{name}] unchanged, reusing stored result")
        return stored
    print(f"[{stage.name} {robot}/{name}] scoring ...", flush=True)
    t0 = time.perf_counter()
    try:
        scores = evaluate_stage(name, robot, stage, seeds, folder, plots=True, quiet=not sys.stderr.isatty(),
                                runs=runs)
    except HarnessError as err:  # e.g. a controller that cannot be built for this stage's plant
        reason = one_line(err)
        print(f"[{stage.name} {robot}/{name}] failed ({reason}); scored 0", file=sys.stderr)
        for f in OUTPUTS:
            (folder / f).unlink(missing_ok=True)
        scores = failure_scores(name, robot, stage, seeds, n_runs, reason)
        write_atomic(folder / "scores.json", json.dumps(scores, indent=1))
    record = {"fingerprint": fp, "stage": stage.name, "stage_sha256": stage.sha256, "runs": n_runs,
              "wall_s": round(time.perf_counter() - t0, 1)}
    record |= {"seed": seeds[0]} if len(seeds) == 1 else {"seeds": seeds}
    write_atomic(folder / "inputs.json", json.dumps(record, indent=1) + "\n")
    return scores


def stored_results(out: Path, stage: Stage, robots: list[str]) -> dict[str, dict[str, dict]]:
    """``{robot: {controller: scores}}`` of the stored results of a stage, in registry order."""
    from controllers.registry import CONTROLLERS

    res: dict[str, dict[str, dict]] = {}
    for robot in robots:
        res[robot] = {}
        for name in CONTROLLERS:
            scores = read_json(results_root(out, stage) / robot / name / "scores.json")
            if scores and isinstance(scores.get(stage.kind), dict):
                res[robot][name] = scores
    return res


# ------------------------------------------------------------------------------------------------------ tables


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


def scores_chart(stage: Stage, robot: str, results: dict[str, dict], path: Path) -> Path:
    """Bars of ours (v3: mean ± std; hw: mean score, successes at the bottom) and the published rows (hatched)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    bars = chart_bars(stage, robot, results)
    fig = Figure(figsize=(8, 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.3, 0.9, 0.6))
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
    ax.set_xticks(x, [b[0] for b in bars], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("score (uptime / t_final)" if stage.kind == "v3" else "mean score")
    ax.set_title(f"{robot}: stage {stage.name}" + (" (mean ± std over the runs)" if stage.kind == "v3" else
                                                   " (successes at the bottom)"))
    ax.legend(fontsize=8, loc="upper right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def read_runs(folder: Path, kind: str) -> tuple[list[str], list[list[str]]]:
    """The per-run table of a result (v3_runs.csv / hw_experiments.csv), numbers shortened for the page."""
    path = folder / ("v3_runs.csv" if kind == "v3" else "hw_experiments.csv")
    if not path.is_file():
        return [], []
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))

    def short(v: str) -> str:
        try:
            return v if v.lstrip("-").isdigit() else f"{float(v):.4g}"
        except ValueError:
            return v

    return rows[0], [[short(v) for v in r] for r in rows[1:]]


# -------------------------------------------------------------------------------------------------------- build
def build_stage(stage: Stage, robots: list[str], names: list[str], out: Path, seeds: list[int], runs: int | None,
                force: bool, update_readme: bool) -> int:
    """Score, tabulate and publish one v3 / hw stage (module docstring). Returns the exit status."""
    from controllers.registry import CONTROLLERS, is_available
    from leaderboard.site import build_stage_site, refresh_other_pages
    from leaderboard.tables import csv_text, markdown

    # the robots not asked for keep their stored results on the page and in the tables
    stored = stored_results(out, stage, list(dict.fromkeys([*robots, *stage.robots])))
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
        results[robot] = {n: results[robot][n] for n in CONTROLLERS if n in results[robot]}
    md_parts = []
    for robot, res in results.items():
        header, rows = stage_table(stage, res, robot)
        write_atomic(out / "tables" / f"{stage.name}_{robot}.md", markdown(header, rows))
        write_atomic(out / "tables" / f"{stage.name}_{robot}.csv", csv_text(header, rows))
        md_parts.append(f"#### {robot.capitalize()} ({stage.name})\n\n" + markdown(header, rows))
        scores_chart(stage, robot, res, out / "charts" / f"{stage.name}_{robot}_scores.png")
    pages = build_stage_site(out / "site", results_root(out, stage), out / "charts", stage, results)
    pages += refresh_other_pages(out, stage.name)
    if update_readme:
        from leaderboard.build import update_readme as write_readme

        write_readme("\n".join(md_parts), markers=readme_markers(stage.name))
    print(f"wrote {len(pages)} pages; open {out / 'site' / f'{stage.name}.html'}")
    return 0


def readme_markers(stage_name: str) -> tuple[str, str]:
    return f"<!-- leaderboard-{stage_name}:start -->", f"<!-- leaderboard-{stage_name}:end -->"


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
