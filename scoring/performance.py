"""Performance score of one nominal swing-up (RealAI score, stage v2; benchmark.md C.7).

Input: the reference-layout rows of one run, T [N] s, X [N, 4] true states (q1, q2, dq1, dq2 in rad, rad/s) and
U [N, 2] applied torques in Nm (N = 5000 for stage v2: t = 0 ... 9.998 s, no final state). Every criterion that
involves a difference (Δq, Δt, Δu) uses the first N-1 samples only, exactly as the reference does.

* swing-up time, method "height", has to stay: up_k = h_k > f (l1 + l2) (strict; f = 0.9, so 0.45 m), with
  h = -l1 cos q1 - l2 cos(q1 + q2). Starting from idx = N-1 and walking back from k = N-2 to 1 while up_k, t_su =
  T[idx]. The last sample is never inspected, index 0 is never returned, and t_su = inf if T[-1] < 0.99 t_final.
* success = int(t_su < T[-1]): a run that is not up at sample N-2 gets t_su = T[-1], a failure.
* energy E = Σ_j Σ_k |Δq_j,k u_j,k| [J]; torque cost C_τ = Σ_k Δt_k u_kᵀu_k [N²m²s]; torque smoothness
  C_sm = std(Δu_1) + std(Δu_2) [Nm] (population std); velocity cost C_v = Σ_k Δt_k q̇_kᵀq̇_k [rad²/s].
* weight-0 extras: max |u| [Nm], integrated torque Σ_k Δt_k (|u_1,k| + |u_2,k|) [Nm s], ``n_swingups`` (number of
  transitions into the "up" set, a run that starts up counting one) and ``uptime`` (Σ_k Δt_k over the samples
  k < N-1 that are up) [s].
* RealAI score v2: S = success [1 - (1/n_w) Σ_i tanh(π w_i c_i / n_i)] over the n_w criteria with non-zero weight
  (the π is in the reference code and in the published numbers); v1: S = success (1 - Σ_i w_i c_i / n_i).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from simulator.errors import ScoringError
from simulator.parameters import ModelParameters
from simulator.stage import load_stage
from simulator.trajectory import Trajectory, read_trajectory_csv

#: the criteria of the RealAI score, in the order of the published tables
SCORED_CRITERIA = ("swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost")
#: every criterion a weight may refer to
WEIGHTED_CRITERIA = SCORED_CRITERIA + ("max_torque", "integrated_torque")
#: the keys of the ``performance`` object of scores.json, in order
PERFORMANCE_KEYS = ("swingup_success",) + SCORED_CRITERIA + ("realai_score",)


def _default_cfg(perf_cfg: dict[str, Any] | None, stage: str = "v2") -> tuple[dict[str, Any], float]:
    st = load_stage(stage)
    return (st.performance if perf_cfg is None else perf_cfg), st.t_final


def _check_rows(T: np.ndarray, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    T = np.asarray(T, dtype=float)
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    n = len(T)
    if T.ndim != 1 or X.shape != (n, 4) or U.shape != (n, 2):
        raise ScoringError(f"expected T [N], X [N,4], U [N,2], got {T.shape}, {X.shape}, {U.shape}")
    if n < 2:
        raise ScoringError(f"a trajectory needs at least 2 samples to be scored, got {n}")
    return T, X, U


def up_mask(X: np.ndarray, params: ModelParameters, height_fraction: float = 0.9) -> np.ndarray:
    """[N] bool: end effector strictly above ``height_fraction (l1 + l2)``. X [N, 4] (only q1, q2 are used)."""
    q1, q2 = X[:, 0], X[:, 1]
    h = -params.l1 * np.cos(q1) - params.l2 * np.cos(q1 + q2)
    return h > height_fraction * (params.l1 + params.l2)


def swingup_time(T: np.ndarray, up: np.ndarray, t_final: float) -> float:
    """Swing-up time [s] with the has-to-stay rule of the reference (module docstring); inf if T is too short."""
    n = len(T)
    if T[-1] < 0.99 * t_final:
        return math.inf
    # walk back from N-2 towards 1 while up: the first "down" sample in up[1:N-1] seen from the end stops it
    inner = up[1 : n - 1]
    down = np.flatnonzero(~inner)
    if len(inner) == 0 or not inner[-1]:
        idx = n - 1
    elif len(down) == 0:
        idx = 1
    else:
        idx = int(down[-1]) + 2  # inner index j is sample j + 1; the sample after the last down one
    return float(T[idx])


def performance_criteria(
    T: np.ndarray,
    X: np.ndarray,
    U: np.ndarray,
    params: ModelParameters,
    perf_cfg: dict[str, Any] | None = None,
    t_final: float | None = None,
) -> dict[str, float | int]:
    """All criteria of one run (module docstring). T [N] s, X [N, 4], U [N, 2] Nm: the reference-layout rows.

    ``perf_cfg`` is a stage's ``performance`` dict (``height_fraction``); it and ``t_final`` default to stage v2.
    Returns swingup_success (0/1), swingup_time, energy, torque_cost, torque_smoothness, velocity_cost,
    max_torque, integrated_torque, n_swingups, uptime.
    """
    cfg, stage_t_final = _default_cfg(perf_cfg)
    t_final = stage_t_final if t_final is None else float(t_final)
    T, X, U = _check_rows(T, X, U)
    up = up_mask(X, params, float(cfg.get("height_fraction", 0.9)))
    t_su = swingup_time(T, up, t_final)

    dt = np.diff(T)  # [N-1]
    dq = np.diff(X[:, :2], axis=0)  # [N-1, 2]
    u = U[:-1]  # [N-1, 2]
    qd = X[:-1, 2:]  # [N-1, 2]
    du = np.diff(U, axis=0)  # [N-1, 2]
    rising = up & ~np.concatenate(([False], up[:-1]))
    return {
        "swingup_success": int(t_su < T[-1]),
        "swingup_time": t_su,
        "energy": float(np.sum(np.abs(dq * u))),
        "torque_cost": float(np.sum(dt * np.einsum("ij,ij->i", u, u))),
        "torque_smoothness": float(np.sum(np.std(du, axis=0))),
        "velocity_cost": float(np.sum(dt * np.einsum("ij,ij->i", qd, qd))),
        "max_torque": float(np.max(np.abs(U))),
        "integrated_torque": float(np.sum(dt[:, None] * np.abs(u))),
        "n_swingups": int(np.count_nonzero(rising)),
        "uptime": float(np.sum(dt[up[:-1]])),
    }


def realai_score(
    criteria: dict[str, float], perf_cfg: dict[str, Any] | None = None, version: str = "v2"
) -> float:
    """RealAI score from :func:`performance_criteria` output, weights and normalisations of ``perf_cfg``.

    v2: success [1 - mean over non-zero weights of tanh(π w_i c_i / n_i)]; v1: success (1 - Σ_i w_i c_i / n_i).
    An unsuccessful run scores 0 (whatever its criteria, inf included).
    """
    cfg, _ = _default_cfg(perf_cfg)
    weights = {k: float(v) for k, v in cfg["weights"].items() if float(v) != 0.0}
    norms = cfg["normalisations"]
    missing = [k for k in weights if k not in criteria or k not in norms]
    if missing:
        raise ScoringError(f"criterion '{missing[0]}' has a weight but no value or normalisation")
    if version not in ("v1", "v2"):
        raise ScoringError(f"unknown score version '{version}' (valid: v1, v2)")
    if not int(criteria["swingup_success"]):
        return 0.0
    terms = np.array([weights[k] * float(criteria[k]) / float(norms[k]) for k in weights])
    if version == "v2":
        return float(1.0 - np.sum(np.tanh(np.pi * terms)) / len(terms))
    return float(1.0 - np.sum(terms))


def score_trajectory(
    traj_or_path: Trajectory | str | Path, params: ModelParameters, stage: str = "v2"
) -> dict:
    """The ``performance`` object of scores.json for one run (a :class:`Trajectory` or a reference-layout CSV).

    Keys: swingup_success, swingup_time, energy, torque_cost, torque_smoothness, velocity_cost, realai_score, then
    the weight-0 extras max_torque, integrated_torque, n_swingups, uptime. JSON-safe convention: a swing-up time
    of inf (trajectory shorter than 0.99 t_final) is stored as the trajectory's last time T[-1] (still a failure,
    like a run that never stays up); any other non-finite value (a diverged run) is stored as None.
    """
    st = load_stage(stage)
    traj = traj_or_path if isinstance(traj_or_path, Trajectory) else read_trajectory_csv(traj_or_path)
    T, X, U = traj.rows()
    crit = performance_criteria(T, X, U, params, st.performance, t_final=st.t_final)
    score = realai_score(crit, st.performance, str(st.performance.get("score_version", "v2")))
    if math.isinf(crit["swingup_time"]):
        crit["swingup_time"] = float(T[-1])
    out: dict[str, Any] = {k: crit[k] for k in PERFORMANCE_KEYS if k != "realai_score"}
    out["realai_score"] = score
    out.update({k: v for k, v in crit.items() if k not in out})
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
