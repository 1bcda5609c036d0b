"""The MC-PILCO learning loop reproduces the pinned runs of the three loops it replaced (tests/mcpilco_pins.py): every
trial's policy arrays, the chosen trial and the history's numbers, byte for byte, on the machine the pins were
recorded on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from controllers.mcpilco.learning.loop import InitialPolicy, learn
from controllers.mcpilco.learning.settings import Recipe
from controllers.mcpilco.policy.files import load_policy
from simulator.validate import fill
from tests.mcpilco_pins import FIXTURE, digest, file_sha256, find_init, history_numbers, machine

PINS = json.loads(FIXTURE.read_text())


def _recipe(case: dict, tmp_path: Path) -> Recipe:
    """The pinned case's settings (the old loops' configuration) as a recipe of the one loop."""
    s = case["settings"]
    rand = None
    if case["randomise_config"] is not None:
        rand = tmp_path / "particles.yml"
        rand.write_text(yaml.safe_dump(case["randomise_config"], sort_keys=False))  # the draws follow the keys
    values = {
        "name": "pinned", "robot": case["robot"], "stage": case["loop"], "u_max": s["u_max"], "n_basis": s["n_basis"],
        "trial_seconds": s["trial_seconds"], "n_trials": s["n_trials"], "steps": s["steps"],
        "n_starts": s.get("n_starts", 1), "start_steps": s.get("start_steps", 150),
        "curriculum_trials": s.get("curriculum_trials", 0), "check_particles": s.get("check_particles", 400),
        "randomise": None if rand is None else str(rand), "starts": s.get("starts"),
        "region_rho_factor": s.get("region_rho_factor"), "region_softness": s.get("region_softness", 0.0),
        "robot_budget_s": 60.0, "stabiliser": None,
        "flush_subnormals": case["flush"], "balance_head": s.get("balance_head"), "along_policy_part": False,
        "model": {**s["model"], "prior_substeps": s.get("prior_substeps", 0)}, "opt": s["opt"],
    }
    if case["loop"] == "v2":  # the v2 loop ran an initial policy for a trial's length; the choice: see there
        values.update(explore_seconds=s["explore_seconds"], init_seconds=s["trial_seconds"] if case["init"] else 0.0,
                      choice="real_cost" if rand is None else "model_check")
    elif case["loop"] == "v3":
        values.update(explore_seconds=s["explore_seconds"], init_seconds=0.0, choice="model_check")
    return fill(Recipe, values, "pinned case")


def run_case(case: dict, recipe: Recipe, out: Path) -> dict:
    """The loop on a pinned case (its initial policy checked by its sha256), with torch's settings of the case."""
    init = None
    if case["init"] is not None:
        path = find_init(case["init"])
        assert file_sha256(path) == PINS["inits"][case["init"]]
        init = InitialPolicy(path, *load_policy(path))
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    try:
        torch.set_num_threads(1)
        torch.set_default_dtype(torch.float64)
        torch.set_flush_denormal(case["flush"])
        return learn(recipe, case["seed"], init, out, log=lambda m: None)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)
        torch.set_default_dtype(dtype)


#: the pinned hw case ran the earlier hw loop (trials on the true plant outside a robot, the choice by simulated runs on
#: it), which issue 29 replaced by the loop on simulator.robot.Robot: nothing reproduces it any more
RETIRED = {name for name, case in PINS["cases"].items() if case["loop"] == "hw"}


@pytest.mark.parametrize("name", sorted(set(PINS["cases"]) - RETIRED))
def test_the_loop_reproduces_the_pinned_run(name, tmp_path):
    if machine() != PINS["machine"]:
        pytest.skip(f"the pins were recorded on {PINS['machine']}, this is {machine()}: torch's arithmetic differs "
                    "between CPUs and versions")
    case, want = PINS["cases"][name], PINS["cases"][name]["expected"]
    got = run_case(case, _recipe(case, tmp_path), tmp_path / "out")
    assert digest(got["arrays"]) == want["arrays"]
    assert [digest(a) for a in got["trial_arrays"]] == want["trials"]
    assert got["chosen_trial"] == want["chosen_trial"]
    assert got["interaction_seconds"] == want["interaction_seconds"]
    if "initial" in want:
        assert digest(got["initial_arrays"]) == want["initial"]
    history = history_numbers(got["history"])
    assert len(history) == len(want["history"])
    for ours, theirs in zip(history, want["history"]):  # every pinned number (the history has some more now)
        assert json.dumps({k: ours[k] for k in theirs}, sort_keys=True) == json.dumps(theirs, sort_keys=True)
