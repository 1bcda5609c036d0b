"""The process a user's controller file runs in (``python -m controllers.sandbox_child CMD_FD REPLY_FD``; see
:mod:`controllers.sandbox` for the protocol). It loads the controller (the file's folder first on ``sys.path``,
as for a script), then answers resets and control steps until told to stop, its pipe closes or its parent is
gone. Every fault of the user's code (any exception, ``KeyboardInterrupt`` and ``SystemExit`` included) fails the
run it came from (a batch call: the batch's runs), reported with the file and line of the user's code.

The modes of a batch (chosen at each reset): a batch controller is called once per step for all runs; a plain one
(or, for stage v3's pausable resets, a batch controller that declares no ``pause_kind``) has one copy per run,
each called on its own run (:data:`simulator.controller.PAUSE_KINDS`).
"""

from __future__ import annotations

import copy
import json
import operator
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from controllers.sandbox import HEADER, MAX_TEXT, pack, read_exact, write_all
from simulator.controller import fault_text, has_batch, pause_kind, snapshot_rows

TORQUE_KINDS = "fiu"  # float, signed and unsigned int; not bool, complex, strings or objects
_ARRAY, _FLOAT, _DTYPE = {np.ndarray}, {np.dtype(np.float64)}, operator.attrgetter("dtype")  # the common answer


def where(err: BaseException, folder: Path) -> str:
    """`` (at file.py:LINE)``: the deepest frame of the traceback in the user's folder, else the deepest outside
    the harness and Python's own files; empty if none."""
    frames = traceback.extract_tb(err.__traceback__) if err.__traceback__ is not None else []
    harness = Path(__file__).resolve().parent.parent
    prefixes = tuple({sys.prefix, sys.base_prefix, sys.exec_prefix})
    own = [fr for fr in frames if folder in Path(fr.filename).parents]
    other = [fr for fr in frames if harness not in Path(fr.filename).parents and not fr.filename.startswith(prefixes)]
    pick = (own or other or [None])[-1]
    return f" (at {pick.filename}:{pick.lineno})" if pick is not None else ""


class Server:
    """The user's controller and the runs of the current batch."""

    def __init__(self, controller: Any, folder: Path):
        self.controller, self.folder = controller, folder
        self.batch = has_batch(controller)
        self.n = 0

    def reason(self, err: BaseException, t: float, what: str = "") -> str:
        return f"t={t:.3f} s: {what}{fault_text(err)}{where(err, self.folder)}"

    def reset(self, n: int, pausable: bool) -> dict[int, str]:
        self.n = n
        self.failed = np.zeros(n, dtype=bool)
        self.whole = self.batch and (not pausable or pause_kind(self.controller) is not None)
        faults: dict[int, str] = {}
        if self.whole:
            try:
                self.controller.reset_batch(n)
            except BaseException as err:  # noqa: BLE001 - the user's fault fails the runs, not the process
                faults = dict.fromkeys(range(n), self.reason(err, 0.0, "reset_batch raised "))
        else:
            try:
                self.copies = [self.controller] if n == 1 else [copy.deepcopy(self.controller) for _ in range(n)]
            except BaseException as err:  # noqa: BLE001
                self.copies = []
                faults = dict.fromkeys(range(n), self.reason(err, 0.0, "copying the controller raised "))
            for i, inst in enumerate(self.copies):
                try:
                    if self.batch:
                        inst.reset_batch(1)
                    elif callable(getattr(inst, "reset", None)):
                        inst.reset()
                except BaseException as err:  # noqa: BLE001
                    faults[i] = self.reason(err, 0.0, "reset raised ")
            self.calls = [(c.get_control_batch if self.batch else c.get_control) for c in self.copies]
        for i in faults:
            self.failed[i] = True
        return faults

    def step(self, t: float, X: np.ndarray, active: np.ndarray | None) -> tuple[np.ndarray, dict[int, str]]:
        n = self.n
        out = np.zeros((n, 2))
        faults: dict[int, str] = {}
        if self.whole:
            if self.failed.all():
                return out, faults
            try:
                if active is None:
                    u = self.controller.get_control_batch(t, X)
                else:
                    paused = ~active
                    restore = snapshot_rows(self.controller) if paused.any() else None
                    if getattr(self.controller, "supports_active", False):
                        u = self.controller.get_control_batch(t, X, active=active)
                    else:
                        u = self.controller.get_control_batch(t, X)
                    if restore is not None:
                        restore(paused)
                u = checked(u, (n, 2), "get_control_batch")
                out[:] = u
            except BaseException as err:  # noqa: BLE001
                reason = self.reason(err, t)
                faults = {int(i): reason for i in np.flatnonzero(~self.failed)}
        elif self.batch:
            rows = ~self.failed if active is None else (~self.failed & active)
            calls = self.calls
            for i in np.flatnonzero(rows):
                try:
                    out[i] = checked(calls[i](t, X[i : i + 1]), (1, 2), "get_control_batch")[0]
                except BaseException as err:  # noqa: BLE001
                    faults[int(i)] = self.reason(err, t)
        else:
            self._plain_step(t, X, active, out, faults)
        for i in faults:
            self.failed[i] = True
            out[i] = 0.0
        return out, faults

    def _plain_step(self, t: float, X: np.ndarray, active: np.ndarray | None, out: np.ndarray,
                    faults: dict[int, str]) -> None:
        """One call per live row of a plain controller's copies; the answers checked together when they are all
        float arrays (the common case), else one by one (:func:`checked`)."""
        rows = (~self.failed if active is None else (~self.failed & active)).nonzero()[0].tolist()
        calls, xs, got, answers = self.calls, list(X), [], []
        for i in rows:
            try:
                answers.append(calls[i](t, xs[i]))
                got.append(i)
            except BaseException as err:  # noqa: BLE001 - the user's fault fails its run
                faults[i] = self.reason(err, t)
        if not got:
            return
        if set(map(type, answers)) == _ARRAY and set(map(_DTYPE, answers)) == _FLOAT:
            try:
                arr = np.array(answers)
            except ValueError:  # shapes that differ: told row by row below
                arr = None
            if arr is not None and arr.shape == (len(got), 2):
                out[got] = arr
                return
        for i, u in zip(got, answers):
            try:
                out[i] = checked(u, (2,), "get_control")
            except BaseException as err:  # noqa: BLE001
                faults[i] = self.reason(err, t)


def checked(u: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """The torques as a float array of ``shape``; raises for another shape or a bool, complex or string type."""
    arr = u if type(u) is np.ndarray else np.asarray(u)
    if arr.shape != shape:
        raise ValueError(f"{what} returned shape {arr.shape}, expected {shape}")
    if arr.dtype.kind not in TORQUE_KINDS:
        raise TypeError(f"{what} returned torques of type {arr.dtype} (expected real numbers)")
    return arr


def _watch_parent(parent: int) -> None:
    """End this process group when the process that started it is gone (also while the user's code hangs)."""
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os.killpg(0, signal.SIGKILL)


def _answer(fd: int, u: np.ndarray, faults: dict[int, str]) -> None:
    n = len(u)
    flags = np.zeros(n, dtype=np.uint8)
    for i in faults:
        flags[i] = 1
    text = "\n".join(faults[i].replace("\n", " ")[:500] for i in sorted(faults)).encode("utf-8", "replace")
    write_all(fd, pack(b"OKAY", n, len(text), 0.0, np.ascontiguousarray(u, dtype="<f8").tobytes(),
                       flags.tobytes(), text), None)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the harness's: it ends this process
    cmd, rep = int(argv[0]), int(argv[1])
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    tag, _, size, _ = HEADER.unpack(read_exact(cmd, HEADER.size, None))
    if tag != b"INIT" or not 0 <= size <= MAX_TEXT:
        return 2
    setup = json.loads(read_exact(cmd, size, None))
    spec = setup["spec"]
    path = Path(spec.rsplit(":", 1)[0]).resolve()
    sys.path.insert(0, str(path.parent))  # the file's folder is importable, as for a script

    from controllers.registry import load_file_controller, user_data_files
    from simulator.errors import HarnessError, one_line
    from simulator.parameters import ModelParameters

    try:
        params = ModelParameters.from_dict(setup["params"])
        controller = load_file_controller(spec, setup["robot"], params=params, stage=setup["stage"])
        info = {"data_files": [str(p) for p in user_data_files(spec)], "batch": has_batch(controller)}
    except BaseException as err:  # noqa: BLE001 - a user's file: one line back to the harness
        text = str(err) if isinstance(err, HarnessError) else f"controller '{spec}': {fault_text(err)}"
        text = one_line(text + where(err, path.parent))[:2000].encode()
        write_all(rep, pack(b"FAIL", 0, len(text)) + text, None)
        return 0
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    ready = json.dumps(info).encode()
    write_all(rep, pack(b"REDY", 0, len(ready)) + ready, None)
    server = Server(controller, path.parent)
    while True:
        try:
            tag, n, extra, t = HEADER.unpack(read_exact(cmd, HEADER.size, None))
        except Exception:  # noqa: BLE001 - the harness is gone: so is this process
            return 0
        if tag == b"STOP":
            return 0
        if tag == b"RSET":
            _answer(rep, np.zeros((n, 2)), server.reset(n, bool(extra)))
        elif tag == b"STEP":
            X = np.frombuffer(read_exact(cmd, 32 * n, None), dtype="<f8").reshape(n, 4).copy()
            active = np.frombuffer(read_exact(cmd, n, None), dtype=np.uint8).astype(bool) if extra else None
            _answer(rep, *server.step(t, X, active))
        else:
            return 2


if __name__ == "__main__":
    try:
        code = main(sys.argv[1:])
        sys.stdout.flush()
    except BaseException:  # noqa: BLE001 - the harness went away (a broken pipe): nothing to tell anyone
        code = 1
    os._exit(code)  # no interpreter teardown of whatever the user's code left running
