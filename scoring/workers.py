"""The worker pool's fork server: its multiprocessing context and its launch. Light on purpose (no numpy): the CLI
launches the fork server before its own imports, so the server loads the simulation modules while the harness
process starts (:func:`start_fork_server`); :mod:`scoring.runner` spawns the workers from it."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def context() -> Any:
    """Workers fork from a fork server (started once per harness process, single-threaded, with the harness's
    simulation modules preloaded): a fresh worker costs a fork, not a Python start-up, and nothing of a user's
    controller survives from one worker into the next."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["scoring.runner", "controllers.registry", "scoring.warm"])
    return ctx


@contextlib.contextmanager
def child_start(env: bool) -> Iterator[None]:
    """Around starting the fork server or a worker: with ``env`` (the fork server: its workers inherit its
    environment) single-threaded numeric libraries; SIGINT ignored while the child starts (from the main thread
    only), so Ctrl-C during its start-up prints nothing there either; a user's script not re-run there (the worker
    builds its controller from the spec and needs nothing of it: no ``__main__`` guard needed)."""
    saved_env = {v: os.environ.get(v) for v in THREAD_VARS} if env else {}
    os.environ.update({v: "1" for v in saved_env})
    old_sigint = None
    if threading.current_thread() is threading.main_thread():
        old_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
    main = sys.modules.get("__main__")
    main_file = getattr(main, "__file__", None) if getattr(main, "__spec__", None) is None else None
    try:
        if main_file is not None:
            del main.__file__
        yield
    finally:
        if main_file is not None:
            main.__file__ = main_file
        if old_sigint is not None:
            signal.signal(signal.SIGINT, old_sigint)
        for v, old in saved_env.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def start_fork_server() -> None:
    """Launch the workers' fork server now, without waiting for it: it loads the simulation modules while this
    process goes on (a worker's start waits for that). Nothing happens when it runs already."""
    from multiprocessing import forkserver

    context()
    with child_start(env=True):
        forkserver.ensure_running()


