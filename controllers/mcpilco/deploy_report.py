"""The report-faithful MC-PILCO deployment (registry name ``mcpilco_report``): the same controller as
:mod:`controllers.mcpilco.deploy` with the report variant's policies (``trained_policies/<robot>/report/``) and
its own settings in ``deploy_report.yml``."""

from __future__ import annotations

from typing import Any

from controllers.mcpilco.deploy import build as _build
from simulator.parameters import ModelParameters


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Policy + LQR switching controller of the report variant (config from ``deploy_report.yml``)."""
    return _build(robot, params, {"variant": "report", **config})
