"""The kernels ahead of time (simulator.jit): the same bits as numba's JIT on every kind of benchmark run, no numba
in a process that only needs them, a stale or missing module never used, and a call the module cannot take
answered by the JIT."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scoring.aot import AOT_CONTROLLERS
from simulator import jit

ROOT = Path(__file__).resolve().parents[1]

# a child process: every kind of stage-v2 run (nominal and the robustness sweeps' kinds, scoring.warm.sample_runs)
# of the AOT controllers on both robots, full length; prints the digests of the records and which path ran
CHILD = r"""
import hashlib, json, sys
import numpy as np
from controllers.registry import make_controller
from scoring.runner import nominal_run
from scoring.robustness import noise_rngs
from scoring.warm import sample_runs
from simulator import jit
from simulator.simulate import SimConfig, simulate_batch
from simulator.stage import load_stage

stage = load_stage("v2")
out = {}
for robot in ("pendubot", "acrobot"):
    params = stage.robot_parameters(robot)
    runs = sample_runs(stage, robot)
    for name in sys.argv[1].split(","):
        ctrl = make_controller(name, robot, params)
        res = simulate_batch(ctrl, [r.params for r in runs], [r.disturbances for r in runs], noise_rngs(runs, 0),
                             config=SimConfig.from_stage(stage))
        nom = nominal_run(ctrl, params, stage)
        h = hashlib.sha256()
        for a in (res.X, res.U, res.X_meas, res.U_con, nom.X, nom.U):
            h.update(np.ascontiguousarray(a).tobytes())
        out[f"{robot}/{name}"] = h.hexdigest()
print(json.dumps({"digests": out, "aot": jit.aot_active(), "numba": "numba" in sys.modules}))
"""


def _child(names: str, **env: str) -> dict:
    e = dict(os.environ, PYTHONPATH=str(ROOT), **env)
    proc = subprocess.run(check=False, args=[sys.executable, "-c", CHILD, names], cwd=ROOT, env=e, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def aot_dir() -> Path:
    """The built AOT module's folder (``make`` builds it). The tests of the module skip, with the reason, where the
    kernels are not in use (``DPBENCH_JIT=1``: .ci/run's second numeric environment) or not compiled."""
    if os.environ.get("DPBENCH_JIT", "") not in ("", "0"):
        pytest.skip("DPBENCH_JIT=1: this run uses numba's JIT, not the kernels compiled ahead of time")
    if jit.aot_path() is None:
        pytest.skip(f"the kernels are not compiled ahead of time for the current sources (no {jit.aot_name()} "
                    f"module in {jit.AOT_DIR}; `make aot` builds it)")
    return jit.AOT_DIR


@pytest.mark.xdist_group("jit")
def test_aot_and_jit_give_the_same_bits_on_every_kind_of_run(aot_dir):
    names = ",".join(AOT_CONTROLLERS)
    aot = _child(names, DPBENCH_AOT_DIR=str(aot_dir))
    ref = _child(names, DPBENCH_AOT_DIR=str(aot_dir), DPBENCH_JIT="1")
    assert aot["aot"] and not aot["numba"], "the AOT module was not used, or numba was imported beside it"
    assert not ref["aot"] and ref["numba"]
    assert aot["digests"] == ref["digests"]
    assert len(aot["digests"]) == 2 * len(AOT_CONTROLLERS)


@pytest.mark.xdist_group("jit")
def test_a_benchmark_process_with_the_module_never_imports_numba(aot_dir, tmp_path):
    code = ("import sys, runpy; sys.argv = ['scoring.run'] + sys.argv[1:]\n"
            "try:\n    runpy.run_module('scoring.run', run_name='__main__')\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "print('NUMBA', 'numba' in sys.modules)")
    proc = subprocess.run(check=False, args=[sys.executable, "-c", code, "--controller", "mcpilco", "--robot", "acrobot", "--jobs", "1",
                           "--no-plots", "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True,
                          text=True, env=dict(os.environ, PYTHONPATH=str(ROOT), DPBENCH_AOT_DIR=str(aot_dir)),
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "NUMBA False" in proc.stdout


def test_a_module_built_from_other_sources_is_not_loaded(aot_dir, tmp_path, monkeypatch):
    built = jit.aot_path()
    stem = built.name.split(".")[0]
    shutil.copy(built, tmp_path / built.name.replace(stem, "_dpbench_kernels_0123456789abcdef"))
    monkeypatch.setattr(jit, "AOT_DIR", tmp_path)
    monkeypatch.setattr(jit, "_STATE", {"jit": False, "aot": None, "aot_loaded": False})
    assert jit.aot_path() is None  # the current sources' hash names another file
    assert jit._load_aot() is None and not jit.aot_active()


def test_the_module_name_changes_with_any_kernel_source_and_numba(tmp_path, monkeypatch):
    name = jit.aot_name()
    original = jit._source
    for module in jit.AOT_MODULES:
        src = tmp_path / (module + ".py")
        src.write_text(original(module).read_text() + "\n# changed\n")
        with monkeypatch.context() as m:
            m.setattr(jit, "_source", lambda mod, module=module, src=src: src if mod == module else original(mod))
            assert jit.aot_name() != name, module
    assert jit.aot_name() == name
    monkeypatch.setattr(jit, "_numba_version", lambda: "0.0.0")
    assert jit.aot_name() != name


@pytest.mark.xdist_group("jit")
def test_a_call_the_module_cannot_take_goes_to_the_jit(aot_dir):
    """runs_first is compiled for float64 records; float32 ones (a signature the module lacks) still work, through
    numba, and agree with the float64 call on the same values."""
    code = r"""
import json, sys
import numpy as np
from simulator import kernels, jit
a = np.arange(2 * 3 * 4, dtype=np.float64).reshape(2, 3, 4)
first = kernels.runs_first(a)
used_aot = jit.aot_active() and "numba" not in sys.modules
b = kernels.runs_first(a.astype(np.float32))
print(json.dumps({"aot_first": used_aot, "numba_after": "numba" in sys.modules,
                  "same": bool(np.array_equal(first, b) and np.array_equal(first, a.transpose(1, 0, 2)))}))
"""
    proc = subprocess.run(check=False, args=[sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), DPBENCH_AOT_DIR=str(aot_dir)))
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out == {"aot_first": True, "numba_after": True, "same": True}


def test_jit_all_puts_dispatchers_in_place_of_the_kernels():
    """In this (test) process: after the switch every kernel module's globals hold numba dispatchers, so kernels
    that call kernels compile, and Kernel objects still held elsewhere call the same dispatcher."""
    from controllers.mcpilco.deployment import kernels as deployment_kernels
    from simulator import kernels

    held = jit._KERNELS[0]
    jit.jit_all()
    import numba

    for module in (kernels, deployment_kernels):
        for name, value in vars(module).items():
            assert not isinstance(value, jit.Kernel), f"{module.__name__}.{name} is still a Kernel"
    assert isinstance(kernels.measure, numba.core.dispatcher.Dispatcher)
    assert held.dispatcher() is held._call
    x = np.array([[0.1, -0.2, 0.3, 0.4]])
    out = np.empty((1, 4))
    Xm = np.empty((1, 1, 4))
    kernels.measure(0, x, np.zeros((1, 1, 4)), np.zeros(1, np.int64), np.zeros(1, np.bool_), False, False,
                    np.zeros((1, 4)), np.zeros((1, 1, 4)), Xm, out)
    assert np.array_equal(out, x)


def _steps(controller, X, n):
    """Runs in a spawned process: ``controller`` arrives through multiprocessing's own transport (as on Dask)."""
    return [controller.get_control_batch(k * 0.002, X) for k in range(1, n)]


def _call(kernel, a):
    return kernel(a)


TRANSPORT_CHILD = r"""
import copy, json, sys
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
import numpy as np
from controllers.registry import make_controller
from simulator import jit, kernels
from simulator.stage import load_stage
from tests.test_jit import _call, _steps

params = load_stage("v2").robot_parameters("pendubot")
c = make_controller("mcpilco", "pendubot", params)
c.reset_batch(3)
X = np.array([[0.1, 0.0, 0.0, 0.0], [3.1, 0.05, 0.1, 0.0], [1.0, -0.5, 2.0, 1.0]])
c.get_control_batch(0.0, X)
aot_chosen = all(type(f).__name__ != "Kernel" for f in c._kernels) and jit.aot_active()
a = np.arange(24.0).reshape(2, 3, 4)
with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
    remote = pool.submit(_steps, c, X, 60).result()
    kernel_remote = pool.submit(_call, kernels.runs_first, a).result()
copied = _steps(copy.deepcopy(c), X, 60)
local = _steps(c, X, 60)
same = [bool(np.array_equal(u, v)) for u, v in zip(local, remote)] + [bool(np.array_equal(u, v)) for u, v in zip(local, copied)]
same.append(bool(np.array_equal(kernel_remote, kernels.runs_first(a))))
print(json.dumps({"aot": aot_chosen, "numba": "numba" in sys.modules, "same": all(same) and len(same) == 119}))
"""


@pytest.mark.xdist_group("jit")
def test_kernels_and_a_used_deployment_travel_to_another_process_and_copy(aot_dir):
    """A Kernel travels to a spawned process by name; a used fused MC-PILCO deployment (its AOT functions chosen)
    travels there through multiprocessing's transport (as to a Dask worker) and deep-copies, and both step to the
    same torques as the original."""
    proc = subprocess.run(check=False, args=[sys.executable, "-c", TRANSPORT_CHILD], cwd=ROOT, capture_output=True,
                          text=True, timeout=600,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), DPBENCH_AOT_DIR=str(aot_dir)))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"aot": True, "numba": False, "same": True}


def test_the_argument_check_takes_exactly_the_compiled_types():
    fits = jit._checker(["f8:2", "i8:1", "b1:1", "i", "f", "b"])
    a, i, m = np.zeros((3, 4)), np.zeros(3, np.int64), np.zeros(3, bool)
    assert fits(a, i, m, 1, 0.5, True)
    # an equal dtype that is not the canonical object (as arrays rebuilt from bytes carry)
    same_kind = a.view(np.dtype(np.float64).newbyteorder("="))
    assert same_kind.dtype is not a.dtype
    assert fits(same_kind, i, m, np.int64(1), np.float64(0.5), np.bool_(False))
    ro = a.copy()
    ro.flags.writeable = False
    bad = [(a.astype(np.float32), i, m, 1, 0.5, True), (a[:, ::2], i, m, 1, 0.5, True), (ro, i, m, 1, 0.5, True),
           (a.astype(">f8"), i, m, 1, 0.5, True), (a[None], i, m, 1, 0.5, True), (a, i.astype(np.int32), m, 1, 0.5, True),
           (a, i, m.astype(np.int8), 1, 0.5, True), (a, i, m, True, 0.5, True), (a, i, m, 1.0, 0.5, True),
           (a, i, m, 1, 1, True), (a, i, m, 1, 0.5, 1), (a, i, m, 1, 0.5), (a.tolist(), i, m, 1, 0.5, True)]
    for args in bad:
        assert not fits(*args)
