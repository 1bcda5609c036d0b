"""Validation runs for the MC-PILCO deployment choices (switch region, hold and hold mode, LQR on/off, torque rate
limit, switch back to the policy, which policy file), from a seed family of their own that the scored benchmark does not contain.

    python -m controllers.mcpilco.learning.validate --robot pendubot --variant robust [--n 40] [--seed 0] [--jobs 1]

Runs (all 10 s, stage v2, batched):

* ``performance``: ``n_perf`` runs of the swing-up from rest with a slightly perturbed plant (every mass, centre of
  mass and inertia x U(1 - s, 1 + s), ``--perf-spread`` s, default 0.03); the RealAI v2 score of each (the scored
  performance run is the exact nominal plant: not among them). ``perf_success`` is the fraction of them that swing
  up and ``perf_quality`` the mean score of those that do: at s = 0.03 the mean score mixes the success rate on
  changed plants (which the model family already counts) into the estimate of the nominal run's quality;
* one family per robustness criterion, ``n`` runs each, with *continuous* random levels over the benchmark's
  ranges (not its grid): model (one swept parameter at a uniform value over its sweep range), velocity noise
  sigma ~ U(0, 0.5), torque noise sigma ~ U(0, 1.1), responsiveness k ~ U(0.1, 2), delay ~ U(0, 0.04) s, torque
  pulses (B.6 generator).

Every run draws from ``SeedSequence([VALIDATION_ENTROPY, seed], spawn_key=(family, i))``; the benchmark's streams are
``SeedSequence(seed, spawn_key=(criterion, level, repetition))`` (another entropy), so no validation run is a
benchmark run. Scores: perf = mean RealAI score; rob = mean of the six families' success fractions;
avg = (perf + rob) / 2. The CLI evaluates a grid of deployment options and writes the table (``--out``, default
under ``runs/validate/``); the chosen options go into a deployment's YAML (``controllers/mcpilco/deployment/``; the
record of the choices: docs/notebook/mcpilco/deployments.md).
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.mcpilco.policy.files import load_policy
from scoring.performance import performance_criteria, realai_score
from scoring.robustness import changed_plant, final_state_success, model_sweep_values
from simulator.disturbances import (
    Delay,
    Disturbances,
    MeasurementNoise,
    Responsiveness,
    TorqueNoise,
    gaussian_pulses,
)
from simulator.errors import HarnessError
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage

ROOT = Path(__file__).resolve().parents[3]
VALIDATION_ENTROPY = 90_009_009  # the validation seed family (the benchmark uses the bare seed as entropy)
FAMILIES = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay", "perturbation")


def _rng(seed: int, family: int, i: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([VALIDATION_ENTROPY, seed], spawn_key=(family, i)))


def validation_runs(stage: Stage, nominal: ModelParameters, n: int, n_perf: int, seed: int,
                    perf_spread: float = 0.03) -> list[dict[str, Any]]:
    """The runs: dicts with family, value, params, disturbances and rng (for noise); the performance runs' plant
    factors are U(1 - perf_spread, 1 + perf_spread)."""
    cfg = stage.robustness
    runs: list[dict[str, Any]] = []
    for i in range(n_perf):
        g = _rng(seed, 100, i)
        f = g.uniform(1.0 - perf_spread, 1.0 + perf_spread, 6)
        p = nominal.replace(m1=nominal.m1 * f[0], m2=nominal.m2 * f[1], r1=nominal.r1 * f[2], r2=nominal.r2 * f[3],
                            I1=nominal.I1 * f[4], I2=nominal.I2 * f[5])
        runs.append({"family": "performance", "value": 0.0, "params": p, "dist": Disturbances(), "rng": None})
    specs = cfg["model"]["parameters"]
    for i in range(n):
        g = _rng(seed, 0, i)
        spec = specs[int(g.integers(len(specs)))]
        vals = model_sweep_values(nominal, spec, int(cfg["model"]["n_values"]))
        v = float(g.uniform(vals.min(), vals.max()))
        runs.append({"family": "model", "value": v, "parameter": spec["name"],
                     "params": changed_plant(nominal, spec["name"], v), "dist": Disturbances(), "rng": None})
    mn, un, rs, dl, pt = (cfg[k] for k in ("measurement_noise", "torque_noise", "responsiveness", "delay", "perturbation"))
    for i in range(n):
        g = _rng(seed, 1, i)
        s = float(g.uniform(mn["lo"], mn["hi"]))
        runs.append({"family": "measurement_noise", "value": s, "params": nominal,
                     "dist": Disturbances(measurement_noise=MeasurementNoise(s, mn["mode"])), "rng": g})
    for i in range(n):
        g = _rng(seed, 2, i)
        s = float(g.uniform(un["lo"], un["hi"]))
        runs.append({"family": "u_noise", "value": s, "params": nominal, "dist": Disturbances(torque_noise=TorqueNoise(s)),
                     "rng": g})
    for i in range(n):
        k = float(_rng(seed, 3, i).uniform(rs["lo"], rs["hi"]))
        runs.append({"family": "u_responsiveness", "value": k, "params": nominal,
                     "dist": Disturbances(responsiveness=Responsiveness(k)), "rng": None})
    for i in range(n):
        d = float(_rng(seed, 4, i).uniform(dl["lo"], dl["hi"]))
        runs.append({"family": "delay", "value": d, "params": nominal, "dist": Disturbances(delay=Delay(d, dl["mode"])),
                     "rng": None})
    for i in range(n):
        g = _rng(seed, 5, i)
        pulses = gaussian_pulses(g, t_max=stage.t_final, dt=stage.dt, n_per_joint=int(pt["n_per_joint"]),
                                 min_t_dist=float(pt["min_t_dist"]), sigma=tuple(pt["sigma"]),
                                 amplitude=tuple(pt["amplitude"]))
        runs.append({"family": "perturbation", "value": float(i), "params": nominal, "dist": Disturbances(pulses=pulses),
                     "rng": None})
    return runs


def evaluate(make, runs: Sequence[dict[str, Any]], stage: Stage) -> dict[str, Any]:
    """Simulate ``runs`` with the controller ``make()`` (a fresh one per batch) and score them."""
    base = SimConfig.from_stage(stage)
    out: dict[str, Any] = {}
    perf_runs = [r for r in runs if r["family"] == "performance"]
    rob_runs = [r for r in runs if r["family"] != "performance"]
    allr = [*perf_runs, *rob_runs]  # one batch
    # a copy of each run's generator: every option of a grid sees the same noise draws (paired comparisons, and a
    # row does not depend on its position in the grid)
    rngs = [None if r["rng"] is None else copy.deepcopy(r["rng"]) for r in allr]
    res = simulate_batch(make(), [r["params"] for r in allr], [r["dist"] for r in allr], rngs, config=base)
    scores = []
    for i, r in enumerate(perf_runs):
        T, X, U = res.trajectory(i).rows()
        crit = performance_criteria(T, X, U, r["params"], stage.performance, t_final=stage.t_final)
        scores.append(0.0 if res.failure[i] else realai_score(crit, stage.performance, "v2"))
    out["perf"] = float(np.mean(scores)) if scores else float("nan")
    won = [v for v in scores if v > 0.0]
    out["perf_success"] = len(won) / len(scores) if scores else float("nan")
    out["perf_quality"] = float(np.mean(won)) if won else float("nan")
    n_p = len(perf_runs)
    res.X, res.failure = res.X[n_p:], res.failure[n_p:]
    ok = final_state_success(res.X[:, -1], stage.goal, stage.robustness["success_epsilon"])
    ok = ok & np.array([f is None for f in res.failure], dtype=bool)
    fam = np.array([r["family"] for r in rob_runs])
    for f in FAMILIES:
        out[f] = float(ok[fam == f].mean()) if (fam == f).any() else float("nan")
    out["rob"] = float(np.mean([out[f] for f in FAMILIES]))
    out["avg"] = 0.5 * (out["perf"] + out["rob"])
    return out


OPTION_KEYS = ("use_lqr", "rho_factor", "hold_steps", "rate_limit", "rate_limit_lqr_steps", "switch_back_distance",
               "switch_back_rho_factor", "recovery_after", "recovery_brake_energy", "lqr_Q", "lqr_R", "lqr_lead",
               "hold_mode", "velocity_from_positions", "delay_compensation", "balance_head_level")


def _values(text: str, cast: type) -> list[Any]:
    """A comma-separated grid of ``cast`` values, where 'none' / 'null' stands for None (the option off)."""
    return [None if v.strip().lower() in ("none", "null") else cast(v) for v in text.split(",")]


def _diagonals(text: str) -> list[list[float] | None]:
    """``--lqr-Qs``: ';'-separated candidates, each four comma-separated positive numbers or 'none' (lqr.yml's)."""
    out: list[list[float] | None] = []
    for part in text.split(";"):
        part = part.strip()
        if part.lower() in ("none", "null"):
            out.append(None)
            continue
        try:
            q = [float(v) for v in part.split(",")]
        except ValueError:
            raise HarnessError(f"--lqr-Qs: {part!r} is not four comma-separated numbers (or 'none')") from None
        if len(q) != 4 or not all(np.isfinite(v) and v > 0 for v in q):
            raise HarnessError(f"--lqr-Qs: {part!r} must be four positive numbers (the diagonal of Q)")
        out.append(q)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from controllers.mcpilco.deployment import deploy
    from controllers.registry import controller_config

    parser = argparse.ArgumentParser(description="Validate MC-PILCO deployment options on the validation runs.")
    parser.add_argument("--robot", required=True, choices=("pendubot", "acrobot"))
    parser.add_argument("--variant", choices=("robust", "report"), default="robust")
    parser.add_argument("--policy", type=Path, default=None, help="policy npz (default: the variant's shipped one)")
    parser.add_argument("--n", type=int, default=40, help="runs per robustness family (default 40)")
    parser.add_argument("--n-perf", type=int, default=10, help="performance runs (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="validation seed (default 0)")
    parser.add_argument("--perf-spread", type=float, default=0.03,
                        help="the performance runs' plant factors are U(1 - s, 1 + s) (default 0.03)")
    parser.add_argument("--rho-factors", default="0.5,1,2,4", help="switch levels x the computed ROA")
    parser.add_argument("--holds", default="10,1", help="hold_steps to try")
    parser.add_argument("--rate-limits", default="none",
                        help="torque rate limits to try, Nm per 2 ms step ('none': no limit), comma-separated")
    parser.add_argument("--lqr-steps", default="none",
                        help="rate_limit_lqr_steps to try: the limit also acts on the first N LQR steps ('none': on "
                        "every step), comma-separated")
    parser.add_argument("--switch-backs", default="none",
                        help="switch_back_distance values to try, rad ('none': never back to the policy)")
    parser.add_argument("--back-rho-factors", default="none",
                        help="switch_back_rho_factor values to try ('none': never back on leaving a region)")
    parser.add_argument("--recovery-policy", type=Path, default=None,
                        help="a second policy npz for recovery_policy (with --recovery-afters)")
    parser.add_argument("--recovery-afters", default="none",
                        help="recovery_after values to try, s ('none': no recovery policy)")
    parser.add_argument("--recovery-brakes", default="none",
                        help="recovery_brake_energy values to try, J ('none': no brake on the recovery policy)")
    parser.add_argument("--lqr-Rs", default="none",
                        help="the stabiliser's R (one value for both joints) to try ('none': lqr.yml's); its ROA must be "
                        "cached (python -m controllers.roa --robot R --R v,v) or it is computed, minutes")
    parser.add_argument("--lqr-Qs", default="none",
                        help="the stabiliser's Q diagonals to try, ';'-separated, each four comma-separated numbers "
                        "('none': lqr.yml's), e.g. 'none;0.97,0.93,0.2,0.13'; each one's ROA is computed (seconds) "
                        "unless cached")
    parser.add_argument("--lqr-leads", default="none",
                        help="lqr_lead values to try, s: the LQR sees the state predicted this far ahead ('none': "
                        "off), comma-separated")
    parser.add_argument("--hold-modes", default="none",
                        help="hold_mode values to try: zoh, ramp (first-order hold) or 'none' (the policy json's, zoh "
                        "if it names none), comma-separated")
    parser.add_argument("--velocity-blends", default="none",
                        help="velocity_from_positions values to try: the measured velocity's weight in the velocities "
                        "fed to the controller, the rest from the positions' difference quotient ('none': as "
                        "measured), comma-separated")
    parser.add_argument("--delay-compensations", default="none",
                        help="delay_compensation values to try: the most simulator steps of measurement delay "
                        "identified and predicted over ('none': off), comma-separated")
    parser.add_argument("--balance-head-levels", default=None,
                        help="balance_head_level values to try: both policies get the stabiliser's design as their "
                        "balance head, gated on level x its region ('none': their own heads), comma-separated "
                        "(default: the deployed value)")
    parser.add_argument("--no-lqr-too", action="store_true",
                        help="also try use_lqr: false (with --recovery-policy: over the recovery grid, too)")
    parser.add_argument("--out", type=Path, default=None,
                        help="json (default: runs/validate/<robot>_<variant>_seed<N>.json)")
    args = parser.parse_args(argv)
    try:
        if args.n < 1 or args.n_perf < 0:
            raise HarnessError("--n must be >= 1 and --n-perf >= 0")
        if args.seed < 0:
            raise HarnessError(f"--seed must be >= 0, got {args.seed}")
        if not 0.0 <= args.perf_spread < 0.5:
            raise HarnessError("--perf-spread must be in [0, 0.5)")
        try:
            rhos = [float(v) for v in args.rho_factors.split(",")]
            holds = [int(v) for v in args.holds.split(",")]
            rates = _values(args.rate_limits, float)
            lqr_steps = _values(args.lqr_steps, int)
            backs = _values(args.switch_backs, float)
            back_rhos = _values(args.back_rho_factors, float)
            afters = _values(args.recovery_afters, float)
            brakes = _values(args.recovery_brakes, float)
            lqr_rs = _values(args.lqr_Rs, float)
            modes = _values(args.hold_modes, str)
            blends = _values(args.velocity_blends, float)
            lqr_qs = _diagonals(args.lqr_Qs)
            leads = _values(args.lqr_leads, float)
            delays = _values(args.delay_compensations, int)
            head_levels = [{}] if args.balance_head_levels is None else [
                {"balance_head_level": v} for v in _values(args.balance_head_levels, float)]
        except ValueError:
            raise HarnessError("--rho-factors / --holds / --rate-limits / --lqr-steps / --switch-backs / "
                               "--back-rho-factors / --recovery-afters / --recovery-brakes / --lqr-Rs / --lqr-leads / "
                               "--velocity-blends / --delay-compensations / --balance-head-levels must be comma-separated "
                               "numbers") from None
        if any(v.get("balance_head_level") is not None and not 0 < v["balance_head_level"] < np.inf
               for v in head_levels):
            raise HarnessError("--balance-head-levels must be positive (or 'none')")
        if any(d is not None and not 1 <= d <= 1000 for d in delays):
            raise HarnessError("--delay-compensations must be whole numbers in [1, 1000] (or 'none')")
        if any(a is not None for a in afters) and args.recovery_policy is None:
            raise HarnessError("--recovery-afters needs --recovery-policy")
        if any(v is not None and not v > 0 for v in lqr_rs):
            raise HarnessError("--lqr-Rs must be positive (or 'none')")
        if any(v is not None and not (v > 0 and np.isfinite(v)) for v in leads):
            raise HarnessError("--lqr-leads must be positive (or 'none')")
        if any(a is not None and a < 0 for a in afters):
            raise HarnessError("--recovery-afters must be >= 0 (or 'none')")
        if any(b is not None and not 0.0 <= b <= 1.0 for b in blends):
            raise HarnessError("--velocity-blends must be in [0, 1] (or 'none')")
        if any(r is not None and not r > 0 for r in rates):
            raise HarnessError("--rate-limits must be positive (or 'none')")
        if any(s is not None and s < 0 for s in lqr_steps):
            raise HarnessError("--lqr-steps must be >= 0 (or 'none')")
        if any(m is not None and m not in deploy.HOLD_MODES for m in modes):
            raise HarnessError(f"--hold-modes must be among {', '.join(deploy.HOLD_MODES)} (or 'none')")
        name = "mcpilco" if args.variant == "robust" else "mcpilco_report"
        base = controller_config(name, args.robot)
        if args.policy is not None:
            base["policy"] = str(args.policy.resolve())
        recovery = None if args.recovery_policy is None else str(args.recovery_policy.resolve())
        if recovery is not None:
            load_policy(recovery)  # a bad file: one-line error before any run
        policy = deploy.policy_path(args.robot, base)
        stage = load_stage("v2")
        params = stage.robot_parameters(args.robot)
        runs = validation_runs(stage, params, args.n, args.n_perf, args.seed, args.perf_spread)
        # the recovery options: after x brake (a brake needs a recovery policy); one grid for both kinds of row
        recoveries = [{"recovery_after": a, "recovery_brake_energy": e, "recovery_policy": None if a is None else recovery}
                      for a, e in itertools.product(afters, brakes) if a is not None or e is None]
        # the hold mode varies fastest: the rows of a grid without --hold-modes keep their order
        options = [{"use_lqr": True, "rho_factor": r, "hold_steps": h, "rate_limit": q, "rate_limit_lqr_steps": s,
                    "switch_back_distance": b, "switch_back_rho_factor": br, **rec,
                    "lqr_Q": lq, "lqr_R": None if lr is None else [lr, lr], "lqr_lead": ld, "hold_mode": m,
                    "velocity_from_positions": vb, "delay_compensation": dc, **hl}
                   for r, h, q, s, b, br, rec, lq, lr, ld, m, vb, dc, hl in itertools.product(
                       rhos, holds, rates, lqr_steps, backs, back_rhos, recoveries, lqr_qs, lqr_rs, leads, modes,
                       blends, delays, head_levels)
                   if q is not None or s is None]
        if args.no_lqr_too:
            # with --recovery-policy the policy-only rows run the recovery grid too (without: the deployed recovery)
            options += [{"use_lqr": False, "hold_steps": h, "rate_limit": q, "hold_mode": m, **rec,
                         "velocity_from_positions": vb, "delay_compensation": dc, **hl}
                        for h, q, m, rec, vb, dc, hl in itertools.product(
                            holds, rates, modes, recoveries if recovery is not None else [{}], blends, delays,
                            head_levels)]
        table = []
        for opt in options:
            cfg = {**base, **opt}
            t0 = time.perf_counter()
            res = evaluate(lambda cfg=cfg: deploy.build(args.robot, params, cfg), runs, stage)
            row = {**opt, **res, "seconds": round(time.perf_counter() - t0, 1)}
            table.append(row)
            print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    except HarnessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    best = max(table, key=lambda r: r["avg"])
    print("best on validation:", json.dumps({k: best[k] for k in (*OPTION_KEYS, "avg") if k in best}))
    out = args.out or ROOT / "runs" / "validate" / f"{args.robot}_{args.variant}_seed{args.seed}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {"robot": args.robot, "variant": args.variant, "policy": str(policy), "seed": args.seed, "n": args.n,
              "n_perf": args.n_perf, "perf_spread": args.perf_spread, "entropy": VALIDATION_ENTROPY, "command": "python -m controllers.mcpilco.learning.validate "
              + " ".join(argv if argv is not None else sys.argv[1:]), "table": table, "best": best}
    out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
