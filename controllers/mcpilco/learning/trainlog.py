"""The training commands' progress: a tqdm bar (trial, step, cost) and a time-stamped ``train.log``."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import IO, Any


def training_log(log_file: IO[str], desc: str) -> tuple[Any, Callable[[str], None], Callable[[int, int, float], None]]:
    """(bar, log, progress): ``log(msg)`` writes a stamped line to ``log_file`` and above the bar;
    ``progress(trial, step, J)`` advances the bar and logs every 50th step."""
    from tqdm import tqdm

    bar = tqdm(total=None, desc=desc, unit="step", dynamic_ncols=True)

    def log(msg: str) -> None:
        log_file.write(f"{time.strftime('%H:%M:%S')} {msg}\n")
        log_file.flush()
        bar.write(msg)

    def progress(trial: int, step: int, J: float) -> None:
        bar.update(1)
        bar.set_postfix(trial=trial, step=step, cost=f"{J:.2f}")
        if step % 50 == 0:
            log_file.write(f"{time.strftime('%H:%M:%S')} trial {trial} step {step} J {J:.3f}\n")
            log_file.flush()

    return bar, log, progress
