"""The MC-PILCO learning loop reproduces the pinned runs of the loops it replaced (tests/mcpilco_pins.py): every
trial's policy arrays, the chosen trial and the history's numbers, byte for byte, on the machine the pins were
recorded on."""

from __future__ import annotations

import json

import pytest
import torch

from tests.generate_mcpilco_pins import _run
from tests.mcpilco_pins import FIXTURE, file_sha256, find_init, machine

PINS = json.loads(FIXTURE.read_text())


@pytest.mark.parametrize("name", sorted(PINS["cases"]))
def test_the_loop_reproduces_the_pinned_run(name, tmp_path):
    if machine() != PINS["machine"]:
        pytest.skip(f"the pins were recorded on {PINS['machine']}, this is {machine()}: torch's arithmetic differs "
                    "between CPUs and versions")
    case = PINS["cases"][name]
    if case["init"] is not None:
        assert file_sha256(find_init(case["init"])) == PINS["inits"][case["init"]]
    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    try:
        torch.set_num_threads(1)
        torch.set_default_dtype(torch.float64)
        torch.set_flush_denormal(case["flush"])
        got = _run(case, case["randomise_config"], tmp_path)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)
        torch.set_default_dtype(dtype)
    assert json.dumps(got, sort_keys=True) == json.dumps(case["expected"], sort_keys=True)
