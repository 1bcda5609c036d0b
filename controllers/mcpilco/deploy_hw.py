"""MC-PILCO retrained on the hardware-like plant (registry name ``mcpilco_hw``): the controller of
:mod:`controllers.mcpilco.deploy` with the policies of ``trained_policies/<robot>/hw/`` (made by
``python -m controllers.mcpilco.train --robot R --stage hw --init trained_policies/R``, see
:mod:`controllers.mcpilco.retrain_hw`) and the settings of ``deploy_hw.yml``. A null ``rho_factor`` takes the
switch level recorded in the policy's json (chosen with the trial on the hw validation runs), and a null
``use_lqr`` whether the LQR is used at all (the validation's level 0: the policy alone)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from controllers.mcpilco import deploy
from controllers.mcpilco.io import load_policy
from simulator.parameters import ModelParameters


def _config(robot: str, config: dict[str, Any]) -> dict[str, Any]:
    config = {"variant": "hw", **config}
    if config.get("rho_factor") is None:  # the validated choice recorded with the policy
        _, meta = load_policy(deploy.policy_path(robot, config))
        config["rho_factor"] = float(meta.get("rho_factor", 1.0))
        if config.get("use_lqr") is None:
            config["use_lqr"] = bool(meta.get("use_lqr", True))
    if config.get("use_lqr") is None:
        config["use_lqr"] = True
    return config


def data_files(robot: str, config: dict[str, Any]) -> list[Path]:
    return deploy.data_files(robot, {"variant": "hw", **config})


def build(robot: str, params: ModelParameters, config: dict[str, Any]) -> Any:
    """Policy + LQR switching controller of the hw-retrained variant (config from ``deploy_hw.yml``)."""
    return deploy.build(robot, params, _config(robot, config))
