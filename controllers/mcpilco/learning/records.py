"""What a training run reads and writes besides its settings: the initial policy (:func:`resolve_init`), and its
outputs (:func:`write_outputs`): ``policy.npz`` + ``policy.json`` (the kept policy and the run's record: command,
seed, commit, wall time, interaction, the initial policy's sha256, the recipe, the history per trial), every trial's
policy under ``trials/`` and, on stage hw, ``transitions.npz`` (all data the model was learnt from)."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from controllers.mcpilco.learning.loop import InitialPolicy
from controllers.mcpilco.learning.settings import Recipe
from controllers.mcpilco.policy.files import HEAD_KEYS, PolicyFileError, load_policy, save_policy
from controllers.registry import controller_config
from simulator.errors import (
    InitPolicyError,
)
from simulator.trajectory import write_atomic

PROJECT_ROOT = Path(__file__).resolve().parents[3]
ROBOTS = ("acrobot", "pendubot")


def git_commit(repo: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the repository, with ``+dirty`` when the code that trains (simulator/,
    controllers/) has uncommitted changes; ``"unknown"`` if git is unavailable."""
    repo = repo or PROJECT_ROOT
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10, check=False)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "simulator", "controllers"], cwd=repo,
                               capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if out.returncode != 0:
        return "unknown"
    return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def deployed_policy(robot: str, name: str = "mcpilco") -> Path:
    """The policy file the registered deployment ``name`` deploys for ``robot``."""
    return _shipped(controller_config(name, robot)["policy"])


def _shipped(given: str) -> Path:
    path = Path(given).expanduser()
    return (path if path.is_absolute() or path.exists() else PROJECT_ROOT / path).resolve()


def resolve_init(robot: str, spec: str, plain: bool = False) -> InitialPolicy:
    """``spec``: a policy npz, a run folder (its ``policy.npz``) or a robot folder (``trained_policies/<robot>``:
    the policy ``mcpilco`` deploys); relative paths from the current folder, then from the project root. A trial
    file (``trials/trial_k.npz``) carries its run's record (``policy.json`` there); transitions shipped beside the
    policy (``transitions.npz``: X, U, Xn) come with it. ``plain``: a policy with a balance head is refused. Raises
    :class:`InitPolicyError`."""
    given = Path(spec).expanduser()
    path = (given if given.is_absolute() or given.exists() else PROJECT_ROOT / given).resolve()
    if not path.exists():
        raise InitPolicyError(f"--init: '{spec}' does not exist (a robot folder, a run folder or a policy .npz)")
    robot_dir = (PROJECT_ROOT / "trained_policies" / robot).resolve()
    if path.is_dir():
        if (path / "policy.npz").is_file():
            path = path / "policy.npz"
        elif path == robot_dir:
            path = deployed_policy(robot)
        elif any((path / r).is_dir() for r in ROBOTS) or path.name in ROBOTS:
            raise InitPolicyError(f"--init: '{spec}' is not the robot folder of {robot} (expected {robot_dir}) "
                                  "and holds no policy.npz")
        else:
            raise InitPolicyError(f"--init: folder '{spec}' holds no policy.npz (a robot folder, a run folder or a "
                                  "policy .npz)")
    elif path.suffix != ".npz":
        raise InitPolicyError(f"--init: '{spec}' is not a policy .npz file")
    try:
        arrays, meta = load_policy(path)
    except PolicyFileError as err:
        raise InitPolicyError(f"--init: {err}") from None
    if plain and HEAD_KEYS[0] in arrays:
        raise InitPolicyError(f"--init: '{spec}' has a balance head; this recipe trains the plain form")
    run_folder = path.parent.parent if path.parent.name == "trials" else path.parent
    if "wall_time_s" not in meta and path.parent.name == "trials":  # a trial file: its training run's record
        run_json = run_folder / "policy.json"
        if run_json.is_file():
            try:
                meta = {**json.loads(run_json.read_text(encoding="utf-8")), **meta}
            except (UnicodeDecodeError, json.JSONDecodeError) as err:
                raise InitPolicyError(f"--init: '{run_json}' is not valid json: {str(err).splitlines()[0]}") from None
    if meta.get("robot") not in (None, robot):
        raise InitPolicyError(f"--init: '{spec}' is a {meta['robot']} policy, not a {robot} one")
    return InitialPolicy(path, arrays, meta, load_transitions(run_folder / "transitions.npz"))


def load_transitions(path: Path) -> dict[str, np.ndarray] | None:
    """Shipped training transitions (X [n, 4], U [n], Xn [n, 4]), or None when there is no such file."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.array(z[k], dtype=float) for k in ("X", "U", "Xn")}
    except Exception as err:  # noqa: BLE001 - zipfile, EOF, format and key errors of a damaged file alike
        text = f"{type(err).__name__}: {err}".splitlines()[0]
        raise InitPolicyError(f"--init: transitions '{path}' is not readable ({text})") from None
    n = len(data["U"])
    if data["X"].shape != (n, 4) or data["Xn"].shape != (n, 4) or data["U"].shape != (n,):
        raise InitPolicyError(f"--init: transitions '{path}': expected X [n, 4], U [n], Xn [n, 4]")
    if not all(np.isfinite(v).all() for v in data.values()):
        raise InitPolicyError(f"--init: transitions '{path}' have non-finite values")
    return data


def _relative(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(PROJECT_ROOT)) if path.is_relative_to(PROJECT_ROOT) else str(path)


def training_record(recipe: Recipe, result: dict[str, Any], command: str, seed: int,
                    init: InitialPolicy | None) -> dict[str, Any]:
    """The kept policy's json: what ran and what it cost. Wall time and interaction include the initial policy's own
    training (its json's totals); ``own_*`` are this run's alone."""
    im = init.meta if init is not None else {}
    meta: dict[str, Any] = {
        "u_max": recipe.u_max, "robot": recipe.robot, "variant": recipe.name, "stage": recipe.stage,
        "active_joint": 0 if recipe.robot == "pendubot" else 1, "control_period_s": recipe.model.Ts,
        "hold_mode": recipe.opt.hold_mode, "training_command": command, "seed": seed,
        "wall_time_s": round(result["wall_seconds"] + float(im.get("wall_time_s", 0.0)), 1),
        "interaction_s": result["interaction_seconds"] + float(im.get("interaction_s", 0.0)),
        "own_wall_time_s": round(result["wall_seconds"], 1),
        "own_interaction_s": result["interaction_seconds"],
        "init_policy": None if init is None else {
            "path": _relative(init.path), "sha256": sha256(init.path), "wall_time_s": im.get("wall_time_s"),
            "interaction_s": im.get("interaction_s"), "commit": im.get("commit"),
            "training_command": im.get("training_command"),
            "shipped_transitions": 0 if init.transitions is None else len(init.transitions["U"])},
        "commit": git_commit(),
        "chosen_trial": result["chosen_trial"],
        "config": recipe.to_dict(),
        "history": result["history"],
    }
    return meta


def write_outputs(out: Path, result: dict[str, Any], meta: dict[str, Any]) -> None:
    """``out/policy.npz`` + ``.json`` (the trials' files were written by the loop)."""
    save_policy(Path(out) / "policy.npz", result["arrays"], meta)


def write_deployment(out: Path, robot: str, result: dict[str, Any], meta: dict[str, Any]) -> None:
    """A run on a robot: ``out/deployment.yml``, the deployment (options of
    controllers/mcpilco/deployment/options.py for ``robot``: the kept policy, beside the file, and the stabiliser
    learnt with the robot, or the policy alone without one), and ``out/deployment.json``, its record (the command,
    seed, commit, wall time, the robot time the robot's clock counted and its trials)."""
    opts: dict[str, Any] = {"policy": "policy.npz", "u_max": meta["u_max"], "hold_mode": meta["hold_mode"]}
    stab = result.get("stabiliser")
    opts.update(stab.options() if stab is not None else {"use_lqr": False})
    lines = ["# written by python -m controllers.mcpilco.train (deployment.json: how); score it with",
             f"# python -m scoring.run --controller mcpilco --robot {robot} --stage STAGE --set deployment=THIS_FOLDER",
             f"{robot}:"]
    lines += [f"  {k}: {json.dumps(v)}" for k, v in opts.items()]
    write_atomic(Path(out) / "deployment.yml", "\n".join(lines) + "\n")
    record = {"command": meta["training_command"], "seed": meta["seed"], "commit": meta["commit"],
              "wall_time_s": round(result["wall_seconds"], 1), "robot_time_s": result["interaction_seconds"],
              "robot": result.get("robot"), "chosen_trial": result["chosen_trial"],
              "stabiliser": None if stab is None else {"level": stab.level, "A": stab.A.tolist(), "B": stab.B.tolist(),
                                                       **({"model_level": result["model_level"]}
                                                          if "model_level" in result else {})}}
    write_atomic(Path(out) / "deployment.json", json.dumps(record, indent=2) + "\n")
