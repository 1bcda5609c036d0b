"""Builds the AOT module of :mod:`simulator.jit`: ``python -m scoring.aot build`` (run by ``make``) or ``status``.

The signatures compiled are those the kernels of :data:`simulator.jit.AOT_MODULES` are called with on stage v2's
nominal run and every kind of its robustness runs (:func:`scoring.warm.sample_runs`, full length) for the
registered controllers of :data:`AOT_CONTROLLERS` on both robots, recorded from numba's JIT in this process; each
is compiled by ``numba.pycc`` from the kernel's own Python source, for a generic CPU of the architecture. Only
signatures whose arguments :func:`simulator.jit._checker` can check (C-contiguous writeable arrays of float64,
int64 or bool; int, float and bool scalars) are compiled; a call with any other goes to numba's JIT. A kernel that
only other kernels call has a signature of its own when numba compiled it in this process (a cold cache) and none
when it came from numba's cache, so such kernels are exported or not (16 or 15 signatures): harmless either way,
as the kernels that call them carry their own compiled copy.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from typing import Any

from simulator import jit
from simulator.jit import AOT_MODULES, ROOT

#: the registered controllers whose benchmark runs are recorded for the AOT module's signatures
AOT_CONTROLLERS = ("mcpilco", "mcpilco_report", "mcpilco_global", "mcpilco_hw", "lqr", "tvlqr", "ilqr_riccati")


def import_kernel_modules() -> None:
    for module in AOT_MODULES:
        importlib.import_module(module)


def record_signatures() -> dict[str, list[Any]]:
    """{kernel: [numba signatures]} of the AOT modules' kernels after stage v2's nominal run and every kind of its
    robustness runs (:func:`scoring.warm.sample_runs`) for every registered controller of
    :data:`AOT_CONTROLLERS` on both robots, compiled by numba's JIT."""
    from controllers.registry import make_controller
    from scoring.chunks import nominal_run, simulate_chunk
    from scoring.warm import sample_runs
    from simulator.stage import load_stage

    import_kernel_modules()
    jit.jit_all()
    stage = load_stage("v2")
    for robot in ("pendubot", "acrobot"):
        params = stage.robot_parameters(robot)
        runs = sample_runs(stage, robot)
        for name in AOT_CONTROLLERS:
            ctrl = make_controller(name, robot, params)
            nominal_run(ctrl, params, stage)
            simulate_chunk(ctrl, runs, stage)
    out: dict[str, list[Any]] = {}
    for k in jit._KERNELS:
        if k.__module__ in AOT_MODULES and k._dispatcher is not None and k._dispatcher.overloads:
            out[k.export_name] = [cres.signature for cres in k._dispatcher.overloads.values()]
    return out


def build(verbose: bool = True) -> Path:
    """Compile the AOT module for the current sources into :data:`simulator.jit.AOT_DIR`; returns its path."""
    from numba.pycc import CC

    sigs = record_signatures()
    name = jit.aot_name()
    jit.AOT_DIR.mkdir(parents=True, exist_ok=True)
    cc = CC(name)
    cc.output_dir = str(jit.AOT_DIR)
    cc.verbose = False
    by_name = {k.export_name: k for k in jit._KERNELS}
    table: dict[str, list[list[str]]] = {}
    for export, signatures in sorted(sigs.items()):
        for sig in signatures:
            codes = jit._codes(sig)
            if codes is None:
                continue
            i = len(table.setdefault(export, []))
            cc.export(f"{export}__{i}", sig)(by_name[export].py_func)
            table[export].append(codes)
    n = sum(map(len, table.values()))
    cc.compile()
    (jit.AOT_DIR / (name + ".json")).write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    for old in jit.AOT_DIR.glob("_dpbench_kernels_*"):
        if old.name.split(".")[0] != name:
            old.unlink(missing_ok=True)
    path = jit.aot_path()
    if path is None:
        raise RuntimeError(f"numba.pycc wrote no module {name} into {jit.AOT_DIR}")
    if verbose:
        print(f"scoring.aot: {n} kernel signatures compiled ahead of time into {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return path


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m scoring.aot", description=__doc__.split("\n\n")[0])
    ap.add_argument("command", choices=("build", "status"), help="build: compile the AOT module; status: say which "
                    "module the current sources need and whether it is built")
    args = ap.parse_args(argv)
    if args.command == "status":
        path = jit.aot_path()
        print(f"{jit.aot_name()}: " + (f"built ({path})" if path else "not built (kernels compile with numba's JIT)"))
        return 0
    try:
        build()
    except Exception as exc:  # noqa: BLE001 - the harness works without it (JIT); say why and go on
        print(f"scoring.aot: no AOT module ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''});"
              " the kernels will compile with numba's JIT", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
