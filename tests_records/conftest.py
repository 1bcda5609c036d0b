"""The record checks (``make records``): the dated rounds' records in docs/notebook/, replayed; not part of ``make
test``. Shares the unit suite's fixtures."""

from tests.conftest import torch_globals  # noqa: F401 - the fixture, for the record checks that train
