"""A plain ``gymnasium.make("dpbench/...")`` in an interpreter where nothing was imported first: run as a script in a
subprocess (:func:`probe`) by tests/test_gym_hook.py (the project's environment, an editable install) and
tests/test_wheel.py (a fresh environment with the wheel installed); :func:`check` is what both require of it."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

OURS = ("scoring", "simulator", "controllers", "leaderboard", "gymnasium", "numpy", "torch")


def main() -> None:
    warnings.simplefilter("error")  # a second registration would warn (gymnasium: "Overriding environment")
    at_start = sorted(m for m in sys.modules if m.split(".")[0] in OURS)
    hook = sys.modules.get("dpbench_gym_hook")
    import gymnasium as gym

    after_gymnasium = sorted(m for m in sys.modules if m.split(".")[0] in OURS[:4])
    registered = {env_id: gym.registry[env_id].entry_point for env_id in gym.registry if env_id.startswith("dpbench/")}
    made = []
    for env_id, kwargs in (("dpbench/Pendubot-v0", {}), ("dpbench/Acrobot-v0", {}),
                           ("dpbench/Acrobot-v0", {"stage": "v2"})):
        env = gym.make(env_id, **kwargs)
        made.append({"id": env.spec.id, "version": env.spec.version, "stage": env.unwrapped.stage.name,
                     "joint": env.unwrapped.joint, "module": sys.modules[type(env.unwrapped).__module__].__file__})
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # check_env's own notes are not what this probe is about
        from gymnasium.utils.env_checker import check_env

        for env_id in ("dpbench/Pendubot-v0", "dpbench/Acrobot-v0"):
            check_env(gym.make(env_id).unwrapped)
    import scoring.gym_env  # registers too: must be silent and add nothing

    print(json.dumps({"at_start": at_start, "hook": getattr(hook, "__file__", None),
                      "after_gymnasium": after_gymnasium, "registered": registered, "made": made,
                      "ids_after_import": scoring.gym_env.ENV_IDS,
                      "dpbench_ids": sorted(e for e in gym.registry if e.startswith("dpbench/")),
                      "loaders": [type(gym.__loader__).__name__, type(gym.__spec__.loader).__name__]}))


def probe(python: Path | str, cwd: Path, env: dict[str, str]) -> dict:
    proc = subprocess.run([str(python), __file__], cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def check(out: dict, hook_in: Path, package_in: Path) -> None:
    """Nothing of ours (nor gymnasium, numpy) at start-up but the hook, from ``hook_in``; nothing of ours after
    ``import gymnasium`` but two ids with string entry points; the envs made from the package in ``package_in``."""
    assert out["at_start"] == [] and out["hook"] and Path(out["hook"]).parent == hook_in, out
    assert out["after_gymnasium"] == [], out
    ids = ["dpbench/Acrobot-v0", "dpbench/Pendubot-v0"]
    assert out["registered"] == dict.fromkeys(ids, "scoring.gym_env:DoublePendulumEnv"), out
    assert [(m["id"], m["version"], m["stage"], m["joint"]) for m in out["made"]] == [
        ("dpbench/Pendubot-v0", 0, "v2", 0), ("dpbench/Acrobot-v0", 0, "v2", 1), ("dpbench/Acrobot-v0", 0, "v2", 1)]
    assert all(Path(m["module"]).resolve() == package_in / "scoring" / "gym_env.py" for m in out["made"]), out
    assert out["dpbench_ids"] == ids and sorted(out["ids_after_import"]) == ids, out
    assert out["loaders"] == ["SourceFileLoader", "SourceFileLoader"], out  # gymnasium's own, given back


if __name__ == "__main__":
    main()
