"""dpbench's gymnasium ids, registered when gymnasium is imported: ``gymnasium.make("dpbench/Pendubot-v0")`` works
in any environment where dpbench is installed, with no import of ours first.

Gymnasium 1.x loads no ``gymnasium.envs`` entry points (0.26-0.29 did), so the install ships this file at the top
of site-packages as ``dpbench_gym_hook.py``, with ``dpbench_gym_hook.pth`` (setup.py's build step, for wheels and
editable installs alike). The .pth line, ``import dpbench_gym_hook; dpbench_gym_hook.install()``, runs at every
interpreter start-up and only puts :class:`GymnasiumHook` first on ``sys.meta_path`` (this module imports ``os``
and ``sys``, which start-up has loaded already). The hook acts on one import only, that of ``gymnasium`` itself:
the other finders find it, and once gymnasium's module has run, :func:`register` registers :data:`ENVS` with a
string entry point, so dpbench's modules are imported by ``gymnasium.make``, not before.

It is never in the way: any error inside is swallowed (``DPBENCH_DEBUG=1`` prints it), gymnasium then imports as
without it and ``gymnasium.make("scoring.gym_env:dpbench/Pendubot-v0")`` still works; ``DPBENCH_GYM_HOOK=0``
switches it off; :func:`register` skips an id already registered, so ``import scoring.gym_env`` (which registers
too, for a checkout used without installing) gives no second registration and no warning.
"""

import os
import sys

#: the environment variable that switches the hook off: 0 (or off, false, no)
SWITCH = "DPBENCH_GYM_HOOK"
#: what gymnasium.make imports (scoring/gym_env.py)
ENTRY_POINT = "scoring.gym_env:DoublePendulumEnv"
#: id -> the env's keyword arguments (the stage is a make argument, ``stage="v2"`` by default)
ENVS = {"dpbench/Pendubot-v0": {"robot": "pendubot"}, "dpbench/Acrobot-v0": {"robot": "acrobot"}}


def register(gym) -> list[str]:
    """Register every id of :data:`ENVS` in ``gym`` (the gymnasium module) that is not registered yet; the ids."""
    for env_id, kwargs in ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=dict(kwargs), max_episode_steps=None,
                         disable_env_checker=False)
    return list(ENVS)


def _swallowed() -> None:
    if os.environ.get("DPBENCH_DEBUG"):
        import traceback

        print(f"{__name__}: ignored (gymnasium imports without dpbench's ids):", file=sys.stderr)
        traceback.print_exc()


class _RegisteringLoader:
    """Gymnasium's own loader, which registers our ids once gymnasium's module has run (and then gives the module
    its loader back)."""

    def __init__(self, loader):
        self.loader = loader

    def __getattr__(self, name):  # the rest of the loader's interface (get_resource_reader, get_source...)
        if name == "loader":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self.loader, name)

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        try:
            self.loader.exec_module(module)
        finally:
            module.__loader__ = self.loader
            if getattr(module, "__spec__", None) is not None:
                module.__spec__.loader = self.loader
        try:
            register(module)
        except Exception:  # noqa: BLE001 - never in gymnasium's way: it imports without our ids
            _swallowed()


class GymnasiumHook:
    """The meta path finder (the class itself is the finder): None for every name but ``gymnasium``, for which it
    returns the spec the other finders give, its loader wrapped by one that registers our ids."""

    dpbench_gym_hook = True  # what install() and find_spec recognise a hook by (this file may be loaded twice)

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name != "gymnasium":
            return None
        try:
            for finder in list(sys.meta_path):
                find = None if getattr(finder, "dpbench_gym_hook", False) else getattr(finder, "find_spec", None)
                spec = find(name, path, target) if find is not None else None
                if spec is not None:
                    break
            else:
                return None
            if not hasattr(spec.loader, "exec_module"):
                return None
            spec.loader = _RegisteringLoader(spec.loader)
            return spec
        except Exception:  # noqa: BLE001 - never in gymnasium's way: the other finders go on as without us
            _swallowed()
            return None


def install() -> bool:
    """Put :class:`GymnasiumHook` first on ``sys.meta_path`` (once) unless ``DPBENCH_GYM_HOOK`` switches it off;
    register at once if gymnasium is imported already. True when the hook is on."""
    try:
        if os.environ.get(SWITCH, "1").strip().lower() in ("0", "off", "false", "no"):
            return False
        if not any(getattr(finder, "dpbench_gym_hook", False) for finder in sys.meta_path):
            sys.meta_path.insert(0, GymnasiumHook)
        if "gymnasium" in sys.modules:
            register(sys.modules["gymnasium"])
        return True
    except Exception:  # noqa: BLE001 - never in an interpreter's start-up
        _swallowed()
        return False
