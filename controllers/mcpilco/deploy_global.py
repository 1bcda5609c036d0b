"""The global MC-PILCO deployment for stage v3 (registry name ``mcpilco_global``): the controller of
:mod:`controllers.mcpilco.deploy` with the global policies (``trained_policies/<robot>/global/``, trained by
``python -m controllers.mcpilco.train --robot R --stage v3``) and the settings of ``deploy_global.yml``, which
include a switch back from the LQR to the policy (after a v3 reset the LQR has to hand back)."""

from __future__ import annotations

from typing import Any

from controllers.mcpilco.deploy import build as _build
from simulator.parameters import ModelParameters


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Policy + LQR switching controller of the global variant (config from ``deploy_global.yml``)."""
    return _build(robot, params, {"variant": "global", **config})
