"""MC-PILCO retrained on the hardware-like plant (registry name ``mcpilco_hw``): the controller of
:mod:`controllers.mcpilco.deploy` with the policies of ``trained_policies/<robot>/hw/`` (made by
``python -m controllers.mcpilco.train --robot R --stage hw --init trained_policies/R``, see
:mod:`controllers.mcpilco.retrain_hw`) and the settings of ``deploy_hw.yml``. A null ``rho_factor`` takes the
switch level recorded in the policy's json (chosen with the trial on the hw validation runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from controllers.mcpilco import deploy
from controllers.mcpilco.io import load_policy
from simulator.parameters import ModelParameters


def _config(robot: str, config: dict[str, Any]) -> dict[str, Any]:
    config = {"variant": "hw", **config}
    if config.get("rho_factor") is None:
        _, meta = load_policy(deploy.policy_path(robot, config))
        config["rho_factor"] = float(meta.get("rho_factor") or 1.0)
    return config


def data_files(robot: str, config: dict[str, Any]) -> list[Path]:
    return deploy.data_files(robot, {"variant": "hw", **config})


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Policy + LQR switching controller of the hw-retrained variant (config from ``deploy_hw.yml``)."""
    return deploy.build(robot, params, _config(robot, config))
