"""A non-editable install carries every file a command reads: build the wheel, install it into a fresh virtual
environment and score ``mcpilco`` from another folder (its dependencies come from the project's environment through
a .pth file, so the test needs no network and no minutes of dependency installs; the wheel itself is installed
with --no-deps and nothing of the checkout is on the path). There a plain ``gymnasium.make("dpbench/Pendubot-v0")``
works (the gymnasium hook at the top of site-packages, scoring/gym_hook.py), and ``pip uninstall`` removes the
hook with the rest."""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

from tests import gym_probe
from tests.cli import ROOT
from tests.small_stage import small_stage_file


def run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, (cmd, proc.stdout[-3000:], proc.stderr[-3000:])
    return proc


def test_wheel_installed_elsewhere_scores_mcpilco(tmp_path):
    dist = tmp_path / "dist"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist),
         str(ROOT)], cwd=tmp_path)
    (wheel,) = dist.glob("dpbench-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = [f"trained_policies/{rel}" for rel in json.loads((ROOT / "trained_policies" / "manifest.json").read_text())
               ["files"]]
    assert sorted(n for n in names if n.startswith("trained_policies/") and n.endswith(".npz")) == sorted(shipped)
    assert wheel.stat().st_size <= 3 * 2**20  # the wheel ships only what is deployed
    for needed in (*shipped, "trained_policies/manifest.json", "trained_policies/acrobot/mcpilco_report/policy.json",
                   "leaderboard/published_v2.yml", "leaderboard/published_v3.yml", "leaderboard/published_hw.yml",
                   "simulator/stages/v2.yml", "controllers/data/roa_pendubot.json",
                   "controllers/mcpilco/deployment/mcpilco.yml", "controllers/ilqr/data/pendubot_trajectory.csv",
                   "leaderboard/results/pendubot/tvlqr/scores.json", "leaderboard/results/hw/pendubot/mcpilco/scores.json",
                   "leaderboard/results/v3/acrobot/mcpilco/scores.json", "dpbench_gym_hook.py", "dpbench_gym_hook.pth"):
        assert needed in names, needed
    assert sorted(n for n in names if "/" not in n) == ["dpbench_gym_hook.pth", "dpbench_gym_hook.py"]  # nothing else
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)], cwd=tmp_path)
    purelib = run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path)
    deps = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (Path(purelib.stdout.strip()) / "_dpbench_test_deps.pth").write_text("\n".join(deps) + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DPBENCH_DEBUG")}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1", MPLBACKEND="Agg")
    probe = "import simulator, trained_policies, scoring; print(simulator.__file__); print(trained_policies.__file__)"
    where = run([str(py), "-c", probe], cwd=elsewhere, env=env)
    assert all(str(env_dir) in line for line in where.stdout.split()), where.stdout
    stage = small_stage_file(tmp_path)
    args = ["--controller", "mcpilco", "--robot", "pendubot", "--stage", str(stage), "--jobs", "2", "--no-plots",
            "--quiet", "--out"]
    installed = run([str(py), "-m", "scoring.run", *args, "out"], cwd=elsewhere, env=env)
    assert "(published)" in installed.stdout and "ours (stored" in installed.stdout
    checkout = run([sys.executable, "-m", "scoring.run", *args, str(tmp_path / "checkout")], cwd=ROOT,
                   env=dict(env, PYTHONPATH=str(ROOT)))
    assert checkout.returncode == 0
    for name in ("scores.json", "robustness_runs.csv", "trajectory.csv"):
        assert (elsewhere / "out" / name).read_bytes() == (tmp_path / "checkout" / name).read_bytes(), name
    listed = run([str(py), "-m", "scoring.run", "--list"], cwd=elsewhere, env=env)
    assert "mcpilco" in listed.stdout
    site_dir = Path(purelib.stdout.strip())
    gym_probe.check(gym_probe.probe(py, elsewhere, env), site_dir, site_dir)  # gymnasium.make("dpbench/...") with no import first
    run([sys.executable, "-m", "pip", "--python", str(py), "uninstall", "-q", "-y", "dpbench"], cwd=tmp_path)
    left = [p.name for folder in (site_dir, site_dir / "__pycache__") if folder.is_dir() for p in folder.iterdir()]
    assert [name for name in left if "dpbench" in name] == ["_dpbench_test_deps.pth"], left
    after = run([str(py), "-c", ("import gymnasium, sys; print('dpbench' in ' '.join(gymnasium.registry), "
                 "[m for m in sys.modules if 'dpbench' in m])")], cwd=elsewhere, env=env)
    assert after.stdout.strip() == "False []" and after.stderr == "", after
