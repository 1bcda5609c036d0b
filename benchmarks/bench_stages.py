"""Benchmark and scores of the stages beyond v2 (v3 global-policy test, hw hardware-like stage).

    python benchmarks/bench_stages.py                 # time a 10-repetition v3 evaluation of mcpilco (both robots)
    python benchmarks/bench_stages.py --scores FILE   # + v3 (passive limit 0 and 6) and hw scores of every
                                                      #   registered controller on both robots, as JSON and a table

Target (issue 12): a 10-repetition v3 evaluation (10 x 60 s, 15 resets each) of a batched controller <= 30 s on
2 cores. The evaluation is one process (one batch through simulate_batch). Seed 0 everywhere; the v3 runs with
passive limit 6 use a copy of stages/v3.yml with v3.controller_passive_limit: 6 (the reference's behaviour).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import yaml

from controllers.registry import CONTROLLERS, make_controller
from scoring.hw import evaluate_hw
from scoring.v3 import evaluate_v3
from simulator.stage import load_stage
from simulator.yaml_loader import load_yaml

ROBOTS = ("pendubot", "acrobot")


def passive6_stage(folder: Path) -> str:
    raw = load_yaml((ROOT / "simulator" / "stages" / "v3.yml").read_text())
    raw["name"] = "v3_passive6"
    raw["v3"]["controller_passive_limit"] = 6.0
    path = folder / "v3_passive6.yml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return str(path)


def time_v3(name: str = "mcpilco", repetitions: int = 10) -> dict:
    out = {}
    for robot in ROBOTS:
        ctrl = make_controller(name, robot, stage="v3")
        t0 = time.perf_counter()
        s = evaluate_v3(ctrl, robot, seeds=(0,), repetitions=repetitions)
        wall = time.perf_counter() - t0
        out[robot] = {"wall_s": wall, "score_mean": s["score_mean"], "score_std": s["score_std"]}
        print(f"v3 {name} {robot}: {repetitions} repetitions in {wall:.1f} s wall "
              f"(score {s['score_mean']:.3f} +- {s['score_std']:.3f})", flush=True)
    return out


def all_scores(path: Path) -> dict:
    results: dict = json.loads(path.read_text()) if path.is_file() else {}
    with tempfile.TemporaryDirectory() as tmp:
        p6 = passive6_stage(Path(tmp))
        for name in CONTROLLERS:
            for robot in ROBOTS:
                key = f"{robot}/{name}"
                if key in results:
                    continue
                row: dict = {}
                for label, stage in (("v3", "v3"), ("v3_passive6", p6)):
                    t0 = time.perf_counter()
                    s = evaluate_v3(name, robot, stage=stage, seeds=(0,), repetitions=10)
                    row[label] = {k: s[k] for k in ("score_mean", "score_std", "score_min", "score_max",
                                                    "swingups_mean", "n_failed", "controller_passive_limit")}
                    row[label]["wall_s"] = time.perf_counter() - t0
                    print(f"{key} {label}: {s['score_mean']:.3f} +- {s['score_std']:.3f} "
                          f"({row[label]['wall_s']:.0f} s)", flush=True)
                t0 = time.perf_counter()
                h = evaluate_hw(name, robot, seed=0)
                row["hw"] = {k: h[k] for k in ("successes", "n_experiments", "best", "mean")}
                row["hw"]["wall_s"] = time.perf_counter() - t0
                print(f"{key} hw: {h['successes']}/{h['n_experiments']}, best {h['best']:.3f}, "
                      f"mean {h['mean']:.3f}", flush=True)
                results[key] = row
                path.write_text(json.dumps(results, indent=1) + "\n")
    results["_stages"] = {n: load_stage(n).sha256 for n in ("v3", "hw")}
    path.write_text(json.dumps(results, indent=1) + "\n")
    return results


def table(results: dict) -> str:
    header = ("| robot | controller | v3 score (passive limit 0) | v3 score (passive limit 6) | v3 swing-ups | "
              "hw successes | hw best | hw mean |")
    lines = [header, "|---|---|---|---|---|---|---|---|"]
    for key, row in results.items():
        if key.startswith("_"):
            continue
        robot, name = key.split("/")
        a, b, h = row["v3"], row["v3_passive6"], row["hw"]
        lines.append(f"| {robot} | {name} | {a['score_mean']:.3f} ± {a['score_std']:.3f} | "
                     f"{b['score_mean']:.3f} ± {b['score_std']:.3f} | {a['swingups_mean']:.1f} | "
                     f"{h['successes']}/{h['n_experiments']} | {h['best']:.3f} | {h['mean']:.3f} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scores", type=Path, help="also score every controller; JSON results (resumed if present)")
    ap.add_argument("--no-timing", action="store_true")
    args = ap.parse_args()
    if not args.no_timing:
        time_v3()
    if args.scores:
        print(table(all_scores(args.scores)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
