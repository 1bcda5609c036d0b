"""Controller options (types declared beside the YAML defaults, overrides from --set or Python) and the
verification of checkpoint chunks."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from controllers.registry import (
    CONTROLLERS,
    ControllerSpecError,
    _coerce,
    _defaults_yaml,
    check_overrides,
    make_controller,
    option_types,
)
from scoring.robustness import run_definitions
from scoring.runner import chunk_record, chunks, failed_rows, fingerprint_hash, run_fingerprint, verify_chunk
from simulator.errors import HarnessError
from simulator.stage import load_stage

STAGE = load_stage("v2")


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_option_has_a_declared_type_that_its_default_satisfies(name):
    raw = _defaults_yaml(name)
    types = option_types(name)
    for section in ("common", "pendubot", "acrobot"):
        for key, value in (raw.get(section) or {}).items():
            assert key in types, f"{name}: option '{key}' ({section}) has no type under types:"
            if value is not None and types[key] != "path":
                _coerce(value, types[key])
    if "types" in raw:  # a YAML's own types name only its options (a module's typed record declares them all)
        assert set(types) <= {k for s in ("common", "pendubot", "acrobot") for k in (raw.get(s) or {})}


def test_python_overrides_take_the_same_checks():
    ctrl = make_controller("mcpilco", "pendubot", overrides={"rho_factor": 1, "rho": 0.25})
    assert ctrl.rho == 0.25
    assert check_overrides("tvlqr", {"Qf": "lqr", "num_break": 10}) == {"Qf": "lqr", "num_break": 10}
    with pytest.raises(ControllerSpecError, match="unknown option"):
        make_controller("mcpilco", "pendubot", overrides={"rho_fator": 1})
    with pytest.raises(ControllerSpecError, match="expected int"):
        check_overrides("tvlqr", {"num_break": 2.5})
    with pytest.raises(ControllerSpecError, match="expected floats or lqr"):
        check_overrides("tvlqr", ["Qf=sometimes"])
    with pytest.raises(ControllerSpecError, match="not"):
        check_overrides("x.py:C", ["a=1"])


def chunk0():
    runs = run_definitions(STAGE, STAGE.robot_parameters("pendubot"), 0)
    part = chunks(runs)[0]
    rows = failed_rows([runs[i] for i in part], 0, "worker died, exit 3")
    fp = fingerprint_hash(run_fingerprint("lqr", "pendubot", STAGE.robot_parameters("pendubot"), STAGE, 0))
    return runs, part, rows, fp


def test_a_chunk_verifies_only_when_complete_and_unchanged():
    runs, part, rows, fp = chunk0()
    good = chunk_record(fp, 0, part, rows)
    assert verify_chunk(copy.deepcopy(good), fp, 0, part, runs, 0) is None
    assert verify_chunk(good, "other", 0, part, runs, 0) == "made with other inputs"
    assert verify_chunk(good, fp, 1, part, runs, 0) == "holds other runs"
    assert verify_chunk(good, fp, 0, part, runs, 1) == "row of run 0 does not match its definition"
    cut = copy.deepcopy(good)
    cut["rows"], cut["n_rows"] = cut["rows"][:10], 10
    assert "10 rows, expected 210" in verify_chunk(cut, fp, 0, part, runs, 0)
    edited = copy.deepcopy(good)
    edited["rows"][3]["success"] = True
    assert "checksum" in verify_chunk(edited, fp, 0, part, runs, 0)
    assert verify_chunk([], fp, 0, part, runs, 0) == "not a checkpoint of this version"


def test_the_fingerprint_covers_seed_params_set_values_stage_and_data_files(tmp_path):
    p = STAGE.robot_parameters("pendubot")
    base = fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, STAGE, 0))
    data = tmp_path / "policy.npz"
    data.write_bytes(b"1")
    with_data = fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, STAGE, 0, data=[data]))
    data.write_bytes(b"2")
    changed = fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, STAGE, 0, data=[data]))
    others = [
        fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, STAGE, 1)),
        fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p.replace(m1=0.61), STAGE, 0)),
        fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, STAGE, 0, overrides={"rho_factor": 1.0})),
    ]
    stage = copy.deepcopy(STAGE.raw)
    stage["robustness"]["success_epsilon"] = [0.3, 0.35, 1.0, 1.0]
    other_stage = load_stage(STAGE.source)
    object.__setattr__(other_stage, "raw", stage)
    others.append(fingerprint_hash(run_fingerprint("mcpilco", "pendubot", p, other_stage, 0)))
    assert len({base, with_data, changed, *others}) == 3 + len(others)


def test_the_code_fingerprint_reads_a_file_again_only_when_it_changed(tmp_path, monkeypatch):
    import os
    import time

    from scoring import runner

    reads = []
    real = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda self: reads.append(self) or real(self))
    data = tmp_path / "policy.npz"
    data.write_bytes(b"1")
    old = time.time_ns() - 3600 * 10**9
    os.utime(data, ns=(old, old))
    first = runner.code_fingerprint([data])
    assert data in reads
    reads.clear()
    assert runner.code_fingerprint([data]) == first and reads == []  # nothing read again: the code included
    data.write_bytes(b"2")  # the same size, an hour later
    os.utime(data, ns=(old + 3600 * 10**9, old + 3600 * 10**9))
    second = runner.code_fingerprint([data])
    assert second != first and reads == [data]
    data.write_bytes(b"3")  # just now: not kept, so the next rewrite is seen even within one clock tick
    third = runner.code_fingerprint([data])
    tick = data.stat().st_mtime_ns
    data.write_bytes(b"4")
    os.utime(data, ns=(tick, tick))  # as a coarse file-system clock would leave it: same size, same timestamp
    assert len({first, second, third, runner.code_fingerprint([data])}) == 4
    data.unlink()
    assert runner.code_fingerprint([data]) not in {first, second, third}


def test_the_code_fingerprint_covers_every_code_and_data_file_of_simulator_and_controllers():
    from scoring import runner

    expected = sorted(p for folder in ("simulator", "controllers") for p in (runner.ROOT / folder).rglob("*")
                      if p.is_file() and p.suffix in (".py", ".yml", ".csv", ".npz", ".json")
                      and "__pycache__" not in p.parts)
    listed = runner._code_files()
    assert [p for _, p in listed] == expected and len(expected) > 50
    assert [name for name, _ in listed] == [str(p.relative_to(runner.ROOT)) for p in expected]
    assert runner.ROOT / "controllers" / "registry.py" in expected


def test_sub_scores_only_from_the_complete_run_set():
    from scoring.runner import check_complete

    runs, _, rows, _ = chunk0()
    with pytest.raises(HarnessError, match="210 result rows for 722"):
        check_complete(rows, runs, 0)


def test_a_large_data_file_is_hashed_in_a_stream(tmp_path, monkeypatch):
    """A data file over 1 MiB is never read whole (a 10 GB one would need 10 GB of memory): hashed in a stream,
    with the same digest."""
    import hashlib

    from scoring import checkpoints

    data = tmp_path / "big.npz"
    data.write_bytes(b"x" * (3 << 20))
    monkeypatch.setattr(Path, "read_bytes", lambda self: pytest.fail(f"{self} read whole"))
    assert checkpoints._file_digest(data) == hashlib.sha256(b"x" * (3 << 20)).digest()
