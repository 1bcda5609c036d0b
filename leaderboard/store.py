"""The leaderboard's stored results: what their inputs are (a stored result is reused while the fingerprint of its
inputs is unchanged) and the per-run tables of the site's pages (reading the stored ``scores.json`` files back:
:mod:`scoring.board`).

A v2 result lives in ``<out>/results/<robot>/<controller>/``, a v3 or hw one in
``<out>/results/<stage>/<robot>/<controller>/``; beside its ``scores.json`` an ``inputs.json`` records the
fingerprint of what it was computed from (:func:`input_fingerprint`).
"""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: what every result depends on (the gymnasium env, scoring/policy.py and the simulator CLI do not enter any score)
COMMON = ["simulator/parameters.py", "simulator/plant.py", "simulator/integrators.py", "simulator/disturbances.py",
          "simulator/simulate.py", "simulator/kernels.py", "simulator/stage.py", "simulator/trajectory.py",
          "simulator/errors.py", "simulator/common.py", "simulator/controller.py", "simulator/jit.py",
          "simulator/yaml_loader.py", "simulator/validate.py", "simulator/data",
          "simulator/stages",
          "scoring/robustness.py", "scoring/performance.py", "scoring/runner.py", "scoring/run.py", "scoring/api.py",
          "scoring/evaluation.py",
          "scoring/jobs.py", "scoring/seeds.py", "scoring/chunks.py", "scoring/checkpoints.py", "scoring/pool.py",
          "scoring/outputs.py",
          "controllers/base.py", "controllers/registry.py", "controllers/lqr.py", "controllers/lqr.yml",
          "controllers/roa.py", "controllers/switching.py", "controllers/data"]


def input_fingerprint(name: str, robot: str, stage: str, seed: int | list[int], extra_files: list[str] = ()) -> str:
    """sha256 of a result's inputs: the controller, robot, stage and seeds, and the bytes of :data:`COMMON`,
    ``extra_files`` and the controller's declared input files (``controllers.registry.input_files``)."""
    from controllers.registry import input_files

    h = hashlib.sha256(json.dumps([name, robot, stage, seed]).encode())
    for rel in COMMON + list(extra_files) + input_files(name):
        path = ROOT / rel
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for p in files:
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc",) and p.name != "README.md":
                h.update(str(p.relative_to(ROOT)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def read_runs(folder: Path, kind: str) -> tuple[list[str], list[list[str]]]:
    """The per-run table of a result (v3_runs.csv / hw_experiments.csv), numbers shortened for the page."""
    path = folder / ("v3_runs.csv" if kind == "v3" else "hw_experiments.csv")
    if not path.is_file():
        return [], []
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))

    def short(v: str) -> str:
        try:
            return v if v.lstrip("-").isdigit() else f"{float(v):.4g}"
        except ValueError:
            return v

    return rows[0], [[short(v) for v in r] for r in rows[1:]]
