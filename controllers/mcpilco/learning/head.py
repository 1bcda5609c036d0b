"""The balance head in training (``train --balance-head``): its settings file, how a policy gets one, and its initial
gain from an LQR designed on the learnt model (or on the prior mean alone) at the upright.

A head file (``controllers/mcpilco/learning/heads/*.yml``) gives the gate widths ``sigma`` [4] (rad, rad, rad/s,
rad/s), what is trained (``freeze_rbf``: only the head; ``freeze_widths``; ``freeze_gain``), optionally the run's
``n_trials`` and ``steps`` per trial, and ``init_lqr`` {Q [4], R, model: learnt | prior}: the initial gain is the
discrete-time LQR of that model's 20 ms step linearised at the top (:func:`model_lqr_gain`), computed after the
first model fit; without it the gain starts at 0. The head's form: :mod:`controllers.mcpilco.policy.sum_of_gaussians`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import torch

from controllers.mcpilco.model.speed_integration import SpeedIntegrationModel
from controllers.mcpilco.policy.files import HEAD_KEYS
from simulator.errors import (
    HeadConfigError,
    YAMLInputError,
)
from simulator.yaml_loader import load_yaml

HEADS = Path(__file__).with_name("heads")
DEFAULT_HEAD = HEADS / "default.yml"


def _positive(v, zero_ok: bool = False) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool) and v < float("inf")
            and (v >= 0 if zero_ok else v > 0))


def load_head_config(path: Path) -> dict:
    """The balance head's settings (module docstring) as a dict; raises :class:`HeadConfigError` (one line)."""
    try:
        raw = load_yaml(Path(path).read_text())
    except (OSError, YAMLInputError) as err:
        raise HeadConfigError(f"{path}: {str(err).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise HeadConfigError(f"{path}: expected a mapping with sigma and freeze_rbf")
    known = ("sigma", "freeze_rbf", "freeze_widths", "freeze_gain", "n_trials", "steps", "init_lqr")
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise HeadConfigError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
    init = raw.get("init_lqr")
    if init is not None:
        q, r = (init.get("Q"), init.get("R")) if isinstance(init, dict) else (None, None)
        model = init.get("model", "learnt") if isinstance(init, dict) else None
        if (not isinstance(init, dict) or not {"Q", "R"} <= set(init) <= {"Q", "R", "model"} or not isinstance(q, list)
                or len(q) != 4 or not all(_positive(v, zero_ok=True) for v in q) or not _positive(r)
                or model not in ("learnt", "prior")):
            raise HeadConfigError(f"{path}: init_lqr must be a mapping with Q (4 numbers >= 0), R (> 0) and optionally "
                                  f"model (learnt or prior), got {init!r}")
        init = {"Q": [float(v) for v in q], "R": float(r), **({"model": model} if "model" in init else {})}
    for key in ("n_trials", "steps"):
        v = raw.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10000):
            raise HeadConfigError(f"{path}: {key} must be an integer in [1, 10000], got {v!r}")
    sigma = raw.get("sigma")
    if not isinstance(sigma, list) or len(sigma) != 4 or not all(_positive(v) for v in sigma):
        raise HeadConfigError(f"{path}: sigma must be a list of 4 positive numbers, got {sigma!r}")
    freeze, freeze_w, freeze_g = (raw.get(k, False) for k in ("freeze_rbf", "freeze_widths", "freeze_gain"))
    for key, v in (("freeze_rbf", freeze), ("freeze_widths", freeze_w), ("freeze_gain", freeze_g)):
        if not isinstance(v, bool):
            raise HeadConfigError(f"{path}: {key} must be true or false, got {v!r}")
    if freeze and freeze_w and freeze_g:
        raise HeadConfigError(f"{path}: freeze_rbf, freeze_widths and freeze_gain together leave nothing to train")
    out = {"sigma": [float(v) for v in sigma], "freeze_rbf": freeze, "freeze_widths": freeze_w,
           "n_trials": raw.get("n_trials"), "steps": raw.get("steps"), "init_lqr": init}
    return {**out, "freeze_gain": True} if freeze_g else out  # (absent when false: earlier runs' records unchanged)


def freeze_flags(head: dict[str, Any] | None) -> dict[str, bool]:
    """The head's freeze flags as :class:`~controllers.mcpilco.policy.sum_of_gaussians.TorchPolicy` keyword
    arguments (all False without a head)."""
    head = head or {}
    return {"freeze_rbf": bool(head.get("freeze_rbf", False)), "freeze_widths": bool(head.get("freeze_widths", False)),
            "freeze_gain": bool(head.get("freeze_gain", False))}


def with_balance_head(arrays: dict[str, np.ndarray], head: dict[str, Any]) -> dict[str, np.ndarray]:
    """``arrays`` with a balance head: kept where the file has one, else gain 0 and gate widths ``head['sigma']``."""
    if HEAD_KEYS[0] in arrays:
        return dict(arrays)
    sigma = np.asarray(head["sigma"], dtype=float)
    return {**arrays, "balance_gain": np.zeros(4), "balance_log_width": np.log(sigma)}


def model_lqr_gain(model: SpeedIntegrationModel, Q, R: float) -> np.ndarray:
    """The balance head's initial gain from a model: its mean 20 ms transition linearised at the upright
    (autograd), then the discrete-time LQR with state weights ``Q`` [4] and torque weight ``R``. Returns k [4] with
    u = k.e, e = x - [pi, 0, 0, 0] (k = -K)."""
    xs = torch.tensor([[math.pi, 0.0, 0.0, 0.0]], dtype=torch.float64)
    us = torch.zeros(1, dtype=torch.float64)
    gpt = model.gp.tensors() if model.gp is not None else None

    def f(x, u):
        return model.step(x[None, :], u, None, gpt)[0]

    A, B = torch.autograd.functional.jacobian(f, (xs[0], us))
    A, B = A.detach().numpy(), B.detach().numpy().reshape(4, 1)
    Qm, Rm = np.diag(np.asarray(Q, dtype=float)), np.array([[float(R)]])
    P = scipy.linalg.solve_discrete_are(A, B, Qm, Rm)
    K = np.linalg.solve(Rm + B.T @ P @ B, B.T @ P @ A)
    return -K[0]
