"""The output folder of a run (``--out``, ``evaluate(out=...)``): its lock, the final outputs an earlier run with
other inputs left there, and the JSON form of the scores.

A folder is written by one run at a time (:func:`open_out` takes an exclusive lock, the holder's pid in
``.lock``). Its final outputs (:data:`FINAL_OUTPUTS`) belong to the inputs recorded in :data:`RUN_MARKER`; a run
with other inputs removes them before it writes its own (:func:`clear_stale_outputs`), so a folder never mixes two
runs' files. The checkpoint (``.checkpoint/``) verifies itself chunk by chunk (:mod:`scoring.checkpoints`).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from simulator.common import HarnessError, write_atomic

#: the final outputs of a run in ``out`` (removed when a run with another fingerprint starts there)
FINAL_OUTPUTS = ("trajectory.csv", "scores.json", "robustness_runs.csv", "model_robustness.png",
                 "meas_noise_robustness.png", "u_noise_robustness.png", "u_responsivenesses.png",
                 "delay_robustness.png", "score_plot.png", "timeseries.png", "swingup.gif")
RUN_MARKER = ".run.json"


def json_safe(value: Any) -> Any:
    """``value`` for ``json.dumps``: non-finite floats as None, numpy scalars as Python numbers, tuples as lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item"):
        return json_safe(value.item())
    return value


def open_out(out: Path, program: str = "scoring.run") -> Any:
    """Create ``out`` and take its lock (held until released): a second concurrent run is an error (its message
    names ``program``, the command that holds the folder)."""
    import fcntl

    if out.exists() and not out.is_dir():
        raise HarnessError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / ".lock", "a+")  # noqa: SIM115 - held for the whole run
    except OSError as err:
        raise HarnessError(f"--out {out}: cannot write there ({err.strerror or err})") from None
    if not os.access(out, os.W_OK):
        raise HarnessError(f"--out {out}: cannot write there (permission denied)")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.seek(0)
        pid = lock.read().strip() or "?"
        lock.close()
        raise HarnessError(f"--out {out}: another {program} (pid {pid}) is writing there; wait for it or use "
                           "another --out") from None
    lock.seek(0)
    lock.truncate()
    lock.write(str(os.getpid()))
    lock.flush()
    return lock


def clear_stale_outputs(out: Path, fp_hash: str, criteria: str) -> None:
    """Remove the final outputs of an earlier run with another fingerprint (or other criteria) from ``out`` and
    record this run's fingerprint. (The checkpoint verifies itself chunk by chunk, see :mod:`scoring.runner`.)"""
    marker = out / RUN_MARKER
    try:
        old = json.loads(marker.read_text())
        old = old if isinstance(old, dict) else {}
    except (OSError, ValueError):
        old = {}
    if old.get("fingerprint") != fp_hash or old.get("criteria") != criteria:
        present = [name for name in FINAL_OUTPUTS if (out / name).exists()]
        for name in present:
            (out / name).unlink()
        if present:
            print(f"note: removed {len(present)} outputs of an earlier run with other inputs from {out}/",
                  file=sys.stderr)
    write_atomic(marker, json.dumps({"fingerprint": fp_hash, "criteria": criteria}) + "\n")
