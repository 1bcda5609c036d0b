"""The pinned runs of tests/mcpilco_pins.py with torch.compile (the setting the shipped files were trained with):
every trial's policy as the old loops computed it, on the recording machine. Minutes (the compile), so here."""

from __future__ import annotations

import dataclasses

import pytest

from tests.mcpilco_pins import digest, machine
from tests.test_mcpilco_pins import PINS, _recipe, run_case


@pytest.mark.parametrize("name", sorted(PINS["compiled"]["trials"]))
def test_the_compiled_loop_reproduces_the_pinned_run(name, tmp_path):
    if machine() != PINS["machine"]:
        pytest.skip(f"the pins were recorded on {PINS['machine']}, this is {machine()}")
    case = PINS["cases"][name]
    recipe = _recipe(case, tmp_path)
    recipe = dataclasses.replace(recipe, opt=dataclasses.replace(recipe.opt, compile=True))
    got = run_case(case, recipe, tmp_path / "out")
    assert [digest(a) for a in got["trial_arrays"]] == PINS["compiled"]["trials"][name]
