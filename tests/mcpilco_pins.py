"""Pins of the MC-PILCO learning loop's arithmetic: short seeded training runs (seconds) whose outputs (every trial's
policy arrays, the chosen trial, the decision numbers of the history, the hw data and validation table) were
recorded from the three loops before they became one (``loop.learn`` for stage v2, ``global_v3.learn_global`` for
stage v3, ``retrain_hw.retrain`` for stage hw, at commit 27bb2d1) in ``tests/fixtures/mcpilco_loop_pins.json``.
``tests/test_mcpilco_pins.py`` runs the same cases on today's loop and asks for the same bytes.

The arithmetic (torch's CPU kernels) is the same on one machine, not on every CPU: the fixture records the
machine it was made on (:func:`machine`) and the test compares on that machine only (elsewhere it says why it
does not)."""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "mcpilco_loop_pins.json"

#: the shipped report policies the cases start from (sha256 of the npz); found by their bytes wherever they are
INITS = {"pendubot_report": "e1d3e8d99ca0ced5", "acrobot_report": "89c9acf25895d94a"}


def machine() -> dict[str, str]:
    """What the pinned arithmetic depends on: the CPU, torch's and numpy's versions and torch's vector ISA."""
    import torch

    from scoring.machine import cpu_model

    model = cpu_model()
    return {"machine": platform.machine(), "cpu": model, "torch": torch.__version__, "numpy": np.__version__,
            "torch_cpu_capability": str(torch.backends.cpu.get_cpu_capability())}


def digest(arrays: dict[str, np.ndarray] | None) -> str | None:
    """sha256 over the arrays' names, dtypes, shapes and bytes (sorted by name)."""
    if arrays is None:
        return None
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


#: history entries that are timings (not pinned)
TIMING_KEYS = ("fit_seconds", "opt_seconds", "wall_s_so_far")


def history_numbers(history: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The history without its timings, as json (floats written exactly: Python's repr round-trips)."""
    out = [{k: v for k, v in entry.items() if k not in TIMING_KEYS} for entry in history]
    return json.loads(json.dumps(out))


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def find_init(name: str) -> Path:
    """The shipped policy file whose sha256 starts with ``INITS[name]``."""
    prefix = INITS[name]
    for path in sorted((ROOT / "trained_policies").rglob("*.npz")):
        if file_sha256(path).startswith(prefix):
            return path
    raise FileNotFoundError(f"no shipped policy file with sha256 {prefix}... ({name})")
