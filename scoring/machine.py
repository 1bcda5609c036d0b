"""The machine a result was made on: the ``machine`` field of every ``scores.json`` (issue 31).

The same inputs give byte-identical results on one machine; on another CPU, or with other library versions, the
last bits of a run may differ, and a chaotic run (a swing-up that just makes it, a fall on stage v3) can then end
otherwise (docs/reproducibility.md says which results are reproducible across machines and to what tolerance).
So a stored result names what made it: the CPU model, the architecture, numba's target CPU and the versions of
Python and of the numerical libraries. Versions are read from the installed packages' metadata, without importing
them (torch is not imported by a run that does not need it).
"""

from __future__ import annotations

import os
import platform
from importlib import metadata
from pathlib import Path

#: the numerical libraries whose versions a result records
LIBRARIES = ("numpy", "scipy", "numba", "torch")
UNKNOWN = "unknown"


def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo; elsewhere what the platform says; ``unknown`` if nothing)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Processor", "cpu model") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or UNKNOWN


def vector_unit() -> str:
    """The widest x86 vector extension the CPU has (``AVX512``, ``AVX2``, ``AVX``, ``SSE``; Linux: the flags of
    /proc/cpuinfo; ``unknown`` elsewhere): the same CPU model name may come with different ones (virtual machines),
    and numpy's, OpenBLAS's and torch's kernels follow it."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "flags":
                flags = set(value.split())
                return next((name for flag, name in (("avx512f", "AVX512"), ("avx2", "AVX2"), ("avx", "AVX"),
                                                     ("sse2", "SSE")) if flag in flags), UNKNOWN)
    except OSError:
        pass
    return UNKNOWN


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict[str, str]:
    """The ``machine`` field of ``scores.json``: cpu, vector_unit (:func:`vector_unit`), arch, numba_cpu
    (``NUMBA_CPU_NAME``, ``host`` when unset), python and the versions of :data:`LIBRARIES`."""
    record = {"cpu": cpu_model(), "vector_unit": vector_unit(), "arch": platform.machine() or UNKNOWN,
              "numba_cpu": os.environ.get("NUMBA_CPU_NAME") or "host", "python": platform.python_version()}
    return record | {name: _version(name) for name in LIBRARIES}


def differences(stored: dict | None, current: dict | None = None) -> list[str]:
    """``key: stored -> current`` for each entry of a stored result's ``machine`` field that differs from this
    machine's (``current``: :func:`machine` when omitted); every entry when the field is missing."""
    current = current if current is not None else machine()
    stored = stored if isinstance(stored, dict) else {}
    return [f"{key}: {stored.get(key, UNKNOWN)} -> {value}" for key, value in current.items()
            if stored.get(key, UNKNOWN) != value]


def reuse_note(scores: dict) -> str:
    """The note a reused stored result gets where it was made on another machine (empty on this one)."""
    other = differences(scores.get("machine"))
    if not other:
        return ""
    return (f" (made on another machine: {'; '.join(other)}; its chaotic scores are reproducible here only within "
            "their tolerance, docs/reproducibility.md)")
