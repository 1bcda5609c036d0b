"""Record tests/fixtures/mcpilco_loop_pins.json from the three loops of commit 27bb2d1 (``loop.learn``,
``global_v3.learn_global``, ``retrain_hw.retrain``): ``python -m tests.generate_mcpilco_pins``. It runs the old
code, so it lives only as long as that code (the fixture keeps what it recorded)."""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import torch
import yaml

from tests.mcpilco_pins import FIXTURE, ROOT, digest, file_sha256, find_init, history_numbers, machine

#: the model and optimiser settings of every case (small: the runs take seconds, eager torch)
MODEL = {"Ts": 0.02, "n_inducing": 15, "hyper_max_points": 60, "hyper_steps": 15, "hyper_lr": 0.05,
         "inducing_threshold": 0.0}
OPT = {"n_particles": 10, "horizon": 20, "x0_var": 1e-4, "cost_lc": 3.0, "lr": 0.05, "max_steps": 600, "p_drop": 0.25,
       "p_drop_reduction": 0.125, "alpha": 0.99, "min_diff_cost": 0.08, "num_min_diff_cost": 200, "min_step": 1000,
       "lr_reduction_ratio": 0.5, "lr_min": 0.0025, "clip_factor": 5.0, "max_nan_retries": 10, "compile": False,
       "hold_mode": "zoh"}
HEAD_BUDGET = {"sigma": [0.5, 0.5, 3.0, 3.0], "freeze_rbf": True, "freeze_widths": True, "n_trials": 1, "steps": 3,
               "init_lqr": {"Q": [0.97, 0.93, 0.39, 0.26], "R": 3.0}}
HEAD_PRIOR = {"sigma": [0.3, 0.3, 2.0, 2.0], "freeze_rbf": False, "freeze_widths": True, "n_trials": None,
              "steps": None, "init_lqr": {"Q": [0.97, 0.93, 0.39, 0.26], "R": 1.1, "model": "prior"},
              "freeze_gain": True}

#: the cases: which loop, robot, seed, initial policy (a shipped report policy by its sha256, or None), the
#: particles' randomisation (a file of the time, by name), torch's flush of subnormals (the v2 and v3 commands set
#: it, the hw command did not) and the loop's settings
CASES: dict[str, dict[str, Any]] = {
    "v2_report_multistart": {
        "loop": "v2", "robot": "pendubot", "seed": 4, "init": None, "randomise": None, "flush": True,
        "settings": {"stage": "v2", "u_max": 1.5, "n_basis": 30, "explore_seconds": 1.0, "trial_seconds": 0.6,
                     "n_trials": 2, "steps": [8], "n_starts": 2, "start_steps": 3, "check_particles": 400,
                     "curriculum_trials": 0, "balance_head": None, "model": MODEL, "opt": OPT}},
    "v2_robust_randomised": {
        "loop": "v2", "robot": "acrobot", "seed": 1, "init": "acrobot_report", "randomise": "robust.yml",
        "flush": True,
        "settings": {"stage": "v2", "u_max": 1.5, "n_basis": 200, "explore_seconds": 1.0, "trial_seconds": 2.0,
                     "n_trials": 2, "steps": [4], "n_starts": 1, "start_steps": 150, "check_particles": 16,
                     "curriculum_trials": 1, "balance_head": None, "model": MODEL, "opt": {**OPT, "lr": 0.002}}},
    "v2_cost_only_ramp": {
        "loop": "v2", "robot": "pendubot", "seed": 0, "init": "pendubot_report", "randomise": "ablation/cost_only.yml",
        "flush": True,
        "settings": {"stage": "v2", "u_max": 1.5, "n_basis": 200, "explore_seconds": 1.0, "trial_seconds": 2.0,
                     "n_trials": 2, "steps": [4], "n_starts": 1, "start_steps": 150, "check_particles": 16,
                     "curriculum_trials": 0, "balance_head": None, "model": MODEL,
                     "opt": {**OPT, "lr": 0.002, "hold_mode": "ramp"}}},
    "v2_head_budget": {
        "loop": "v2", "robot": "pendubot", "seed": 2, "init": "pendubot_report", "randomise": "selfbalance/starts_top.yml",
        "flush": True,
        "settings": {"stage": "v2", "u_max": 1.5, "n_basis": 200, "explore_seconds": 1.0, "trial_seconds": 1.6,
                     "n_trials": 1, "steps": [3], "n_starts": 1, "start_steps": 150, "check_particles": 16,
                     "curriculum_trials": 0, "balance_head": HEAD_BUDGET, "model": MODEL,
                     "opt": {**OPT, "horizon": 25, "hold_mode": "ramp"}}},
    "v2_head_prior_multistart": {
        "loop": "v2", "robot": "acrobot", "seed": 3, "init": None, "randomise": "ablation/cost_only.yml",
        "flush": True,
        "settings": {"stage": "v2", "u_max": 1.5, "n_basis": 30, "explore_seconds": 1.0, "trial_seconds": 0.6,
                     "n_trials": 2, "steps": [4], "n_starts": 2, "start_steps": 2, "check_particles": 16,
                     "curriculum_trials": 0, "balance_head": HEAD_PRIOR, "model": MODEL, "opt": OPT}},
    "v3_global": {
        "loop": "v3", "robot": "pendubot", "seed": 5, "init": "pendubot_report", "randomise": None, "flush": True,
        "settings": {"stage": "v3", "u_max": 1.5, "n_basis": 200, "explore_seconds": 1.0, "trial_seconds": 0.6,
                     "n_trials": 2, "steps": [4, 3], "model": MODEL, "opt": OPT,
                     "starts": {"hanging": 0.15, "pose": 0.35, "reset": 0.5, "pose_velocity_sigma": 1.0,
                                "reset_pool": 12, "reset_from_top": 0.75, "reset_sigma": [0.02, 0.02, 0.2, 0.2]},
                     "check_particles": 16, "prior_substeps": 2, "region_rho_factor": None, "region_softness": 0.0}},
    "v3_global_region_u3": {
        "loop": "v3", "robot": "acrobot", "seed": 6, "init": "acrobot_report", "randomise": None, "flush": True,
        "settings": {"stage": "v3", "u_max": 3.0, "n_basis": 200, "explore_seconds": 1.0, "trial_seconds": 0.6,
                     "n_trials": 2, "steps": [3], "model": MODEL, "opt": OPT,
                     "starts": {"hanging": 0.2, "pose": 0.3, "reset": 0.5, "pose_velocity_sigma": 1.0,
                                "reset_pool": 10, "reset_from_top": 0.5, "reset_sigma": [0.02, 0.02, 0.2, 0.2]},
                     "check_particles": 16, "prior_substeps": 2, "region_rho_factor": 8.0, "region_softness": 0.2}},
    "hw_retrain": {
        "loop": "hw", "robot": "pendubot", "seed": 0, "init": "pendubot_report", "randomise": "retrain_hw_randomise.yml",
        "flush": False,
        "settings": {"stage": "hw", "u_max": 3.0, "n_basis": 200, "init_seconds": 0.6, "trial_seconds": 0.5,
                     "n_trials": 2, "steps": [3], "n_validation": 2, "rho_factors": [0.0, 4.0], "model": MODEL,
                     "opt": {**OPT, "n_particles": 8, "horizon": 8}}},
}


def _randomise(name: str | None) -> dict | None:
    from controllers.mcpilco.randomise import validate_config

    if name is None:
        return None
    path = ROOT / "controllers" / "mcpilco" / name
    return validate_config(yaml.safe_load(path.read_text()), str(path))


def _run(case: dict, rand: dict | None, tmp: Path) -> dict:
    from controllers.mcpilco.model import ModelConfig
    from controllers.mcpilco.particles import OptConfig

    s = case["settings"]
    model = ModelConfig(**s["model"])
    opt = OptConfig(**s["opt"])
    init = None if case["init"] is None else find_init(case["init"])
    if case["loop"] == "v2":
        from controllers.mcpilco.loop import LoopConfig, learn

        fields = {k: v for k, v in s.items() if k not in ("model", "opt")}
        cfg = LoopConfig(robot=case["robot"], model=model, opt=opt, randomise=rand,
                         init_policy=None if init is None else str(init), **{**fields, "steps": tuple(s["steps"])})
        res = learn(cfg, case["seed"], log=lambda m: None)
        return {"arrays": digest(res["arrays"]), "trials": [digest(a) for a in res["trial_arrays"]],
                "initial": digest(res["initial_arrays"]), "chosen_trial": res["chosen_trial"],
                "interaction_seconds": res["interaction_seconds"], "history": history_numbers(res["history"])}
    if case["loop"] == "v3":
        from controllers.mcpilco.global_v3 import GlobalConfig, Starts, learn_global
        from controllers.mcpilco.loop import LoopConfig

        keys = ("stage", "u_max", "n_basis", "explore_seconds", "trial_seconds", "n_trials")
        loop = LoopConfig(robot=case["robot"], model=model, opt=opt, steps=tuple(s["steps"]),
                          init_policy=None if init is None else str(init), **{k: s[k] for k in keys})
        cfg = GlobalConfig(loop=loop, starts=Starts(**s["starts"]), check_particles=s["check_particles"],
                           prior_substeps=s["prior_substeps"], region_rho_factor=s["region_rho_factor"],
                           region_softness=s["region_softness"])
        res = learn_global(cfg, case["seed"], log=lambda m: None)
        return {"arrays": digest(res["arrays"]), "trials": [digest(a) for a in res["trial_arrays"]],
                "chosen_trial": res["chosen_trial"], "interaction_seconds": res["interaction_seconds"],
                "history": history_numbers(res["history"])}
    from controllers.mcpilco import retrain_hw
    from controllers.mcpilco.io import load_policy

    arrays, meta = load_policy(init)
    fields = {k: v for k, v in s.items() if k not in ("model", "opt", "steps", "rho_factors")}
    cfg = retrain_hw.HWConfig(robot=case["robot"], model=model, opt=opt, randomise=rand, steps=tuple(s["steps"]),
                              rho_factors=tuple(s["rho_factors"]), **fields)
    ip = retrain_hw.InitPolicy(init, arrays, meta, None, 1.0)
    out = tmp / "hw"
    res = retrain_hw.retrain(cfg, ip, case["seed"], out, log=lambda m: None)
    return {"arrays": digest(res["arrays"]),
            "trials": [digest(load_policy(out / "trials" / f"trial_{k}.npz")[0]) for k in range(1, s["n_trials"] + 1)],
            "trial_files": [file_sha256(out / "trials" / f"trial_{k}.npz") for k in range(1, s["n_trials"] + 1)],
            "transitions": file_sha256(out / "transitions.npz"), "chosen_trial": res["chosen_trial"],
            "rho_factor": res["rho_factor"], "validation": json.loads(json.dumps(res["validation"])),
            "interaction_seconds": res["interaction_seconds"], "history": history_numbers(res["history"])}


def main() -> None:
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                            check=False).stdout.strip()
    out = {"commit": commit, "machine": machine(), "inits": {}, "cases": {}}
    try:
        torch.set_num_threads(1)
        torch.set_default_dtype(torch.float64)
        for name, case in CASES.items():
            rand = _randomise(case["randomise"])
            torch.set_flush_denormal(case["flush"])
            with tempfile.TemporaryDirectory() as tmp:
                got = _run(case, rand, Path(tmp))
            torch.set_flush_denormal(False)
            if case["init"] is not None:
                out["inits"][case["init"]] = file_sha256(find_init(case["init"]))
            out["cases"][name] = {**case, "randomise_config": rand, "expected": got}
            print(name, got["arrays"][:16], got["chosen_trial"], flush=True)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)
        torch.set_default_dtype(dtype)
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    FIXTURE.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {FIXTURE}")


if __name__ == "__main__":
    main()
