"""The one place that locates the conformance data (read in place from ``../shared/conformance``, never copied).

``DPBENCH_CONFORMANCE`` points elsewhere. Absent data skips the test with the path in the reason, unless
``DPBENCH_REQUIRE_CONFORMANCE=1`` (set by ``.ci/run``): then it fails, so the exactness checks cannot vanish.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_DIR = "DPBENCH_CONFORMANCE"
ENV_REQUIRED = "DPBENCH_REQUIRE_CONFORMANCE"


def conformance_dir() -> Path:
    return Path(os.environ.get(ENV_DIR, ROOT.parent / "shared" / "conformance"))


def required() -> bool:
    return os.environ.get(ENV_REQUIRED, "") not in ("", "0")


def missing(path: Path) -> None:
    """Skip (or, when required, fail) because conformance data ``path`` is absent."""
    text = f"conformance data not found at {path} (set {ENV_DIR}, or put the data at ../shared/conformance)"
    if required():
        pytest.fail(f"{text}; {ENV_REQUIRED} is set, so missing conformance data is a failure")
    pytest.skip(text)


def conformance_path(*parts: str) -> Path:
    """The conformance file or folder ``parts`` below the data folder; skips or fails (see :func:`missing`)."""
    path = conformance_dir().joinpath(*parts)
    if not path.exists():
        missing(path)
    return path
