"""What a benchmark's result depends on (its fingerprint), and the verified checkpoint of each finished chunk.

* **Fingerprint** (:func:`run_fingerprint`): the stage file, seed, parameters, controller options, the chunking,
  and a hash of the code of the simulator, the controllers and the scoring core, of the user's controller file
  and of the data files the controller declares (:func:`code_fingerprint`).
* **Checkpoints** (:class:`Checkpoints`): each finished chunk is written atomically to
  ``<checkpoint>/chunk_XXX.json`` with the fingerprint's hash, its run indices, row count and a sha256 checksum.
  On resume a chunk that does not verify (:func:`verify_chunk`) is discarded and recomputed with a one-line
  notice; chunks made with other inputs are discarded with one notice for all of them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from scoring.chunks import chunks
from scoring.jobs import as_jobs, build_jobs
from scoring.robustness import RUN_COLUMNS
from scoring.seeds import seed_list
from simulator.common import write_atomic
from simulator.parameters import ModelParameters
from simulator.stage import Stage

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT_FORMAT = 2


# ------------------------------------------------------------------------------------------------ fingerprints
#: sha256 of the files code_fingerprint read in this process, by (path, st_mtime_ns, st_size): a file is read again
#: when its timestamp or size changes. One modified less than _SETTLED_NS before it was read is not kept (a rewrite
#: of the same size can fall in the same tick of the file system's clock, and so keep the timestamp)
_DIGESTS: dict[tuple[str, int, int], bytes] = {}
_SETTLED_NS = 2_000_000_000


def _file_digest(p: Path) -> bytes:
    try:
        st = p.stat()
    except OSError:
        return b"<missing>"
    if not stat.S_ISREG(st.st_mode):
        return b"<missing>"
    key = (str(p), st.st_mtime_ns, st.st_size)
    digest = _DIGESTS.get(key)
    if digest is None:
        try:
            if st.st_size <= 1 << 20:  # the code and small data: at once
                digest = hashlib.sha256(p.read_bytes()).digest()
            else:  # in a stream: a large data file is never read whole
                with open(p, "rb") as fh:
                    digest = hashlib.file_digest(fh, "sha256").digest()
        except OSError:
            return b"<missing>"
        if time.time_ns() - st.st_mtime_ns > _SETTLED_NS:
            _DIGESTS[key] = digest
    return digest


CODE_SUFFIXES = (".py", ".yml", ".csv", ".npz", ".json")


def _code_files() -> list[tuple[str, Path]]:
    """(name relative to ROOT, path) of every file with a CODE_SUFFIXES suffix under simulator/ and controllers/
    (symbolic links to files included, to folders not followed, __pycache__ skipped), in the order of the sorted
    paths."""
    found = []
    for folder in ("simulator", "controllers"):
        for top, dirs, names in os.walk(ROOT / folder):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            rel = os.path.relpath(top, ROOT)
            for name in names:
                path = os.path.join(top, name)
                if os.path.splitext(name)[1] in CODE_SUFFIXES and os.path.isfile(path):
                    found.append((os.path.join(rel, name), Path(path)))
    found.sort(key=lambda item: item[0].split(os.sep))
    return found


def code_fingerprint(extra_files: Sequence[Path] = ()) -> str:
    """sha256 over the code and data that determine results (simulator, controllers, scoring core) and
    ``extra_files`` (a user's controller file, the data files a controller declares)."""
    h = hashlib.sha256()
    files = _code_files() + [(f"scoring{os.sep}{name}", ROOT / "scoring" / name)
                             for name in ("robustness.py", "performance.py")]
    for p in map(Path, extra_files):
        files.append((str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p), p))
    for name, p in files:
        h.update(name.encode())
        h.update(_file_digest(p))
    return h.hexdigest()


def controller_files(spec: str) -> list[Path]:
    """The user's controller file for a ``file.py:NAME`` spec (hashed into the fingerprint)."""
    from controllers.registry import is_file_spec

    return [Path(spec.rsplit(":", 1)[0]).resolve()] if is_file_spec(spec) else []


def run_fingerprint(spec: str, robot: str, params: ModelParameters, stage: Stage, seed: int | Sequence[int],
                    overrides: Mapping[str, Any] | None = None, data: Sequence[Path] = (),
                    chunk_runs: int | None = None, even: bool = False) -> dict[str, Any]:
    """Everything a result depends on (its runs split into chunks of at most ``chunk_runs``, default
    :data:`scoring.chunks.CHUNK_RUNS`, ``even`` as :func:`scoring.chunks.chunks`). Not covered: the modules a user's
    controller file imports itself."""
    seeds = seed_list(seed)
    seed = seeds[0] if len(seeds) == 1 else seeds
    runs = build_jobs(stage, params, seeds)
    stage_text = json.dumps(stage.raw, sort_keys=True, default=str)
    return {
        "format": CHECKPOINT_FORMAT, "spec": spec, "robot": robot, "stage": stage.name,
        "stage_file": hashlib.sha256(stage_text.encode()).hexdigest(), "stage_sha256": stage.sha256, "seed": seed, "params": params.to_dict(),
        "set": dict(sorted((overrides or {}).items())), "chunks": [[c[0], c[-1]] for c in chunks(runs, chunk_runs, even)],
        "data_files": sorted(str(p) for p in data),
        "code": code_fingerprint(controller_files(spec) + [Path(p) for p in data]),
    }


def fingerprint_hash(fingerprint: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=str).encode()).hexdigest()


# ------------------------------------------------------------------------------------------------ checkpoints
def _checksum(record: Mapping[str, Any]) -> str:
    body = {k: v for k, v in record.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def chunk_record(fp_hash: str, k: int, indices: Sequence[int], rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The checkpoint of chunk ``k``: fingerprint, run indices, row count, rows and their checksum."""
    record = {"fingerprint": fp_hash, "chunk": k, "runs": list(indices), "n_rows": len(rows), "rows": list(rows)}
    record["checksum"] = _checksum(record)
    return record


def verify_chunk(record: Any, fp_hash: str, k: int, indices: Sequence[int], runs: Sequence[Any],
                 seed: int | None = None) -> str | None:
    """None if ``record`` is the complete, unchanged checkpoint of chunk ``k`` of this run, else why not.
    ``runs``: the jobs of the benchmark (or the run definitions of one ``seed``)."""
    jobs = as_jobs(runs, seed)
    if not isinstance(record, dict) or not {"fingerprint", "chunk", "runs", "n_rows", "rows", "checksum"} <= set(record):
        return "not a checkpoint of this version"
    if record["fingerprint"] != fp_hash:
        return "made with other inputs"
    if record["chunk"] != k or record["runs"] != list(indices):
        return "holds other runs"
    rows = record["rows"]
    if not isinstance(rows, list) or record["n_rows"] != len(indices) or len(rows) != len(indices):
        return f"{len(rows) if isinstance(rows, list) else 0} rows, expected {len(indices)}"
    if record["checksum"] != _checksum(record):
        return "checksum mismatch: edited or corrupt"
    for i, row in zip(indices, rows):
        job = jobs[i]
        r = job.run
        if not isinstance(row, dict) or set(row) != set(RUN_COLUMNS) or row["run"] != r.index or (
            row["criterion"], row["parameter"], row["value"], row["repetition"], row["seed"]
        ) != (r.criterion, r.parameter, r.value, r.repetition, job.label):
            return f"row of run {i} does not match its definition"
    return None


MAX_CHUNK_BYTES = 64 * 2**20  # a checkpoint chunk of 210 runs is about 60 kB


def _remove(f: Path) -> None:
    """Remove a damaged checkpoint entry of any kind (a file, a folder, a FIFO, a link)."""
    if f.is_dir() and not f.is_symlink():
        shutil.rmtree(f, ignore_errors=True)
    else:
        f.unlink(missing_ok=True)


class Checkpoints:
    """The verified chunk files of one run in ``folder``; anything that does not verify is discarded."""

    def __init__(self, folder: Path, fingerprint: Mapping[str, Any], parts: list[list[int]], runs: Sequence[Any],
                 seed: int | None, notice: Callable[[str], None]):
        self.folder, self.parts, self.runs, self.seed, self.notice = folder, parts, runs, seed, notice
        self.fp_hash = fingerprint_hash(fingerprint)
        if (folder.is_symlink() or folder.exists()) and not folder.is_dir():  # a file (or FIFO...) in its place
            notice(f"checkpoint folder {folder.name} is not a folder: discarded, every chunk is recomputed")
            folder.unlink()
        folder.mkdir(parents=True, exist_ok=True)
        # for people only: every chunk carries (and is verified against) the fingerprint itself
        write_atomic(folder / "fingerprint.json",
                     json.dumps({"hash": self.fp_hash, **fingerprint}, indent=1, default=str) + "\n")

    def path(self, k: int) -> Path:
        return self.folder / f"chunk_{k:03d}.json"

    def load(self) -> dict[int, list[dict[str, Any]]]:
        done: dict[int, list[dict[str, Any]]] = {}
        other_inputs = 0
        for k, indices in enumerate(self.parts):
            f = self.path(k)
            if not (f.exists() or f.is_symlink()):
                continue
            why: str | None
            if f.is_symlink() or not f.is_file():  # a folder, a FIFO (a reader would block), a device, a link
                why = "not a regular file"
            elif f.stat().st_size > MAX_CHUNK_BYTES:
                why = "too large"
            else:
                try:
                    record = json.loads(f.read_text(encoding="utf-8"))
                except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
                    why = "empty file" if f.stat().st_size == 0 else f"unreadable ({type(err).__name__})"
                else:
                    why = verify_chunk(record, self.fp_hash, k, indices, self.runs, self.seed)
            if why is None:
                done[k] = record["rows"]
                continue
            _remove(f)
            if why == "made with other inputs":
                other_inputs += 1
            else:
                self.notice(f"checkpoint {f.name} discarded ({why}): recomputing its {len(indices)} runs")
        for f in self.folder.glob("chunk_*.json"):  # chunk files this run does not have (another chunking)
            if f not in {self.path(k) for k in range(len(self.parts))}:
                _remove(f)
                other_inputs += 1
        if other_inputs:
            self.notice(f"discarded {other_inputs} checkpoint chunk(s) of an earlier run with other inputs")
        return done

    def save(self, k: int, rows: list[dict[str, Any]]) -> None:
        write_atomic(self.path(k), json.dumps(chunk_record(self.fp_hash, k, self.parts[k], rows)))
