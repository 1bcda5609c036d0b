"""The recipes give the configurations recorded in the runs of the rounds whose files are not shipped with their
full record (the acrobot's robust run, the first global runs)."""

from __future__ import annotations

import pytest

from tests.test_mcpilco_training import recipe_matches_record
from tests_records.records import RECORDS, read


@pytest.mark.parametrize(("robot", "name", "record"), [
    ("acrobot", "robust", "acrobot/pipeline_seed3/robust/policy.json"), ("pendubot", "robust", "pendubot/robust/policy.json"),
    ("pendubot", "global", "pendubot/global/policy.json"), ("acrobot", "global", "acrobot/global/policy.json")])
def test_the_recipes_give_the_recorded_configuration(robot, name, record):
    recipe_matches_record(robot, name, read(RECORDS / record)["config"])
