"""The static leaderboard site: plain HTML files that open from disk (no server, no external resources).

``index.html`` holds both robots' tables and comparison charts; ``<robot>/<controller>.html`` one controller's
robustness bar chart, robustness plots, time series and swing-up animation. Images are linked relatively from the
results folder. A tiny shared script (``site.js``) records in ``body[data-images]`` how many images loaded and in ``body[data-styled]``
whether the stylesheet applied (used by the browser test; harmless otherwise).
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

from leaderboard.tables import PUBLISHED, all_tables, seeds_note
from simulator.common import write_atomic

STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0 auto;max-width:1200px;padding:16px 24px;
color:#1d232b;line-height:1.4}
h1{font-size:1.6rem;margin:.2rem 0 .6rem}h2{margin-top:2rem;border-bottom:2px solid #dde3ea;padding-bottom:4px}
table{border-collapse:collapse;margin:8px 0 16px;font-size:.9rem}th,td{padding:4px 10px;border-bottom:1px solid #e3e7ec;
text-align:right}th:first-child,td:first-child{text-align:left}th{background:#f3f5f8}tr.published td{color:#6b7380;
font-style:italic}img{max-width:100%;border:1px solid #e3e7ec;margin:4px}.charts{display:flex;flex-wrap:wrap;gap:8px}
.note{color:#555;font-size:.85rem}a{color:#0b61c4}
"""
SCRIPT = """window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images', ok + '/' + imgs.length);
  document.body.setAttribute('data-styled', getComputedStyle(document.body).maxWidth === '1200px' ? '1' : '0');
});
"""


def _page(title: str, body: str, root: str) -> str:
    """An HTML page; ``root`` is the relative path from the page to the site folder ('' or '../')."""
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<link rel=\"stylesheet\" href=\"{root}style.css\"></head>\n<body>\n{body}\n"
            f"<script src=\"{root}site.js\"></script>\n</body></html>\n")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], links: dict[str, str] | None = None,
           table_id: str = "") -> str:
    out = [f'<table id="{table_id}"><thead><tr>' + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr></thead><tbody>"]
    for r in rows:
        cls = ' class="published"' if r[0].endswith(PUBLISHED) else ""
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
