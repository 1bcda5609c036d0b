"""The project's compiled kernels, ahead of time where they have been built, numba's JIT otherwise (issue 13).

Every kernel of the project is decorated with :func:`njit` from here instead of numba's. The decorator records
the plain Python function and returns a :class:`Kernel`; nothing is compiled, and numba is not imported, until a
kernel is first called:

* **ahead of time** (``python -m scoring.aot build``, run by ``make``): numba's AOT compiler (``numba.pycc``)
  compiles the same Python source of the kernels on the benchmark's path into one extension module,
  ``simulator/_aot/_dpbench_kernels_<hash>.*.so``, with the signatures those kernels are called with
  (recorded by running every kind of benchmark run, :func:`scoring.aot.record_signatures`). The hash covers
  the kernels' source files, this file, the build recipe (scoring/aot.py), the numba and Python versions: a
  module built from other sources is never loaded. A process whose kernels all come from the module never
  imports numba (about 0.4 s), loads no cached machine code (about 0.5 s) and skips numba's teardown at exit
  (about 0.3 s);
* **JIT**, numba's ``njit(cache=True, ...)`` with the decorator's options, for every kernel when the module is
  missing or stale, when ``DPBENCH_JIT=1``, or when a kernel is called with a signature the module does not
  have. The first such call imports numba, makes the dispatchers of all kernels and puts them in place of the
  :class:`Kernel` objects in the kernel modules' globals, so kernels that call kernels compile as before.

Both give the same bits: the same source, compiled by the same numba and LLVM without fast-math (no
reassociation, no fused multiply-add), so only the instruction selection may differ, never a floating-point
result. The AOT module is compiled for a generic x86-64 CPU, so a build runs on any machine of the architecture;
``tests/test_jit.py`` compares the two on every kind of benchmark run of the controllers it is built for.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
AOT_DIR = Path(os.environ.get("DPBENCH_AOT_DIR") or ROOT / "simulator" / "_aot")
#: the modules whose kernels the AOT module holds (their source files enter its hash)
AOT_MODULES = ("simulator.kernels", "controllers.lqr", "controllers.switching", "controllers.rate_limit",
               "controllers.mcpilco.policy.kernels", "controllers.mcpilco.deployment.kernels")

_KERNELS: list[Kernel] = []
_LOCK = threading.RLock()
_STATE: dict[str, Any] = {"jit": False, "aot": None, "aot_loaded": False}


def _source(module: str) -> Path:
    return ROOT.joinpath(*module.split(".")).with_suffix(".py")


def _numba_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("numba")
    except metadata.PackageNotFoundError:
        return "none"


def aot_hash() -> str:
    """The hash in the AOT module's name: the kernels' sources, this file, the build recipe, numba's and Python's
    versions."""
    h = hashlib.sha256()
    for module in AOT_MODULES:
        h.update(module.encode())
        h.update(_source(module).read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update((ROOT / "scoring" / "aot.py").read_bytes())  # the build recipe (which runs give the signatures)
    h.update(f"{_numba_version()} {sys.version_info[:3]} {sys.platform}".encode())
    return h.hexdigest()[:16]


def aot_name() -> str:
    return f"_dpbench_kernels_{aot_hash()}"


def aot_path() -> Path | None:
    """The built AOT module for the current sources, or None."""
    name = aot_name()
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = AOT_DIR / (name + suffix)
        if p.is_file():
            return p
    return None


def _load_aot() -> Any:
    """The AOT module and its signatures, ``(module, {export: [arg codes per variant]})``, loaded once; None when
    missing, stale, or switched off by ``DPBENCH_JIT=1``."""
    if _STATE["aot_loaded"]:
        return _STATE["aot"]
    _STATE["aot_loaded"] = True
    if os.environ.get("DPBENCH_JIT", "") not in ("", "0"):
        return None
    try:
        path = aot_path()
        if path is None:
            return None
        name = path.name.split(".")[0]
        signatures = json.loads((AOT_DIR / (name + ".json")).read_text())
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (OSError, ImportError, ValueError):
        return None
    _STATE["aot"] = (module, signatures)
    return _STATE["aot"]


def aot_active() -> bool:
    """True if this process calls the kernels of a built AOT module (no JIT switch has happened)."""
    return _load_aot() is not None and not _STATE["jit"]


#: the argument types an AOT signature may have, by code: C-contiguous writeable aligned arrays ("f8:2" = float64,
#: 2 dimensions; "i8", "b1" likewise), int64 "i", float64 "f", bool "b" scalars
_DTYPES = {"f8": "float64", "i8": "int64", "b1": "bool"}
_FLAGS = 0x1 | 0x100 | 0x400  # numpy's NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED | NPY_ARRAY_WRITEABLE


def _checker(codes: list[str]) -> Callable[..., bool]:
    """A function of the arguments: True if they have exactly the types of ``codes`` (numba's pycc wrappers do not
    check: an array of another dtype or layout would be read as if it had the compiled one)."""
    import numpy as np

    names = [f"a{i}" for i in range(len(codes))]
    tests = []
    env: dict[str, Any] = {"nd": np.ndarray, "I": np.int64, "F": np.float64, "B": np.bool_}
    for name, code in zip(names, codes):
        if code == "i":
            tests.append(f"(type({name}) is int or type({name}) is I)")
        elif code == "f":
            tests.append(f"(type({name}) is float or type({name}) is F)")
        elif code == "b":
            tests.append(f"(type({name}) is bool or type({name}) is B)")
        else:
            dt, ndim = code.split(":")
            env["D_" + dt] = np.dtype(_DTYPES[dt])
            # a dtype of the same kind made by unpickling is equal to the canonical one, not the same object
            tests.append(f"(type({name}) is nd and ({name}.dtype is D_{dt} or {name}.dtype == D_{dt}) and "
                         f"{name}.ndim == {int(ndim)} and "
                         f"({name}.flags.num & {_FLAGS}) == {_FLAGS})")
    src = f"def fits(*args):\n    if len(args) != {len(codes)}:\n        return False\n"
    src += f"    {', '.join(names)}{',' if len(names) == 1 else ''} = args\n" if names else ""
    src += f"    return {' and '.join(tests) or 'True'}\n"
    exec(src, env)  # noqa: S102 - generated from the codes above, no outside text
    return env["fits"]


def _codes(signature: Any) -> list[str] | None:
    """The argument codes of a numba signature, or None if it has a type :func:`_checker` cannot check."""
    from numba.core import types

    out = []
    for t in signature.args:
        if isinstance(t, types.Array):
            code = {types.float64: "f8", types.int64: "i8", types.boolean: "b1"}.get(t.dtype)
            if code is None or t.layout != "C" or not t.mutable or not t.aligned:
                return None
            out.append(f"{code}:{t.ndim}")
        elif t == types.int64:
            out.append("i")
        elif t == types.float64:
            out.append("f")
        elif t == types.boolean:
            out.append("b")
        else:
            return None
    return out


class Kernel:
    """A kernel before its first call (see the module). Called from Python it runs the AOT module's function for
    its signature, or numba's dispatcher; ``dispatcher()`` is the numba dispatcher (made on first use)."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]):
        self.py_func = fn
        self.options = options
        self.__name__ = fn.__name__
        self.__qualname__ = fn.__qualname__
        self.__module__ = fn.__module__
        self.__doc__ = fn.__doc__
        self._dispatcher: Any = None
        self._call: Callable[..., Any] | None = None
        self._variants: list[tuple[Callable[..., Any], Callable[..., bool]]] = []

    @property
    def export_name(self) -> str:
        return f"{self.__module__.replace('.', '_')}__{self.__name__}"

    def dispatcher(self) -> Any:
        if self._dispatcher is None:
            jit_all()
        return self._dispatcher

    def _resolve(self) -> Callable[..., Any]:
        with _LOCK:
            if self._call is not None:
                return self._call
            aot = None if _STATE["jit"] else _load_aot()
            codes = aot[1].get(self.export_name, []) if aot is not None else []
            if not codes:
                self._call = self.dispatcher()
                return self._call
            variants = [(getattr(aot[0], f"{self.export_name}__{i}"), _checker(c)) for i, c in enumerate(codes)]
            self._variants = variants

            def call(*args: Any) -> Any:
                for fn, fits in variants:
                    if fits(*args):
                        return fn(*args)
                return self.dispatcher()(*args)  # a signature the module does not have

            self._call = call
            return call

    def __call__(self, *args: Any) -> Any:
        call = self._call or self._resolve()
        return call(*args)

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        return _kernel_by_name, (self.__module__, self.__name__)  # sent to other processes by name, as functions are

    def __repr__(self) -> str:
        return f"<kernel {self.__module__}.{self.__qualname__}>"


def _kernel_by_name(module: str, name: str) -> Any:
    import importlib

    return getattr(importlib.import_module(module), name)


def specialise(kernel: Any, *args: Any) -> Callable[..., Any]:
    """``kernel`` for a caller whose every call has arguments of the types of ``args`` (C-contiguous arrays of the
    same dtypes and dimensions, scalars of the same kinds; typically the same buffers every step): the AOT
    module's function for that signature, called without the per-call check, when the module has it; otherwise
    the kernel itself (checked calls, or numba's dispatcher, which checks in C). The AOT function cannot travel
    to another process or be deep-copied: an object keeping it drops it from its state."""
    if not isinstance(kernel, Kernel):
        return kernel  # numba's dispatcher (the JIT is on)
    if kernel._call is None:
        kernel._resolve()
    for fn, fits in kernel._variants:
        if fits(*args):
            return fn
    return kernel


def njit(*args: Any, **options: Any) -> Any:
    """``@njit(cache=True[, inline="always"])``: a :class:`Kernel` (numba's dispatcher once the JIT is on)."""

    def decorate(fn: Callable[..., Any]) -> Any:
        with _LOCK:
            k = Kernel(fn, options)
            _KERNELS.append(k)
            if _STATE["jit"]:
                import numba

                k._dispatcher = k._call = numba.njit(**options)(fn)
                return k._dispatcher
            return k

    if args and callable(args[0]) and len(args) == 1 and not options:
        return decorate(args[0])
    if args:
        raise TypeError("njit takes keyword options only")
    return decorate


def jit_all() -> None:
    """Switch this process to numba's JIT: every kernel's dispatcher, put in place of the :class:`Kernel` objects
    in the globals of the modules that define or import kernels; kernels defined later compile with numba."""
    with _LOCK:
        if _STATE["jit"]:
            return
        import numba

        for k in _KERNELS:
            if k._dispatcher is None:
                k._dispatcher = numba.njit(**k.options)(k.py_func)
        modules = {k.__module__ for k in _KERNELS}
        for name in modules:
            module = sys.modules.get(name)
            if module is None:
                continue
            for attr, value in list(vars(module).items()):
                if isinstance(value, Kernel):
                    setattr(module, attr, value.dispatcher())
        for k in _KERNELS:
            k._call = k._dispatcher
        _STATE["jit"] = True
