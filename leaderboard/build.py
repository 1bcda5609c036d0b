"""``python -m leaderboard.build``: every registered controller on each robot, as tables, charts and a static site.

    python -m leaderboard.build [--robots pendubot acrobot] [--controllers tvlqr mcpilco ...] [--out DIR]
                                [--jobs N] [--seed 0] [--force]

For each (robot, controller) it runs ``scoring.run`` into ``<out>/results/<robot>/<controller>/`` unless the stored
result's inputs (stage, seed, and a hash of the code and data the controller depends on) are unchanged, in which
case it is reused. Then it writes the tables (``<out>/tables/*.md|csv``), the comparison charts (``<out>/charts``)
and the site (``<out>/site/index.html``), and refreshes the tables in README.md (default ``--out`` only).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import yaml

from simulator.errors import HarnessError
from simulator.trajectory import write_atomic

ROOT = Path(__file__).resolve().parents[1]
#: what every result depends on (the gymnasium env and the simulator CLI do not enter any score)
COMMON = ["simulator/parameters.py", "simulator/plant.py", "simulator/integrators.py", "simulator/disturbances.py",
          "simulator/simulate.py", "simulator/stage.py", "simulator/trajectory.py", "simulator/errors.py",
          "simulator/data", "simulator/stages", "scoring/robustness.py", "scoring/performance.py", "scoring/runner.py", "scoring/run.py",
          "controllers/base.py", "controllers/registry.py", "controllers/lqr.py", "controllers/lqr.yml",
          "controllers/roa.py", "controllers/switching.py", "controllers/data"]
DEPENDS = {
    "lqr": [],
    "tvlqr": ["controllers/tvlqr.py", "controllers/tvlqr.yml", "controllers/riccati.py", "controllers/ilqr"],
    "ilqr_riccati": ["controllers/riccati.py", "controllers/riccati.yml", "controllers/ilqr"],
    "ilqr_mpc": ["controllers/ilqr"],
    "mcpilco": ["controllers/mcpilco", "trained_policies"],
    "mcpilco_report": ["controllers/mcpilco", "trained_policies"],
}
README_START, README_END = "<!-- leaderboard:start -->", "<!-- leaderboard:end -->"


def input_fingerprint(name: str, robot: str, stage: str, seed: int) -> str:
    h = hashlib.sha256(json.dumps([name, robot, stage, seed]).encode())
    for rel in COMMON + DEPENDS.get(name, [f"controllers/{name}.py", f"controllers/{name}.yml"]):
        path = ROOT / rel
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for p in files:
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc",) and p.name != "README.md":
                h.update(str(p.relative_to(ROOT)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def score_one(name: str, robot: str, folder: Path, seed: int, jobs: int, stage: str, force: bool) -> dict | None:
    """Stored scores when their inputs are unchanged, else a fresh ``scoring.run``. None if it failed."""
    from scoring import run as scoring_run

    fp = input_fingerprint(name, robot, stage, seed)
    inputs = folder / "inputs.json"
    scores = folder / "scores.json"
    if not force and inputs.is_file() and scores.is_file() and json.loads(inputs.read_text()).get("fingerprint") == fp:
        print(f"[{robot}/{name}] unchanged, reusing stored result")
        return json.loads(scores.read_text())
    print(f"[{robot}/{name}] scoring ...", flush=True)
    t0 = time.perf_counter()
    code = scoring_run.main(["--controller", name, "--robot", robot, "--out", str(folder), "--seed", str(seed),
                             "--jobs", str(jobs), "--stage", stage, "--quiet"])
    if code != 0 or not scores.is_file():
        print(f"[{robot}/{name}] failed (exit {code}); left out of the tables", file=sys.stderr)
        return None
    write_atomic(inputs, json.dumps({"fingerprint": fp, "seed": seed, "stage": stage,
                                     "wall_s": round(time.perf_counter() - t0, 1)}, indent=1) + "\n")
    return json.loads(scores.read_text())


def update_readme(tables_md: str) -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    if README_START in text and README_END in text:
        head, rest = text.split(README_START, 1)
        _, tail = rest.split(README_END, 1)
        write_atomic(readme, head + README_START + "\n" + tables_md + README_END + tail)


def main(argv: list[str] | None = None) -> int:
    from controllers.registry import CONTROLLERS, is_available
    from leaderboard.charts import performance_vs_robustness, robustness_bars
    from leaderboard.site import build_site
    from leaderboard.tables import all_tables, csv_text, markdown

    ap = argparse.ArgumentParser(prog="python -m leaderboard.build", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", nargs="+", default=["pendubot", "acrobot"])
    ap.add_argument("--controllers", nargs="+", default=None,
                    help="(re)score only these (default: every registered controller); the tables keep the others' stored results")
    ap.add_argument("--out", default=str(ROOT / "leaderboard"))
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stage", default="v2")
    ap.add_argument("--force", action="store_true", help="recompute even when the inputs are unchanged")
    args = ap.parse_args(argv)
    try:
        from simulator.stage import load_stage

        stage = load_stage(args.stage)
        for robot in args.robots:
            stage.robot_parameters(robot)
        names = args.controllers or list(CONTROLLERS)
        unknown = [n for n in names if n not in CONTROLLERS]
        if unknown:
            raise HarnessError(f"unknown controller '{unknown[0]}' (valid: {', '.join(CONTROLLERS)})")
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    published = yaml.safe_load((ROOT / "leaderboard" / "published_v2.yml").read_text())
    results: dict[str, dict[str, dict]] = {}
    for robot in args.robots:
        results[robot] = {}
        for name in CONTROLLERS:
            folder = out / "results" / robot / name
            if name not in names:  # not asked for: its stored result (if any) still belongs in the tables
                if (folder / "scores.json").is_file():
                    results[robot][name] = json.loads((folder / "scores.json").read_text())
                continue
            if not is_available(name):
                print(f"[{robot}/{name}] not implemented yet, left out")
                continue
            scores = score_one(name, robot, folder, args.seed, args.jobs, stage.name, args.force)
            if scores is not None:
                results[robot][name] = scores
    md_parts = []
    for robot, res in results.items():
        tables = all_tables(res, published.get(robot, {}))
        md_parts.append(f"### {robot.capitalize()}\n")
        for kind, (header, rows) in tables.items():
            write_atomic(out / "tables" / f"{robot}_{kind}.md", markdown(header, rows))
            write_atomic(out / "tables" / f"{robot}_{kind}.csv", csv_text(header, rows))
            md_parts.append(markdown(header, rows))
        robustness_bars(robot, res, out / "charts" / f"{robot}_robustness_bars.png")
        performance_vs_robustness(robot, res, published.get(robot, {}), out / "charts" / f"{robot}_perf_vs_rob.png")
    pages = build_site(out / "site", out / "results", out / "charts", results, published)
    if out.resolve() == (ROOT / "leaderboard").resolve():
        update_readme("\n".join(md_parts))
    print(f"wrote {len(pages)} pages; open {out / 'site' / 'index.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
