"""The static leaderboard site: plain HTML files that open from disk (no server, no external resources).

One page per stage, linked from a navigation bar on every page: ``index.html`` (stage v2) holds both robots' tables
and comparison charts, ``<robot>/<controller>.html`` one controller's robustness bar chart, robustness plots, time
series and swing-up animation; ``v3.html`` and ``hw.html`` the tables and charts of those stages, with
``<stage>/<robot>/<controller>.html`` per controller (its runs, plots and animation). Images are linked relatively from the
results folder. A tiny shared script (``site.js``) records in ``body[data-images]`` how many images loaded and in ``body[data-styled]``
whether the stylesheet applied (used by the browser test; harmless otherwise).
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

from leaderboard.store import read_runs
from leaderboard.tables import MARKED, all_tables, seeds_note
from scoring.board import results_root, stored_results
from scoring.comparison import stage_table
from simulator.common import write_atomic
from simulator.stage import Stage

STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0 auto;max-width:1200px;padding:16px 24px;
color:#1d232b;line-height:1.4}
h1{font-size:1.6rem;margin:.2rem 0 .6rem}h2{margin-top:2rem;border-bottom:2px solid #dde3ea;padding-bottom:4px}
table{border-collapse:collapse;margin:8px 0 16px;font-size:.9rem}th,td{padding:4px 10px;border-bottom:1px solid #e3e7ec;
text-align:right}th:first-child,td:first-child{text-align:left}th{background:#f3f5f8}tr.published td{color:#6b7380;
font-style:italic}img{max-width:100%;border:1px solid #e3e7ec;margin:4px}.charts{display:flex;flex-wrap:wrap;gap:8px}
.note{color:#555;font-size:.85rem}a{color:#0b61c4}
nav.stages{display:flex;gap:6px;margin:4px 0 8px}nav.stages a{padding:4px 12px;border:1px solid #dde3ea;
border-radius:4px;text-decoration:none}nav.stages a[aria-current=page]{background:#0b61c4;color:#fff}
.error{color:#a11}
"""
#: (stage name, page, label) of the navigation bar, in this order
STAGE_PAGES = (("v2", "index.html", "v2 (IROS 2024 simulation)"), ("v3", "v3.html", "v3 (ICRA 2025 global policy)"),
               ("hw", "hw.html", "hw (hardware-like)"))
SCRIPT = """window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images', ok + '/' + imgs.length);
  document.body.setAttribute('data-styled', getComputedStyle(document.body).maxWidth === '1200px' ? '1' : '0');
});
"""


def stage_page(stage: str) -> str:
    """The file name of a stage's page in the site folder."""
    return next((page for name, page, _ in STAGE_PAGES if name == stage), f"{stage}.html")


def _nav(current: str, root: str) -> str:
    """The navigation bar between the stage pages (``current`` marked)."""
    items = list(STAGE_PAGES) + ([] if any(n == current for n, _, _ in STAGE_PAGES) else [(current, stage_page(current),
                                                                                          current)])
    links = [f'<a href="{root}{page}"' + (' aria-current="page"' if name == current else "") + f">{html.escape(label)}</a>"
             for name, page, label in items]
    return '<nav class="stages" aria-label="stages">' + "".join(links) + "</nav>"


def _page(title: str, body: str, root: str, stage: str = "v2") -> str:
    """An HTML page with the stage navigation; ``root`` is the relative path from the page to the site folder
    ('', '../' or '../../')."""
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<link rel=\"stylesheet\" href=\"{root}style.css\"></head>\n<body>\n{_nav(stage, root)}\n{body}\n"
            f"<script src=\"{root}site.js\"></script>\n</body></html>\n")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], links: dict[str, str] | None = None,
           table_id: str = "") -> str:
    out = [f'<table id="{table_id}"><thead><tr>' + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr></thead><tbody>"]
    for r in rows:
        cls = ' class="published"' if r[0].endswith(MARKED) else ""
        first = html.escape(r[0])
        if links and r[0] in links:
            first = f'<a href="{links[r[0]]}">{first}</a>'
        out.append(f"<tr{cls}><td>{first}</td>" + "".join(f"<td>{html.escape(c)}</td>" for c in r[1:]) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _rel(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target, start)).as_posix()


def build_site(site: Path, results_dir: Path, charts_dir: Path, results: dict[str, dict[str, dict]],
               published: dict[str, dict[str, dict]]) -> list[Path]:
    """Write the site; ``results[robot][controller]`` are scores.json contents. Returns the pages written."""
    pages = []
    body = ["<h1>Double pendulum swing-up leaderboard (stage v2)</h1>",
            ('<p class="note">Computed by this harness (seeded, bit-reproducible). Rows marked '
            '<i>(published v2)</i> are the reference leaderboard\'s published numbers, shown for comparison only.</p>')]
    for robot, res in results.items():
        tables = all_tables(res, published.get(robot, {}))
        if seeds_note(res):
            body.append(f'<p class="note" id="{robot}-seeds">{html.escape(seeds_note(res))}</p>')
        links = {name: f"{robot}/{name}.html" for name in res}
        body.append(f"<h2 id=\"{robot}\">{robot.capitalize()}</h2>")
        body.append("<h3>Scores</h3>" + _table(*tables["summary"], links=links, table_id=f"{robot}-summary"))
        body.append("<h3>Performance criteria</h3>" + _table(*tables["performance"], links=links,
                                                             table_id=f"{robot}-performance"))
        body.append("<h3>Robustness criteria</h3>" + _table(*tables["robustness"], links=links,
                                                            table_id=f"{robot}-robustness"))
        charts = [charts_dir / f"{robot}_robustness_bars.png", charts_dir / f"{robot}_perf_vs_rob.png"]
        body.append('<div class="charts">' + "".join(
            f'<img src="{_rel(c, site)}" alt="{c.stem}">' for c in charts if c.exists()) + "</div>")
        for name, scores in res.items():
            pages.append(_controller_page(site, results_dir, robot, name, scores))
    index = site / "index.html"
    write_atomic(site / "style.css", STYLE.lstrip())
    write_atomic(site / "site.js", SCRIPT)
    write_atomic(index, _page("Double pendulum leaderboard", "\n".join(body), ""))
    return [index, *pages]


def _controller_page(site: Path, results_dir: Path, robot: str, name: str, scores: dict) -> Path:
    folder = results_dir / robot / name
    page = site / robot / f"{name}.html"
    perf, rob = scores.get("performance") or {}, scores.get("robustness") or {}
    body = [f'<p><a href="../index.html">&larr; leaderboard</a></p><h1>{html.escape(name)} on the {robot}</h1>']
    if perf:
        body.append(_table(("criterion", "value"), [[k, f"{v:.4g}" if isinstance(v, float) else str(v)]
                                                    for k, v in perf.items()], table_id="performance"))
    if rob:
        std = scores.get("std") or {}
        body.append(_table(("robustness criterion", "score" if not std else f"mean ± std over {len(scores['seeds'])} seeds"),
                           [[k, f"{v:.3f}" + (f" ± {std[k]:.3f}" if k in std else "")] for k, v in rob.items()],
                           table_id="robustness"))
    images = ["score_plot.png", "timeseries.png", "swingup.gif", "model_robustness.png", "meas_noise_robustness.png",
              "u_noise_robustness.png", "u_responsivenesses.png", "delay_robustness.png"]
    body.append('<div class="charts">' + "".join(
        f'<img src="{_rel(folder / img, page.parent)}" alt="{img}">' for img in images if (folder / img).exists())
        + "</div>")
    write_atomic(page, _page(f"{name} / {robot}", "\n".join(body), "../"))
    return page


# ------------------------------------------------------------------------------------------ stages v3 and hw
STAGE_NOTES = {
    "v3": ("60 s from the hanging state; {n_resets} times a PID drives both joints to a random pose for {reset_length:g} s; "
           "score = time with the end effector up / {t_final:g} s. Our rows: the mean ± std over all runs (seeds × "
           "repetitions, each its own seeded reset schedule) of the score and of the swing-up count, with the "
           "controller's passive-joint torque limited as the column says. Rows marked <i>(published v3)</i> are the "
           "ICRA 2025 leaderboard's published numbers (one unseeded run each, the controller's passive torque "
           "applied), shown for comparison only."),
    "hw": ("Our hardware-like stage, simulated: the identified plant (friction, motor inertia), {n_experiments} "
           "experiments of {t_final:g} s with torque pulses on both joints, velocity noise and a delay; the "
           "real-hardware RealAI score per experiment; successes, best and mean score. Rows marked "
           "<i>(measured on the robot)</i> are the published real-robot results of the IROS 2024 final: "
           "<b>measured on the robot</b>, not simulated, shown beside ours for orientation only."),
}
STAGE_IMAGES = {"v3": ("v3_uptime.png", "v3_timeseries.png", "swingup.gif"),
                "hw": ("hw_scores.png", "timeseries.png", "swingup.gif")}


def build_stage_site(site: Path, results_dir: Path, charts_dir: Path, stage: Stage, results: dict[str, dict[str, dict]],
                     ) -> list[Path]:
    """The page of a v3 / hw stage (``<stage>.html``) and its controller pages; ``results[robot][controller]`` are
    scores.json contents, stored under ``results_dir/<robot>/<controller>``. Returns the pages written."""
    cfg = stage.v3 if stage.kind == "v3" else stage.hw
    pages = []
    body = [f"<h1>Double pendulum swing-up leaderboard (stage {html.escape(stage.name)})</h1>",
            f'<p class="note" id="stage-note">{STAGE_NOTES[stage.kind].format(t_final=stage.t_final, **cfg)}</p>']
    if not any(results.values()):
        body.append(f'<p class="note" id="not-built">Not built yet: <code>python -m leaderboard.build --stage '
                    f'{html.escape(stage.name)}</code></p>')
    for robot, res in results.items():
        links = {name: f"{stage.name}/{robot}/{name}.html" for name in res}
        body.append(f'<h2 id="{robot}">{robot.capitalize()}</h2>')
        body.append(_table(*stage_table(stage, res, robot), links=links, table_id=f"{stage.name}-{robot}"))
        chart = charts_dir / f"{stage.name}_{robot}_scores.png"
        if chart.exists():
            body.append(f'<div class="charts"><img src="{_rel(chart, site)}" alt="{chart.stem}"></div>')
        for name, scores in res.items():
            pages.append(_stage_controller_page(site, results_dir, stage, robot, name, scores))
    page = site / stage_page(stage.name)
    write_atomic(site / "style.css", STYLE.lstrip())
    write_atomic(site / "site.js", SCRIPT)
    write_atomic(page, _page(f"Double pendulum leaderboard, stage {stage.name}", "\n".join(body), "", stage.name))
    return [page, *pages]


def _stage_controller_page(site: Path, results_dir: Path, stage: Stage, robot: str, name: str, scores: dict) -> Path:
    folder = results_dir / robot / name
    page = site / stage.name / robot / f"{name}.html"
    body = [f'<p><a href="../../{stage_page(stage.name)}">&larr; stage {html.escape(stage.name)} leaderboard</a></p>',
            f"<h1>{html.escape(name)} on the {robot} (stage {html.escape(stage.name)})</h1>"]
    if scores.get("error"):
        body.append(f'<p class="error" id="error">Could not be evaluated on this stage, every run scored 0: '
                    f'{html.escape(scores["error"])}</p>')
    part = scores.get(stage.kind) or {}
    body.append(_table(("summary", "value"), [[k, f"{v:.4g}" if isinstance(v, float) else str(v)]
                                              for k, v in part.items()], table_id="summary"))
    header, rows = read_runs(folder, stage.kind)
    if rows:
        body.append(_table(header, rows, table_id="runs"))
    body.append('<div class="charts">' + "".join(
        f'<img src="{_rel(folder / img, page.parent)}" alt="{img}">' for img in STAGE_IMAGES[stage.kind]
        if (folder / img).exists()) + "</div>")
    write_atomic(page, _page(f"{name} / {robot} / {stage.name}", "\n".join(body), "../../", stage.name))
    return page


def refresh_other_pages(out: Path, current: str) -> list[Path]:
    """Rewrite the other standard stages' pages from their stored results (nothing is scored; every robot of the
    stage that has one), so that the navigation of every page leads somewhere; a stage with no stored result gets a
    page that says so."""
    import json

    from controllers.registry import CONTROLLERS
    from scoring.board import published
    from simulator.stage import load_stage

    pages: list[Path] = []
    for name, _, _ in STAGE_PAGES:
        if name == current:
            continue
        stage = load_stage(name)
        if stage.kind == "v2":
            res = {robot: {c: json.loads((out / "results" / robot / c / "scores.json").read_text()) for c in CONTROLLERS
                           if (out / "results" / robot / c / "scores.json").is_file()} for robot in stage.robots}
            pages += build_site(out / "site", out / "results", out / "charts", {r: v for r, v in res.items() if v},
                                published())
        else:
            res = stored_results(out, stage, list(stage.robots))
            pages += build_stage_site(out / "site", results_root(out, stage), out / "charts", stage,
                                      {r: v for r, v in res.items() if v})
    return pages
