"""``gymnasium.make("dpbench/Pendubot-v0")`` after installing alone (scoring/gym_hook.py, shipped by setup.py's build
step as dpbench_gym_hook.py + .pth at the top of site-packages): in this environment's editable install, in real
interpreters started for the purpose; switched off by DPBENCH_GYM_HOOK=0; a failing hook leaves ``import
gymnasium`` working and the module:id form too. (The wheel's install: tests/test_wheel.py.)"""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
import sysconfig
import types
from pathlib import Path

import pytest

from scoring import gym_hook
from tests.cli import ROOT
from tests.gym_probe import check, probe

pytest.importorskip("gymnasium")


def _installed() -> Path:
    """The purelib folder of this interpreter's dpbench install (skip when dpbench is not installed: a checkout
    used through PYTHONPATH has no hook, by design)."""
    purelib = Path(sysconfig.get_paths()["purelib"])  # (not sys.path: the checkout has a dpbench.egg-info)
    dists = list(importlib.metadata.distributions(name="dpbench", path=[str(purelib)]))
    if not dists:
        pytest.skip("dpbench is not installed in this interpreter's environment (make installs it: pip install -e .)")
    files = {str(f) for f in dists[0].files or ()}
    assert {"dpbench_gym_hook.py", "dpbench_gym_hook.pth"} <= files, "the install lacks the hook: setup.py's build step"
    return purelib


def _env(**extra: str) -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DPBENCH_DEBUG", "DPBENCH_GYM_HOOK")}
    return dict(e, OMP_NUM_THREADS="1", MPLBACKEND="Agg", **extra)


def _python(code: str, cwd: Path, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=_env(**extra), capture_output=True, text=True,
                          timeout=300, check=False)


def test_plain_make_in_the_editable_install(tmp_path):
    purelib = _installed()
    out = probe(sys.executable, tmp_path, _env())
    check(out, purelib, ROOT)
    installed = (purelib / "dpbench_gym_hook.py").read_bytes()
    assert installed == (ROOT / "scoring" / "gym_hook.py").read_bytes(), (
        "the installed hook is a copy of an older scoring/gym_hook.py: pip install -e . again (make does it)")
    assert (purelib / "dpbench_gym_hook.pth").read_text() == "import dpbench_gym_hook; dpbench_gym_hook.install()\n"


MAKE_BOTH = ("import gymnasium as gym\n"
             "try:\n    gym.make('dpbench/Pendubot-v0')\nexcept gym.error.NamespaceNotFound as err:\n    print('plain:', err)\n"
             "else:\n    print('plain: made')\n"
             "e = gym.make('scoring.gym_env:dpbench/Pendubot-v0'); print('module:id:', e.spec.id, e.unwrapped.joint)\n")


@pytest.mark.parametrize("value", ["0", "off"])
def test_switched_off_the_plain_id_is_not_found_and_module_id_works(tmp_path, value):
    _installed()
    proc = _python(MAKE_BOTH, tmp_path, DPBENCH_GYM_HOOK=value)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "plain: Namespace dpbench not found" in proc.stdout and "module:id: dpbench/Pendubot-v0 0" in proc.stdout


@pytest.mark.parametrize("breakage", [
    "hook.register = lambda gym: 1 / 0",  # a broken registration, after gymnasium's module has run
    "hook._RegisteringLoader = None",  # a broken find (the spec cannot be wrapped)
])
def test_a_failing_hook_leaves_import_gymnasium_working(tmp_path, breakage):
    _installed()
    code = f"import dpbench_gym_hook as hook\n{breakage}\n" + MAKE_BOTH
    proc = _python(code, tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-2000:]
    assert "plain: Namespace dpbench not found" in proc.stdout and "module:id: dpbench/Pendubot-v0 0" in proc.stdout
    debug = _python(code, tmp_path, DPBENCH_DEBUG="1")  # the swallowed error, shown on request
    assert debug.returncode == 0 and "dpbench_gym_hook: ignored" in debug.stderr, debug.stderr[-2000:]
    assert "ZeroDivisionError" in debug.stderr or "TypeError" in debug.stderr, debug.stderr[-2000:]


def test_start_up_without_gymnasium_installed_is_untouched(tmp_path):
    """The hook only looks: an import of gymnasium that fails fails as without it (here: gymnasium hidden)."""
    _installed()
    code = ("import sys\nclass Hide:\n    @staticmethod\n    def find_spec(name, path=None, target=None):\n"
            "        if name == 'gymnasium':\n            raise ModuleNotFoundError(\"No module named 'gymnasium'\")\n"
            "sys.meta_path.insert(1, Hide)\n"
            "try:\n    import gymnasium\nexcept ModuleNotFoundError as err:\n    print(err)\n")
    proc = _python(code, tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == "No module named 'gymnasium'", (proc.stdout, proc.stderr)


def test_register_skips_what_is_registered_and_install_is_once(monkeypatch):
    calls = []
    fake = types.SimpleNamespace(registry={"dpbench/Acrobot-v0": object()},
                                 register=lambda **kw: calls.append(kw) or fake.registry.setdefault(kw["id"], kw))
    assert gym_hook.register(fake) == ["dpbench/Pendubot-v0", "dpbench/Acrobot-v0"]
    assert [c["id"] for c in calls] == ["dpbench/Pendubot-v0"] and calls[0]["kwargs"] == {"robot": "pendubot"}
    assert calls[0]["entry_point"] == "scoring.gym_env:DoublePendulumEnv"
    gym_hook.register(fake)
    assert len(calls) == 1
    monkeypatch.setattr(sys, "meta_path", [f for f in sys.meta_path if not getattr(f, "dpbench_gym_hook", False)])
    monkeypatch.delenv(gym_hook.SWITCH, raising=False)
    assert gym_hook.install() and gym_hook.install()
    assert sum(bool(getattr(f, "dpbench_gym_hook", False)) for f in sys.meta_path) == 1
    assert sys.meta_path[0] is gym_hook.GymnasiumHook
    assert gym_hook.GymnasiumHook.find_spec("numpy") is None
    monkeypatch.setattr(sys, "meta_path", [f for f in sys.meta_path if not getattr(f, "dpbench_gym_hook", False)])
    monkeypatch.setenv(gym_hook.SWITCH, "0")
    assert not gym_hook.install() and not any(getattr(f, "dpbench_gym_hook", False) for f in sys.meta_path)
