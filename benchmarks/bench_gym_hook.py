"""What the gymnasium hook (scoring/gym_hook.py, installed as dpbench_gym_hook.py + .pth) costs: interpreter
start-up and ``import gymnasium``, with and without it, side by side.

    python benchmarks/bench_gym_hook.py [--repeat 21]

Needs this interpreter's environment to have dpbench installed (make does it: the hook's two files are in its
site-packages). The comparison is made in two throwaway virtual environments that see this environment's packages
through a .pth line (whose folders' own .pth files Python does not run), identical but for the hook's two files,
copied from this installation into one of them: so "without" is really without, not the hook switched off.
Alternated runs; medians, with the spread (min-max). Then the hook's own work, timed in one process: its
``find_spec("gymnasium")`` against the path finder's, and the registration of the two ids.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import site
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
import venv
from pathlib import Path

FILES = ("dpbench_gym_hook.py", "dpbench_gym_hook.pth")

IN_PROCESS = """
import importlib.machinery, sys, time
import dpbench_gym_hook as hook
import gymnasium as gym
n = 2000
t = time.perf_counter()
for _ in range(n):
    importlib.machinery.PathFinder.find_spec("gymnasium")
path_finder = (time.perf_counter() - t) / n
t = time.perf_counter()
for _ in range(n):
    hook.GymnasiumHook.find_spec("gymnasium")
ours = (time.perf_counter() - t) / n
t = time.perf_counter()
for _ in range(n):
    hook.GymnasiumHook.find_spec("numpy")
other = (time.perf_counter() - t) / n
t = time.perf_counter()
for _ in range(n):
    for env_id in hook.ENVS:
        del gym.registry[env_id]
    hook.register(gym)
register = (time.perf_counter() - t) / n
print(path_finder * 1e6, ours * 1e6, other * 1e9, register * 1e6)
"""


def machine() -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average {load:.2f}, " \
           f"Python {platform.python_version()}"


def make_env(folder: Path, with_hook: bool) -> Path:
    venv.EnvBuilder(with_pip=False).create(folder)
    py = folder / "bin" / "python"
    purelib = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (purelib / "_bench_deps.pth").write_text("\n".join(deps) + "\n")
    if with_hook:
        installed = Path(sysconfig.get_paths()["purelib"])
        for name in FILES:
            shutil.copy(installed / name, purelib / name)
        # its bytecode, as pip writes it at install (this copy would otherwise compile at every start-up where
        # PYTHONDONTWRITEBYTECODE is set)
        subprocess.run([str(py), "-m", "py_compile", str(purelib / FILES[0])], check=True)
    return py


def importtime(py: Path, code: str, module: str, cwd: Path) -> tuple[float, float]:
    """(wall seconds of the whole interpreter, cumulative µs of ``module`` in -X importtime)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DPBENCH_GYM_HOOK")}
    t = time.perf_counter()
    proc = subprocess.run([str(py), "-X", "importtime", "-c", code], cwd=cwd, env=env, capture_output=True,
                          text=True, check=True)
    wall = time.perf_counter() - t
    found = re.findall(rf"^import time:\s+\d+ \|\s+(\d+) \|\s*{re.escape(module)}$", proc.stderr, re.MULTILINE)
    if not found:
        raise SystemExit(f"no import-time line for {module} in: {proc.stderr[-500:]}")
    return wall, float(found[-1])


def spread(values: list[float], scale: float = 1.0, digits: int = 1) -> str:
    v = [x * scale for x in values]
    return f"{statistics.median(v):.{digits}f} ({min(v):.{digits}f}-{max(v):.{digits}f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=21)
    args = ap.parse_args()
    installed = Path(sysconfig.get_paths()["purelib"])
    missing = [name for name in FILES if not (installed / name).is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not in {installed}: install dpbench first (pip install -e .)",
              file=sys.stderr)
        raise SystemExit(2)
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pys = {"without": make_env(tmp / "without", False), "with": make_env(tmp / "with", True)}
        cases = {"start-up (python -c pass)": ("pass", "site"),
                 "import gymnasium": ("import gymnasium", "gymnasium")}
        results = {(case, which): [] for case in cases for which in pys}
        for _ in range(args.repeat):
            for case, (code, module) in cases.items():
                for which, py in pys.items():
                    results[case, which].append(importtime(py, code, module, tmp))
        print(f"{args.repeat} alternated runs each; median (min-max)")
        print("| what | without the hook | with it | difference of the medians |")
        print("|---|---|---|---|")
        for case, (_code, module) in cases.items():
            for k, label, scale, unit in ((1, f"`-X importtime`, `{module}` cumulative", 1e-3, "ms"),
                                          (0, "wall of the interpreter", 1e3, "ms")):
                a = [r[k] for r in results[case, "without"]]
                b = [r[k] for r in results[case, "with"]]
                diff = (statistics.median(b) - statistics.median(a)) * scale
                print(f"| {case}: {label} | {spread(a, scale, 2)} {unit} | {spread(b, scale, 2)} {unit} | "
                      f"{diff:+.2f} {unit} |")
        own = [importtime(pys["with"], "pass", "dpbench_gym_hook", tmp)[1] for _ in range(args.repeat)]
        print(f"| the hook's own import at start-up (`dpbench_gym_hook`, cumulative) | | {spread(own, 1, 0)} µs | |")
        proc = subprocess.run([str(pys["with"]), "-c", IN_PROCESS], cwd=tmp, capture_output=True, text=True,
                              check=True)
        path_finder, ours, other, register = map(float, proc.stdout.split())
        print(f"in one process: find_spec('gymnasium') {ours:.1f} µs through the hook against {path_finder:.1f} µs "
              f"from the path finder alone; the hook's find_spec for any other name {other:.0f} ns; "
              f"registering the two ids {register:.1f} µs")


if __name__ == "__main__":
    main()
