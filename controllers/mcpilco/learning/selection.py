"""Which trial's policy a training run keeps (a recipe's ``choice``), decided without the scored benchmark:

* ``real_cost``: the trial whose run on the plant had the lowest saturated cost (the report recipe);
* ``model_check``: every candidate policy rolled out in the model learnt from all data, from the same particles of a
  fixed generator (:data:`CHECK_SEEDS`, not a benchmark stream), no interaction; the lowest mean cost is kept;
* ``validation``: on stage hw, every trial's policy deployed with ``mcpilco``'s options at each switch level of
  ``rho_factors`` (0: the policy alone, no LQR) on ``n_validation`` hw-plant runs of the project's validation family
  (``SeedSequence([VALIDATION_ENTROPY, seed], spawn_key=(200, e, j))``; the stage's experiments are
  ``SeedSequence(seed, spawn_key=(e, j))``); the best mean hw score is kept (ties: the earlier trial, the lower
  level). Simulated evaluations: not counted as interaction.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from controllers.mcpilco.deployment.deploy import build
from controllers.mcpilco.learning.data import sensing
from controllers.mcpilco.learning.optimise import OptConfig
from controllers.mcpilco.learning.rollout import rollout_cost
from controllers.mcpilco.learning.validate import VALIDATION_ENTROPY
from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.sum_of_gaussians import TorchPolicy
from controllers.registry import controller_config
from scoring.hw import HWRun, limit_passive, score_hw
from simulator.disturbances import Disturbances, gaussian_pulses
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage

#: the generator seed of the in-model check per stage kind
CHECK_SEEDS = {"v2": 900_009, "v3": 900_019, "hw": 900_009}
#: spawn-key family of the hw validation runs inside the project's validation entropy
VALIDATION_FAMILY = 200


def by_real_cost(history: Sequence[dict[str, Any]]) -> int:
    """The trial (its number) with the lowest ``real_cost`` among the history's trials (the first of equals)."""
    best: tuple[float, int] | None = None
    for entry in history:
        if entry["trial"] >= 1 and (best is None or entry["real_cost"] < best[0]):
            best = (entry["real_cost"], entry["trial"])
    assert best is not None
    return best[1]


def model_check(model: SpeedIntegrationModel, candidates: Sequence[tuple[int, dict[str, np.ndarray], dict]],
                starts: Any, opt: OptConfig, check_particles: int, u_max: float, seed: int,
                rand: dict | None, region: Any, log: Callable[[str], None]) -> tuple[float, int] | None:
    """The candidate (trial number, arrays, its history entry) with the lowest in-model cost: each rolled out with
    ``check_particles`` particles of ``starts`` from ``torch.Generator().manual_seed(seed)``, no dropout, eager;
    writes ``model_check_cost`` into the entries. Returns (cost, trial) or None without candidates."""
    check = dataclasses.replace(opt, n_particles=check_particles, compile=False)
    best: tuple[float, int] | None = None
    for k, arrays, entry in candidates:
        pol = TorchPolicy.from_arrays(arrays, u_max)
        with torch.no_grad():
            J, _ = rollout_cost(model, pol, starts, check, torch.Generator().manual_seed(seed), 0.0, rand, region)
        entry["model_check_cost"] = float(J)
        log(f"in-model check, trial {k}: particle cost {float(J):.2f}")
        if best is None or float(J) < best[0]:
            best = (float(J), k)
    return best


def validation_disturbances(st: Stage, seed: int, n: int) -> tuple[list[Disturbances], list[np.random.Generator]]:
    """The hw validation runs: the stage's pulse distribution, noise and delay, from the validation family."""
    pc = st.hw["pulses"]
    base = sensing(st)
    dists, rngs = [], []
    for e in range(n):
        def g(j: int, e: int = e) -> np.random.Generator:
            return np.random.default_rng(np.random.SeedSequence([VALIDATION_ENTROPY, seed],
                                                                spawn_key=(VALIDATION_FAMILY, e, j)))
        pulses = gaussian_pulses(g(0), t_max=st.t_final, dt=st.dt, n_per_joint=int(pc["n_per_joint"]),
                                 min_t_dist=float(pc["min_t_dist"]), sigma=tuple(pc["sigma"]),
                                 amplitude=tuple(pc["amplitude"]))
        dists.append(dataclasses.replace(base, pulses=pulses))
        rngs.append(g(1))
    return dists, rngs


def validate_policy(policy: str | Path, st: Stage, robot: str, rho_factor: float, n: int, seed: int = 0,
                    u_max: float | None = None) -> dict[str, Any]:
    """Mean hw score and successes of ``policy`` deployed with ``mcpilco``'s options, the LQR at ``rho_factor``
    (0: the policy alone) and ``u_max`` (None: the policy's json), over ``n`` validation runs."""
    robot_params = st.robot_parameters(robot)
    config = {**controller_config("mcpilco", robot), "policy": str(policy), "rho_factor": float(rho_factor),
              "u_max": u_max, "use_lqr": float(rho_factor) > 0.0}
    ctrl = limit_passive(build(robot, st.controller_parameters(robot), config), robot_params,
                         float(st.hw["controller_passive_limit"]))
    plant_params = robot_params
    if st.hw["pulses"]["on_both_joints"]:
        top = max(robot_params.tl1, robot_params.tl2)
        plant_params = robot_params.replace(tl1=robot_params.tl1 or top, tl2=robot_params.tl2 or top)
    dists, rngs = validation_disturbances(st, seed, n)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate_batch(ctrl, plant_params, dists, rngs, config=SimConfig.from_stage(st))
    summary = score_hw(HWRun(st, robot, robot_params, int(seed), res))
    return {"mean": summary["mean"], "successes": summary["successes"], "n": n}


def by_validation(files: Sequence[tuple[int, Path]], st: Stage, robot: str, rho_factors: Sequence[float], n: int,
                  seed: int, log: Callable[[str], None]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The best (trial, level) of the validation table over ``files`` (trial number, policy file; trial 0, the
    initial policy, is validated for reference and not chosen) x ``rho_factors``; returns (best row, table)."""
    table: list[dict[str, Any]] = []
    for k, path in files:
        for f in rho_factors:
            v = validate_policy(path, st, robot, f, n, seed)
            table.append({"trial": k, "rho_factor": f, **v})
            log(f"validation, trial {k}, rho_factor {f:g}: mean hw score {v['mean']:.3f}, "
                f"{v['successes']}/{v['n']} successes")
    best = max((r for r in table if r["trial"] > 0), key=lambda r: (r["mean"], -r["trial"], -r["rho_factor"]))
    return best, table


def reached_the_top(entry: dict[str, Any]) -> bool:
    """Whether a trial's run got the end effector above 0.9 (l1 + l2) (a swing-up candidate of stage v2)."""
    return math.isfinite(entry["t_up"])
