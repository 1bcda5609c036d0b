"""Validation of the global MC-PILCO deployment (registry ``mcpilco_global``) on v3 episodes the scored benchmark
does not contain: which trial's policy, the switch level (``rho_factor``), the switch back
(``switch_back_rho_factor``) and the energy brake's margin (``brake_energy``).

    python -m controllers.mcpilco.learning.validate_v3 --robot pendubot --policy-dir RUN [--trials 1,2,3,4]
        [--rho-factors 1,2,4] [--back-factors 2,4,8] [--brake-energies 0.5,1] [--repetitions 10] [--seed 0]

Every option is run on the same ``repetitions`` 60 s v3 episodes (the stage file ``v3``, its passive-joint limit)
of the root seed ``VALIDATION_ENTROPY + seed`` (:func:`scoring.v3_resets.v3_rng`: ``SeedSequence(root,
spawn_key=(repetition,))``); the scored benchmark's root seeds are small integers (default 0), so no validation
episode is a scored one. Writes ``validation_v3.json`` beside the policies (every row and the best mean score).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from controllers.mcpilco.learning.validate import VALIDATION_ENTROPY
from simulator.errors import HarnessError


def _floats(text: str, flag: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise HarnessError(f"{flag} must be comma-separated numbers, got {text!r}") from None
    if not values or any(v <= 0 for v in values):
        raise HarnessError(f"{flag} must be positive numbers, got {text!r}")
    return values


def main(argv: Sequence[str] | None = None) -> int:
    from controllers.mcpilco.deployment import deploy
    from controllers.registry import controller_config
    from scoring.v3 import score_v3, simulate_v3
    from simulator.stage import load_stage

    parser = argparse.ArgumentParser(description="Validate the global MC-PILCO deployment on v3 validation episodes.")
    parser.add_argument("--robot", required=True, choices=("pendubot", "acrobot"))
    parser.add_argument("--trials", default="", help="trial numbers of trials/trial_K.npz (default: every trial)")
    parser.add_argument("--rho-factors", default="1,2,4", help="switch levels x the computed ROA")
    parser.add_argument("--back-factors", default="2,4,8", help="switch back outside this x the switch level")
    parser.add_argument("--brake-energies", default="1", help="energy brake margins [J] (deploy.EnergyBrake)")
    parser.add_argument("--lqr-Rs", default="none",
                        help="the stabiliser's R (one value for both joints; 'none': lqr.yml's), comma-separated")
    parser.add_argument("--repetitions", type=int, default=10, help="60 s episodes per option (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="validation seed (root VALIDATION_ENTROPY + seed)")
    parser.add_argument("--policy-dir", type=Path, required=True,
                        help="a training run's output folder (with trials/), e.g. of train --stage v3")
    parser.add_argument("--out", type=Path, default=None, help="json (default: validation_v3.json beside the policy)")
    args = parser.parse_args(argv)
    try:
        if args.repetitions < 1:
            raise HarnessError("--repetitions must be >= 1")
        rhos = _floats(args.rho_factors, "--rho-factors")
        backs = _floats(args.back_factors, "--back-factors")
        brakes = _floats(args.brake_energies, "--brake-energies")
        lqr_rs = [None if v.strip().lower() in ("none", "null") else _floats(v, "--lqr-Rs")[0]
                  for v in args.lqr_Rs.split(",")]  # _floats: one positive number, else a one-line error
        folder = args.policy_dir
        if args.trials.strip():
            try:
                trials = [int(v) for v in args.trials.split(",") if v.strip()]
            except ValueError:
                raise HarnessError(f"--trials must be comma-separated integers, got {args.trials!r}") from None
        else:
            trials = sorted(int(p.stem.split("_")[1]) for p in (folder / "trials").glob("trial_*.npz"))
        paths = {k: folder / "trials" / f"trial_{k}.npz" for k in trials}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing or not paths:
            raise HarnessError(f"no policy file {missing[0] if missing else folder / 'trials'} "
                               f"(python -m controllers.mcpilco.train --robot {args.robot} --stage v3)")
        stage = load_stage("v3")
        params = stage.controller_parameters(args.robot)
        base = controller_config("mcpilco_global", args.robot)
        root = VALIDATION_ENTROPY + args.seed
        table = []
        for k, rho, back, brake, lr in itertools.product(trials, rhos, backs, brakes, lqr_rs):
            cfg = {**base, "policy": str(paths[k]), "rho_factor": rho, "switch_back_rho_factor": back,
                   "brake_energy": brake, "lqr_R": None if lr is None else [lr, lr]}
            t0 = time.perf_counter()
            run = simulate_v3(deploy.build(args.robot, params, cfg), args.robot, stage, seeds=(root,),
                              repetitions=args.repetitions)
            s = score_v3(run)
            row = {"trial": k, "rho_factor": rho, "switch_back_rho_factor": back, "brake_energy": brake,
                   "lqr_R": cfg["lqr_R"], "score_mean": s["score_mean"],
                   "score_std": s["score_std"], "swingups_mean": s["swingups_mean"],
                   "seconds": round(time.perf_counter() - t0, 1)}
            table.append(row)
            print(json.dumps({a: (round(b, 3) if isinstance(b, float) else b) for a, b in row.items()}), flush=True)
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    best = max(table, key=lambda r: r["score_mean"])
    print("best on validation:", json.dumps(best))
    out = args.out or folder / "validation_v3.json"
    record = {"robot": args.robot, "root_seed": root, "repetitions": args.repetitions, "stage": stage.name,
              "controller_passive_limit": float(stage.v3["controller_passive_limit"]),
              "command": "python -m controllers.mcpilco.learning.validate_v3 " + " ".join(argv if argv is not None else sys.argv[1:]),
              "table": table, "best": best}
    out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
