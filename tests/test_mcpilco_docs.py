"""docs/mcpilco.md says what runs: its option table of each registered MC-PILCO deployment is that deployment's
file (every option the file gives, with its value, and no other)."""

from __future__ import annotations

import json
import re

import pytest

from controllers.registry import controller_config
from tests.cli import ROOT

PAGE = (ROOT / "docs" / "mcpilco.md").read_text()


def _table(name: str) -> dict[str, dict[str, str]]:
    block = PAGE.split(f"<!-- {name}-options:start -->", 1)[1].split(f"<!-- {name}-options:end -->", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \| (.+?) \| (.+?) \|$", block, flags=re.MULTILINE)
    return {"pendubot": {k: p.strip("`") for k, p, _ in rows}, "acrobot": {k: a.strip("`") for k, _, a in rows}}


@pytest.mark.parametrize("name", ["mcpilco", "mcpilco_report", "mcpilco_hw", "mcpilco_global"])
def test_the_page_lists_each_deployments_final_values(name):
    table = _table(name)
    given = {robot: controller_config(name, robot) for robot in ("pendubot", "acrobot")}
    assert set(table["pendubot"]) == set(given["pendubot"]) | set(given["acrobot"])
    for robot in ("pendubot", "acrobot"):
        for key, text in table[robot].items():
            value = given[robot].get(key)
            assert text == (value if isinstance(value, str) else json.dumps(value)), (name, robot, key, text, value)
