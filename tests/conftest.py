"""Shared fixtures: where the conformance data lives (one helper: tests/conformance.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conformance import conformance_path


@pytest.fixture
def conformance() -> Path:
    """The conformance folder; skipped with its path as the reason (failed under DPBENCH_REQUIRE_CONFORMANCE)."""
    return conformance_path()
