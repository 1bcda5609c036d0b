"""Executing the robustness runs: chunks, worker processes, checkpoints, progress.

The 722 runs are split into chunks (a fixed function of the run list, independent of ``jobs``). Each chunk is one
:func:`~simulator.simulate.simulate_batch` call. With ``jobs > 1`` chunks go to worker processes that build the
controller themselves from its spec (a registered name or ``file.py:NAME``), so nothing but names, numbers and result
rows crosses process boundaries. Each finished chunk is written (atomically) to ``<checkpoint>/chunk_XXX.json``;
a rerun with the same inputs (same fingerprint) reuses them, so an interrupted benchmark resumes where it stopped
and gives the identical result.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from scoring.robustness import RunDef, noise_rngs, run_definitions, summarise_batch
from simulator.parameters import ModelParameters
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import Stage, load_stage
from simulator.trajectory import write_atomic

ROOT = Path(__file__).resolve().parents[1]
CHUNK_RUNS = 181  # 722 runs -> 4 chunks: resume granularity, load balance for 2 workers, little per-batch overhead


def chunks(runs: Sequence[RunDef], size: int | None = None) -> list[list[int]]:
    size = size or CHUNK_RUNS
    idx = [r.index for r in runs]
    return [idx[i : i + size] for i in range(0, len(idx), size)]


def code_fingerprint(extra_files: Sequence[Path] = ()) -> str:
    """sha256 over the code and data that determine results (simulator, controllers, scoring core)."""
    h = hashlib.sha256()
    files = sorted(
        p for folder in ("simulator", "controllers") for p in (ROOT / folder).rglob("*")
        if p.is_file() and p.suffix in (".py", ".yml", ".csv", ".npz", ".json") and "__pycache__" not in p.parts
    )
    files += [ROOT / "scoring" / "robustness.py", ROOT / "scoring" / "performance.py"]
    files += [Path(f) for f in extra_files]
    for p in files:
        if p.is_file():
            h.update(str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def controller_files(spec: str) -> list[Path]:
    """The user's controller file for a ``file.py:NAME`` spec (hashed into the fingerprint)."""
    if ":" in spec and spec.split(":", 1)[0].endswith(".py"):
        return [Path(spec.rsplit(":", 1)[0]).resolve()]
    return []


# ------------------------------------------------------------------------------------------------ worker side
_WORKER_CONTROLLERS: dict[tuple[str, str], Any] = {}


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def _get_controller(spec: str, robot: str, params: ModelParameters, stage_name: str) -> Any:
    from controllers.registry import load_controller_spec

    key = (spec, robot)
    if key not in _WORKER_CONTROLLERS:
        _WORKER_CONTROLLERS[key] = load_controller_spec(spec, robot, params=params, stage=stage_name)
    return _WORKER_CONTROLLERS[key]


def simulate_chunk(controller: Any, runs: Sequence[RunDef], stage: Stage, seed: int,
                   progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    """Simulate some robustness runs as one batch and summarise them into result rows."""
    result = simulate_batch(
        controller,
        [r.params for r in runs],
        [r.disturbances for r in runs],
        noise_rngs(runs, seed),
        config=SimConfig.from_stage(stage),
        progress=progress,
    )
    return summarise_batch(result, runs, stage, seed)


def _worker_chunk(spec: str, robot: str, params: dict, stage_name: str, seed: int, indices: list[int]) -> list[dict]:
    stage = load_stage(stage_name)
    nominal = ModelParameters.from_dict(params)
    runs = run_definitions(stage, nominal, seed)
    controller = _get_controller(spec, robot, nominal, stage.name)
    return simulate_chunk(controller, [runs[i] for i in indices], stage, seed)


# ------------------------------------------------------------------------------------------------ driver
class _ProgressTicker:
    """Moves the run progress bar while one in-process chunk is being stepped."""

    def __init__(self, bar: Any, size: int, n_steps: int):
        self.bar, self.size, self.n_steps, self.shown = bar, size, n_steps, 0

    def __call__(self, step: int) -> None:
        new = int(self.size * step / self.n_steps)
        self.bar.update(new - self.shown)
        self.shown = new

    def finish(self) -> None:
        self.bar.update(self.size - self.shown)
        self.shown = self.size


def run_robustness(
    spec: str,
    robot: str,
    params: ModelParameters,
    stage: Stage,
    seed: int,
    jobs: int,
    checkpoint: Path,
    controller: Any = None,
    progress_bar: bool = True,
) -> list[dict[str, Any]]:
    """All robustness rows, resuming from ``checkpoint`` when its fingerprint matches.

    ``controller`` (an already built instance) is used for in-process chunks when ``jobs == 1``.
    """
    from tqdm import tqdm

    runs = run_definitions(stage, params, seed)
    parts = chunks(runs)
    fingerprint = {
        "spec": spec, "robot": robot, "stage": stage.name, "seed": seed, "params": params.to_dict(),
        "chunks": [[c[0], c[-1]] for c in parts], "code": code_fingerprint(controller_files(spec)),
    }
    checkpoint.mkdir(parents=True, exist_ok=True)
    fp_file = checkpoint / "fingerprint.json"
    if not fp_file.exists() or json.loads(fp_file.read_text()) != fingerprint:
        for old in checkpoint.glob("chunk_*.json"):
            old.unlink()
        write_atomic(fp_file, json.dumps(fingerprint, indent=1))
    done: dict[int, list[dict]] = {}
    for k in range(len(parts)):
        f = checkpoint / f"chunk_{k:03d}.json"
        if f.exists():
            done[k] = json.loads(f.read_text())
    todo = [k for k in range(len(parts)) if k not in done]
    bar = tqdm(total=len(runs), desc=f"robustness {robot}", unit="run", disable=not progress_bar,
               initial=sum(len(parts[k]) for k in done), dynamic_ncols=True, mininterval=0.5)
    if done and todo:
        bar.write(f"resuming: {len(done)} of {len(parts)} chunks already done")

    def finish(k: int, rows: list[dict]) -> None:
        write_atomic(checkpoint / f"chunk_{k:03d}.json", json.dumps(rows))
        done[k] = rows

    try:
        if jobs <= 1 or len(todo) <= 1:
            if controller is None:
                controller = _get_controller(spec, robot, params, stage.name)
            n_steps = len(stage.time_grid()) - 1
            for k in todo:
                chunk_runs = [runs[i] for i in parts[k]]
                tick = _ProgressTicker(bar, len(chunk_runs), n_steps)
                rows = simulate_chunk(controller, chunk_runs, stage, seed, progress=tick)
                tick.finish()
                finish(k, rows)
        else:
            ctx = multiprocessing.get_context("spawn")
            saved = {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
            os.environ.update({v: "1" for v in saved})
            try:
                pool = cf.ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx, initializer=_worker_init)
            finally:
                for v, old in saved.items():
                    if old is None:
                        os.environ.pop(v, None)
                    else:
                        os.environ[v] = old
            with pool:
                futures = {pool.submit(_worker_chunk, spec, robot, params.to_dict(), stage.source, seed, parts[k]): k
                           for k in todo}
                try:
                    for fut in cf.as_completed(futures):
                        k = futures[fut]
                        finish(k, fut.result())
                        bar.update(len(parts[k]))
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    rows = [row for k in range(len(parts)) for row in done[k]]
    rows.sort(key=lambda r: r["run"])
    return rows


def rows_to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """Deterministic CSV text of result rows (floats in shortest round-trip form)."""
    from scoring.robustness import RUN_COLUMNS

    def fmt(v: Any) -> str:
        if isinstance(v, (bool, np.bool_)):
            return "True" if v else "False"
        if isinstance(v, float):
            return repr(v)
        text = str(v)
        return '"' + text.replace('"', '""') + '"' if ("," in text or '"' in text or "\n" in text) else text

    lines = [",".join(RUN_COLUMNS)] + [",".join(fmt(row[c]) for c in RUN_COLUMNS) for row in rows]
    return "\n".join(lines) + "\n"
