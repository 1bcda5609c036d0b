"""Shared fixtures: where the conformance data lives (read in place, never copied)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def conformance_dir() -> Path:
    return Path(os.environ.get("DPBENCH_CONFORMANCE", ROOT.parent / "shared" / "conformance"))


@pytest.fixture
def conformance() -> Path:
    path = conformance_dir()
    if not path.is_dir():
        pytest.skip(f"conformance data not found at {path} (set DPBENCH_CONFORMANCE)")
    return path
