"""``python -m leaderboard.build``: every registered controller on each robot, as tables, charts and a static site.

    python -m leaderboard.build [--robots pendubot acrobot] [--controllers tvlqr mcpilco ...] [--out DIR]
                                [--jobs N] [--seed 0 | --seeds 0-4] [--scheduler local:N|tcp://HOST:8786] [--force]
    python -m leaderboard.build --stage v3|hw [--repetitions K | --experiments N] [...]  (leaderboard/stages.py)
    python -m leaderboard.build --controllers my_ctl.py:CONTROLLER [--label mine] --out my_board

A user's controller (``path/file.py:NAME`` among ``--controllers``, named ``--label`` or ``file.NAME`` in the
tables) is scored afresh on every build into ``<out>/results/<robot>/<label>/`` and joins the tables, charts and
site beside the stored results of the registered controllers (read from ``<out>``, else from the repository's
``leaderboard/results``).

For each (robot, controller) it scores the controller (:func:`scoring.evaluate`, over ``--seeds`` when given: the
tables then rank by the mean and show mean ± std) into ``<out>/results/<robot>/<controller>/`` unless the stored
result's inputs (stage, seeds, and a hash of the harness code and of the input files the controller declares in
the registry, ``controllers.registry.INPUTS``) are unchanged, in which case it is reused. With ``--scheduler`` all
the (robot, controller, seed) evaluations are spread over one Dask cluster at once. Then it writes the tables
(``<out>/tables/*.md|csv``), the comparison charts (``<out>/charts``) and the site (``<out>/site/index.html``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from leaderboard.store import COMMON, ROOT, input_fingerprint
from simulator.common import HarnessError, one_line, write_atomic

__all__ = ["COMMON", "input_fingerprint", "main", "score_one"]


def score_one(name: str, robot: str, folder: Path, seeds: list[int], jobs: int, stage: str, force: bool,
              scheduler: Any = None) -> dict | None:
    """Stored scores when their inputs are unchanged, else a fresh evaluation. None if it failed."""
    from scoring.machine import reuse_note

    seed_key: int | list[int] = seeds[0] if len(seeds) == 1 else seeds
    fp = input_fingerprint(name, robot, stage, seed_key)
    inputs = folder / "inputs.json"
    scores = folder / "scores.json"
    if not force and inputs.is_file() and scores.is_file() and json.loads(inputs.read_text()).get("fingerprint") == fp:
        stored = json.loads(scores.read_text())
        print(f"[{robot}/{name}] unchanged, reusing stored result{reuse_note(stored)}")
        return stored
    print(f"[{robot}/{name}] scoring ...", flush=True)
    t0 = time.perf_counter()
    scores = _scored(name, robot, folder, seeds, jobs, stage, scheduler)
    if scores is None:
        return None
    record = {"fingerprint": fp, "stage": stage, "wall_s": round(time.perf_counter() - t0, 1)}
    record |= {"seed": seeds[0]} if len(seeds) == 1 else {"seeds": seeds}
    write_atomic(inputs, json.dumps(record, indent=1) + "\n")
    return scores


def _scored(spec: str, robot: str, folder: Path, seeds: list[int], jobs: int, stage: str,
            scheduler: Any) -> dict | None:
    """:func:`scoring.evaluate` into ``folder``: its scores, or None (one line on stderr) if it failed."""
    from scoring.api import evaluate

    try:
        ev = evaluate(spec, robot, stage=stage, seeds=seeds, jobs=jobs, out=folder, scheduler=scheduler,
                      progress=False)
    except HarnessError as err:
        print(f"[{robot}/{folder.name}] failed ({one_line(err)}); left out of the tables", file=sys.stderr)
        return None
    return ev.scores


def user_controllers(specs: list[str], label: str | None) -> dict[str, str]:
    """{label: spec} of the ``path/file.py:NAME`` controllers asked for (a missing file: one-line error)."""
    from controllers.registry import CONTROLLERS
    from scoring.api import controller_label

    if label is not None and len(specs) != 1:
        raise HarnessError(f"--label names one path/file.py:NAME controller, and {len(specs)} were given")
    users: dict[str, str] = {}
    for spec in specs:
        path = Path(spec.rsplit(":", 1)[0])
        if not path.is_file():
            raise HarnessError(f"{path}: no such controller file")
        name = label if label is not None else controller_label(spec)
        if not name or "/" in name or name.startswith(".") or name in CONTROLLERS or name in users:
            raise HarnessError(f"label {name!r}: taken by a registered controller or another file, or not a "
                               "plain name (give --label NAME)")
        users[name] = spec
    return users


def score_user(spec: str, robot: str, folder: Path, seeds: list[int], jobs: int, stage: str,
               scheduler: Any = None) -> dict | None:
    """A user's controller, scored afresh (its file is not among the inputs the stored results track)."""
    print(f"[{robot}/{folder.name}] scoring {spec} ...", flush=True)
    return _scored(spec, robot, folder, seeds, jobs, stage, scheduler)


def _client(scheduler: str | None, jobs: int) -> tuple[Any, Any]:
    """One Dask client shared by every evaluation (and the LocalCluster it owns, if any)."""
    if scheduler is None:
        return None, None
    from scoring.dask_backend import DaskBackend

    backend = DaskBackend(scheduler, jobs, print)
    backend._connect()
    return backend.client, backend


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit status 2
        print(f"{self.prog}: error: {one_line(message)}", file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    from controllers.registry import CONTROLLERS, is_available
    from leaderboard.charts import performance_vs_robustness, robustness_bars
    from leaderboard.site import build_site
    from leaderboard.tables import all_tables, csv_text, markdown
    from scoring.api import parse_seeds
    from scoring.board import published as published_rows

    ap = _Parser(prog="python -m leaderboard.build", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", nargs="+", default=["pendubot", "acrobot"])
    ap.add_argument("--controllers", nargs="+", default=None,
                    help="(re)score only these (default: every registered controller); the tables keep the others' "
                         "stored results; path/file.py:NAME adds your own controller")
    ap.add_argument("--label", default=None,
                    help="the name of the one path/file.py:NAME controller in the tables (default: file.NAME)")
    ap.add_argument("--out", default=str(ROOT / "leaderboard"))
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--seeds", default=None, help="several seeds (0-4, 0,3,7): rank by the mean, show mean ± std")
    ap.add_argument("--scheduler", default=None,
                    help="spread all evaluations over a Dask cluster: local[:N] or tcp://HOST:8786")
    ap.add_argument("--stage", default="v2", help="v2 (default), v3, hw, or a stage .yml file of one of these kinds; "
                    "the v3 and hw results go to <out>/results/<stage>/<robot>/<controller>/ (leaderboard/stages.py)")
    ap.add_argument("--repetitions", type=int, default=None, help="v3 only: repetitions per seed (default: the stage's)")
    ap.add_argument("--experiments", type=int, default=None, help="hw only: experiments (default: the stage's)")
    ap.add_argument("--force", action="store_true", help="recompute even when the inputs are unchanged")
    try:
        args = ap.parse_args(argv)
    except SystemExit as done:  # a bad flag (one line, status 2) or --help (status 0): returned, not raised
        return done.code if isinstance(done.code, int) else 2
    try:
        from simulator.stage import load_stage

        if args.seed is not None and args.seeds is not None:
            raise HarnessError("give --seed N or --seeds LIST, not both")
        if args.jobs < 0:
            raise HarnessError(f"--jobs must be >= 0 (0: every core), got {args.jobs}")
        if args.seed is not None and args.seed < 0:
            raise HarnessError(f"--seed must be >= 0, got {args.seed}")
        seeds = parse_seeds(args.seeds) if args.seeds is not None else [args.seed or 0]
        stage = load_stage(args.stage)
        for robot in args.robots:
            stage.robot_parameters(robot)
        from controllers.registry import is_file_spec

        names = args.controllers or list(CONTROLLERS)
        users = user_controllers([n for n in names if is_file_spec(n)], args.label)
        names = [n for n in names if not is_file_spec(n)]
        unknown = [n for n in names if n not in CONTROLLERS]
        if unknown:
            raise HarnessError(f"unknown controller '{unknown[0]}' (valid: {', '.join(CONTROLLERS)}, or "
                               "path/file.py:NAME for your own)")
        if args.scheduler is not None:
            from scoring.dask_backend import parse_scheduler

            parse_scheduler(args.scheduler)
        from leaderboard import stages

        runs = stages.check_runs(stage, args.repetitions, args.experiments)
        if stage.kind != "v2":
            if args.scheduler is not None:
                raise HarnessError(f"--scheduler does not apply to stage {stage.name} (kind {stage.kind}) yet")
            if stage.kind == "hw" and len(seeds) != 1:
                raise HarnessError(f"stage {stage.name} takes one --seed (its experiments are drawn from it)")
    except HarnessError as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if users and out.resolve() == (ROOT / "leaderboard").resolve():
        print("error: give --out DIR for a board with your own controller (the repository's leaderboard/ holds the "
              "registered controllers' results only)", file=sys.stderr)
        return 2
    if stage.kind != "v2":  # v3 / hw: leaderboard/stages.py
        return stages.build_stage(stage, args.robots, names, out, seeds, runs, args.force, users=users)
    published = published_rows("v2")
    results: dict[str, dict[str, dict]] = {robot: {} for robot in args.robots}
    todo: list[tuple[str, str, Path]] = []
    for robot in args.robots:
        for name in CONTROLLERS:
            folder = out / "results" / robot / name
            if name not in names:  # not asked for: its stored result (if any) still belongs in the tables
                stored = folder / "scores.json"
                if not stored.is_file() and users:  # a user's board in its own folder: the repository's results
                    stored = ROOT / "leaderboard" / "results" / robot / name / "scores.json"
                if stored.is_file():
                    results[robot][name] = json.loads(stored.read_text())
                continue
            if not is_available(name):
                print(f"[{robot}/{name}] not implemented yet, left out")
                continue
            todo.append((robot, name, folder))
        todo.extend((robot, label, out / "results" / robot / label) for label in users)
    jobs = args.jobs or 0
    try:
        client, backend = _client(args.scheduler, jobs or 2)
    except HarnessError as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    try:
        def one(item: tuple[str, str, Path]) -> dict | None:
            robot, name, folder = item
            if name in users:
                return score_user(users[name], robot, folder, seeds, jobs, stage.source, client)
            return score_one(name, robot, folder, seeds, jobs, stage.source, args.force, scheduler=client)


        if client is None:
            scored = [one(item) for item in todo]
        else:  # every evaluation submits its chunks to the one cluster at the same time
            with ThreadPoolExecutor(max_workers=max(1, len(todo))) as pool:
                scored = list(pool.map(one, todo))
    finally:
        if backend is not None:
            backend.close()
    order = {(r, n): i for i, (r, n, _) in enumerate(todo)}
    for robot in args.robots:  # the tables list the controllers in registry order
        res = results[robot]
        for name in CONTROLLERS:
            if (robot, name) in order and scored[order[(robot, name)]] is not None:
                res[name] = scored[order[(robot, name)]]
        for label in users:
            if scored[order[(robot, label)]] is not None:
                res[label] = scored[order[(robot, label)]]
        results[robot] = {n: res[n] for n in [*CONTROLLERS, *users] if n in res}
    for robot, res in results.items():
        tables = all_tables(res, published.get(robot, {}))
        for kind, (header, rows) in tables.items():
            write_atomic(out / "tables" / f"{robot}_{kind}.md", markdown(header, rows))
            write_atomic(out / "tables" / f"{robot}_{kind}.csv", csv_text(header, rows))
        robustness_bars(robot, res, out / "charts" / f"{robot}_robustness_bars.png")
        performance_vs_robustness(robot, res, published.get(robot, {}), out / "charts" / f"{robot}_perf_vs_rob.png")
    pages = build_site(out / "site", out / "results", out / "charts", results, published)
    from leaderboard.site import refresh_other_pages

    pages += refresh_other_pages(out, "v2")  # the v3 / hw pages from their stored results
    print(f"wrote {len(pages)} pages; open {out / 'site' / 'index.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
