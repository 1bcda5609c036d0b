"""The helpers every layer may import (simulator, controllers, scoring, leaderboard): the user-facing error types,
one-line messages and atomic file writes. (``simulator.errors`` and ``simulator.trajectory.write_atomic`` re-export
them for compatibility.)"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any


class HarnessError(Exception):
    """Base class: a user-facing error whose message fits on one line (CLIs print it and exit with status 2)."""


class ParameterError(HarnessError, ValueError):
    """A model-parameter file or value is missing, non-numeric or out of range."""


class StageError(HarnessError, ValueError):
    """An unknown stage or robot name, or a malformed stage file."""


class TrajectoryError(HarnessError, ValueError):
    """A trajectory CSV file that cannot be read or has the wrong layout."""


def one_line(text: object) -> str:
    """``text`` on one printable line: line breaks and other control characters (e.g. from a file name or a key
    in a user's file) are shown escaped, as in a Python string literal."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


def write_atomic(path: str | Path, text: str | bytes) -> None:
    """Write a file atomically (temporary file in the same folder, then rename): never half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_packaged_yaml(text: str) -> Any:
    """A YAML file shipped with the package (a stage, a model, a controller's defaults) as ``yaml.safe_load``
    reads it, parsed by libyaml where PyYAML has it (several times faster, which every process of a benchmark
    pays at start-up; the same safe constructors, so the same objects: ``tests/test_yaml_loader.py``). A text
    the C parser rejects goes to ``yaml.safe_load``, so an error reads as before. Users' files keep
    ``yaml.safe_load``."""
    import yaml  # here: this module is imported before the worker pool's fork server starts, yaml is not needed then

    loader = getattr(yaml, "CSafeLoader", None)
    if loader is not None:
        try:
            return yaml.load(text, Loader=loader)
        except yaml.YAMLError:
            pass
    return yaml.safe_load(text)
