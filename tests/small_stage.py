"""A small stage file (stage v2 with fewer sweep levels and repetitions, 4 s runs) for tests of properties that hold for any
run set: seeds, backends, worker faults. Every sweep is present, deterministic and stochastic."""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

from simulator.stage import load_stage


def small_stage_file(folder: Path, reps: int = 4, profiles: int = 4, t_final: float = 4.0) -> Path:
    raw = copy.deepcopy(load_stage("v2").raw)
    raw["t_final"] = t_final  # 4 s: the swing-ups are done by then
    rob = raw["robustness"]
    rob["model"]["n_values"] = 3
    for key in ("measurement_noise", "torque_noise"):
        rob[key].update(n=3, repetitions=reps)
    rob["responsiveness"]["n"] = 3
    rob["delay"]["n"] = 3
    rob["perturbation"]["n_profiles"] = profiles
    path = Path(folder) / "small_stage.yml"
    path.write_text(yaml.safe_dump(raw))
    return path
