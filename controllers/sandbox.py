"""The trust boundary: a user's controller file runs in a process of its own, which sees states and time and
answers torques over a narrow byte protocol; the plant, the disturbances, the score and every file written stay
in processes that run no user code (docs/trust.md).

:class:`SandboxedController` is what :func:`controllers.registry.load_controller_spec` returns for a
``path/file.py:NAME`` spec. To the simulator it is a batch controller: one message per control step of a whole
batch (a chunk of runs) goes to the controller process (:mod:`controllers.sandbox_child`), which calls the user's
batch methods once, or one copy of a plain controller per run, and answers the torques and the faults of that step.

The protocol, in both directions: a fixed header (:data:`HEADER`: a 4-byte tag, two int64, one float64), then
float64 / uint8 arrays of sizes the header fixes, then at most :data:`MAX_TEXT` bytes of UTF-8 text. Nothing from
the controller's process is unpickled or evaluated: its answers are checked (tag, row count, sizes, flags, text)
before use, and a malformed answer fails the batch's runs. The torques are then checked by the simulator's driver
(finite; clipped to the torque limits).

Time limits (:class:`Limits`): loading (import and construction), each reset of a batch, each control step; past
one the controller's process group is killed, the runs of the batch fail with "timed out", and the next batch gets
a fresh process.
"""

from __future__ import annotations

import dataclasses
import json
import os
import select
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from simulator.controller import BatchController
from simulator.errors import ControllerLost, ControllerSpecError, ControllerTimeout, one_line

HEADER = struct.Struct("<4sqqd")  # tag, n (rows), extra (a length or a flag), t
MAX_TEXT = 1 << 20  # the most text bytes in one message (fault reasons, the ready message)
MAX_ROWS = 1 << 22  # the most rows in one batch


@dataclasses.dataclass(frozen=True)
class Limits:
    """Deadlines [s] of a user's controller process: ``load`` (Python start, import, construction), ``reset``
    (one batch's reset, its per-run copies included), ``step`` (one control step of one batch: all its runs)."""

    load: float = 120.0
    reset: float = 60.0
    step: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 86400:
                raise ControllerSpecError(f"--{f.name}-timeout: expected seconds in (0, 86400], got {v!r}"[:120])

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


# ------------------------------------------------------------------------------------------------ framing
def write_all(fd: int, data: bytes, deadline: float | None) -> None:
    view = memoryview(data)
    while view:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([], [fd], [], left)[1]:
                raise ControllerLost("timed out", timed_out=True)
        try:
            k = os.write(fd, view)
        except BlockingIOError:
            continue
        except OSError as err:
            raise ControllerLost(f"its pipe closed ({err.strerror})") from None
        view = view[k:]


def read_exact(fd: int, size: int, deadline: float | None) -> bytes:
    parts: list[bytes] = []
    while size > 0:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise ControllerLost("timed out", timed_out=True)
        try:
            chunk = os.read(fd, min(size, 1 << 20))
        except BlockingIOError:
            continue
        except OSError as err:
            raise ControllerLost(f"its pipe closed ({err.strerror})") from None
        if not chunk:
            raise ControllerLost("ended")
        parts.append(chunk)
        size -= len(chunk)
    return b"".join(parts)


def pack(tag: bytes, n: int = 0, extra: int = 0, t: float = 0.0, *bodies: bytes) -> bytes:
    return HEADER.pack(tag, n, extra, t) + b"".join(bodies)


# ------------------------------------------------------------------------------------------------ the proxy
def _project_root() -> Path:
    return Path(__file__).resolve().parent.parent


class SandboxedController(BatchController):
    """A user's ``file.py:NAME`` controller behind the trust boundary (module docstring). Built, it has loaded the
    controller in its process (or raised :class:`ControllerSpecError`, one line). ``data_files``: what the file
    declares (``DATA_FILES``). Row faults of the last step: :meth:`pop_row_faults` (the simulator's driver reads
    them); they arrive stamped with their time."""

    pause_kind = "masked"
    supports_active = True
    per_run = False

    def __init__(self, spec: str, robot: str, params: dict[str, Any], stage: str, limits: Limits | None = None):
        self.spec, self.limits = spec, limits or Limits()
        self._setup = json.dumps({"spec": spec, "robot": robot, "params": params, "stage": stage}).encode()
        self._proc: subprocess.Popen[bytes] | None = None
        self._faults: dict[int, str] = {}
        self._n = 0
        self._failed = np.zeros(0, dtype=bool)
        self._pending: int | None = None
        self._dead: str | None = None  # why this batch's process is gone (its remaining runs have failed)
        self.info = self._start()
        self.data_files = [Path(p) for p in self.info["data_files"]]

    # -------------------------------------------------------------------------------------------- process
    def _start(self) -> dict[str, Any]:
        cmd_r, cmd_w = os.pipe()
        rep_r, rep_w = os.pipe()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(_project_root())] + [p for p in [env.get("PYTHONPATH")] if p])
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "controllers.sandbox_child", str(cmd_r), str(rep_w)],
                pass_fds=(cmd_r, rep_w), stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        finally:
            os.close(cmd_r)
            os.close(rep_w)
        self._cmd, self._rep = cmd_w, rep_r
        os.set_blocking(cmd_w, False)
        deadline = time.monotonic() + self.limits.load
        try:
            write_all(cmd_w, pack(b"INIT", 0, len(self._setup)) + self._setup, deadline)
            tag, _, extra, _ = self._header(deadline)
            if tag not in (b"REDY", b"FAIL") or not 0 <= extra <= MAX_TEXT:
                raise ControllerLost("broke the protocol while loading")
            text = read_exact(rep_r, extra, deadline).decode("utf-8", "replace")
        except ControllerLost as err:
            how = self._kill(ended=not err.timed_out)
            if err.timed_out:
                raise ControllerTimeout(f"controller '{self.spec}' timed out while loading (no answer within "
                                        f"{self.limits.load:g} s; --load-timeout)") from None
            raise ControllerSpecError(f"controller '{self.spec}' ended its process while being loaded "
                                      f"({how.strip(' ()') or err})") from None
        if tag == b"FAIL":
            self._kill()
            raise ControllerSpecError(one_line(text)[:2000])
        try:
            info = json.loads(text)
            files, batch = info["data_files"], info["batch"]
            if not isinstance(files, list) or not all(isinstance(f, str) for f in files) or type(batch) is not bool:
                raise ValueError
        except (ValueError, KeyError, TypeError):
            self._kill()
            raise ControllerSpecError(f"controller '{self.spec}': its process broke the protocol while loading") from None
        self.per_run = not batch  # only how its runs are chunked (simulator.controller.per_run): nothing it can forge
        return {"data_files": files}

    def _kill(self, ended: bool = False) -> str:
        """Kill the controller's process group; `` (exit N)`` / `` (signal N)`` of how it had ended, if it had
        (``ended``: its pipe closed, so it is ending: wait a moment for its status)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return ""
        try:
            code = proc.wait(timeout=2.0) if ended else proc.poll()
        except subprocess.TimeoutExpired:
            code = None
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # its children too (a thread that forked, a subprocess)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        for fd in (self._cmd, self._rep):
            try:
                os.close(fd)
            except OSError:
                pass
        if code is None:
            return ""
        return f" (signal {-code})" if code < 0 else f" (exit {code})"

    def close(self) -> None:
        if self._proc is not None:
            try:
                write_all(self._cmd, pack(b"STOP"), time.monotonic() + 1.0)
                self._proc.wait(timeout=2.0)
            except (ControllerLost, subprocess.TimeoutExpired):
                pass
            self._kill()

    def __del__(self) -> None:
        try:
            self._kill()
        except Exception:  # noqa: BLE001,S110 - at interpreter exit anything may be gone
            pass

    def __deepcopy__(self, memo: dict[int, Any]) -> SandboxedController:
        raise TypeError("a sandboxed controller is one process: it steps its runs as one batch")

    # -------------------------------------------------------------------------------------------- messages
    def _header(self, deadline: float) -> tuple[bytes, int, int, float]:
        return HEADER.unpack(read_exact(self._rep, HEADER.size, deadline))

    def _answer(self, n: int, deadline: float) -> tuple[np.ndarray, dict[int, str]]:
        """Read one OKAY answer of ``n`` rows: torques (n, 2) and {row: reason} of the rows that failed now."""
        tag, rows, extra, _ = self._header(deadline)
        if tag != b"OKAY" or rows != n or not 0 <= extra <= MAX_TEXT:
            raise ControllerLost("broke the protocol (a malformed answer)")
        body = read_exact(self._rep, n * 16 + n + extra, deadline)
        u = np.frombuffer(body, dtype="<f8", count=2 * n).reshape(n, 2).astype(float)
        flags = np.frombuffer(body, dtype=np.uint8, count=n, offset=16 * n)
        text = body[17 * n:].decode("utf-8", "replace")
        failed = np.flatnonzero(flags)
        reasons = text.split("\n") if extra else []
        if (flags > 1).any() or len(reasons) != len(failed):
            raise ControllerLost("broke the protocol (fault flags that do not match their reasons)")
        return u, {int(i): one_line(r)[:500] for i, r in zip(failed, reasons)}

    def _fail_rest(self, t: float, reason: str) -> None:
        self._dead = reason
        for i in np.flatnonzero(~self._failed):
            self._faults[int(i)] = f"t={t:.3f} s: {reason}"
        self._failed[:] = True

    def _broken(self, err: ControllerLost, t: float, what: str) -> None:
        how = self._kill(ended=not err.timed_out)
        if err.timed_out:
            limit = self.limits.step if what == "step" else self.limits.reset
            reason = f"timed out: the controller gave no answer within {limit:g} s (--{what}-timeout)"
        else:
            reason = f"the controller's process {err}{how}"
        self._fail_rest(t, reason)

    def _record(self, faults: dict[int, str]) -> None:
        for i, reason in faults.items():
            if not self._failed[i]:
                self._failed[i] = True
                self._faults[i] = reason

    # -------------------------------------------------------------------------------------------- protocol
    def reset_batch(self, n: int) -> None:
        if not 0 < n <= MAX_ROWS:
            raise ValueError(f"a batch of {n} runs")
        self._n, self._pending, self._dead = n, n, None
        self._failed = np.zeros(n, dtype=bool)
        self._faults = {}

    def _do_reset(self, t: float, pausable: bool) -> None:
        n, self._pending = self._pending or 0, None
        if self._proc is None:  # killed in an earlier batch: a fresh process for this one
            try:
                self._start()
            except (ControllerSpecError, ControllerTimeout) as err:
                self._fail_rest(t, str(err))
                return
        try:
            write_all(self._cmd, pack(b"RSET", n, int(pausable)), time.monotonic() + self.limits.reset)
            _, faults = self._answer(n, time.monotonic() + self.limits.reset)
        except ControllerLost as err:
            self._broken(err, t, "reset")
            return
        self._record(faults)

    def get_control_batch(self, t: float, X: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype="<f8")
        n = len(X)
        if n != self._n or X.shape != (n, 4):
            raise ValueError(f"a batch of shape {X.shape} for {self._n} runs")
        if self._pending is not None:
            self._do_reset(float(t), active is not None)
        if self._dead is not None:
            return np.zeros((n, 2))
        mask = b"" if active is None else np.ascontiguousarray(active, dtype=np.uint8).tobytes()
        deadline = time.monotonic() + self.limits.step
        try:
            write_all(self._cmd, pack(b"STEP", n, int(active is not None), float(t), X.tobytes(), mask), deadline)
            u, faults = self._answer(n, deadline)
        except ControllerLost as err:
            self._broken(err, float(t), "step")
            return np.zeros((n, 2))
        self._record(faults)
        u[self._failed] = 0.0
        return u

    def pop_row_faults(self) -> dict[int, str]:
        """{row: "t=... s: reason"} of the rows that failed since the last call."""
        out, self._faults = self._faults, {}
        return out
