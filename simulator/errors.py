"""The harness's exceptions, all in one hierarchy under :class:`HarnessError`, and the two helpers that keep their
messages on one line.

A :class:`HarnessError` is a user-facing error: its message fits on one line, and the CLIs print it and exit with
status 2. Each subclass also derives from the built-in exception a caller would expect (``ValueError`` for a bad
value, ``TypeError`` for an object of the wrong kind, ``RuntimeError`` for a missing resource), so code that
catches those keeps working.

Every layer imports this module (it imports nothing of the project); the old import paths (``simulator.common``,
``controllers.registry.ControllerSpecError``, ``controllers.lqr.LQRConfigError``,
``controllers.riccati.TrajectoryUnavailableError``, ``scoring.performance.ScoringError``,
``simulator.controller.NotAController``) re-export these classes.
"""

from __future__ import annotations

import reprlib
from pathlib import Path


class HarnessError(Exception):
    """Base class: a user-facing error whose message fits on one line (CLIs print it and exit with status 2)."""


class ParameterError(HarnessError, ValueError):
    """A model-parameter file or value is missing, non-numeric or out of range."""


class StageError(HarnessError, ValueError):
    """An unknown stage or robot name, or a malformed stage file."""


class TrajectoryError(HarnessError, ValueError):
    """A trajectory CSV file that cannot be read or has the wrong layout."""


class YAMLInputError(HarnessError, ValueError):
    """A YAML text that is not valid YAML or that :mod:`simulator.yaml_loader` refuses (a repeated key, an
    alias). The message is the problem and where it is (line, column), without the file's name: the caller adds
    that, with its own error class."""


class ConfigError(HarnessError, ValueError):
    """A value of a typed YAML document (or a typed option) that fails its check (:mod:`simulator.validate`)."""


class NotAController(HarnessError, TypeError):
    """An object that follows neither controller protocol (or both, ambiguously)."""


class ControllerSpecError(HarnessError, ValueError):
    """Unknown controller name, an unusable ``file.py:NAME`` spec, or a bad controller option."""


class ControllerTimeout(ControllerSpecError):
    """A user's controller that gave no answer within its time limit (loading, reset or a control step)."""


class ControllerFaultWarning(UserWarning):
    """A controller that faulted in some runs (the nominal run, robustness runs): the reason, with the file and line
    of a user's code. Issued by :func:`scoring.evaluate` whatever its ``progress``; the CLI prints it on stderr."""


class ControllerLost(HarnessError, RuntimeError):
    """A sandboxed controller's process that is gone, too slow or broke the protocol (:mod:`controllers.sandbox`
    turns it into failed runs or a :class:`ControllerSpecError`; the message is the reason)."""

    def __init__(self, reason: str, timed_out: bool = False):
        super().__init__(reason)
        self.timed_out = timed_out


class LQRConfigError(HarnessError, ValueError):
    """A Q or R weight that is not a valid positive (semi-)definite matrix of the right size."""


class TrajectoryUnavailableError(HarnessError, RuntimeError):
    """The project's own swing-up trajectory (controllers.ilqr) is not available."""


class ScoringError(HarnessError, ValueError):
    """A trajectory or score configuration that cannot be scored (shapes, unknown version, missing weight)."""


def one_line(text: object) -> str:
    """``text`` on one printable line: line breaks and other control characters (e.g. from a file name or a key
    in a user's file) are shown escaped, as in a Python string literal."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother = 3, 40, 40
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 6


def shown(value: object, limit: int = 60) -> str:
    """``repr(value)`` for an error message, at most ``limit`` characters. The value is cut *before* it is
    formatted (a few items of each container, a few levels deep, the start of a long string or number), so a huge
    value costs no more than a small one."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        text = f"an integer of {value.bit_length()} bits"  # repr() of a huge int is slow, or refused
    else:
        text = one_line(_SHORT.repr(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


class RobotError(HarnessError, ValueError):
    """A robot that cannot be built (stage, robot, budget, control period) or a trial that cannot run or failed."""


class RobotBudgetError(RobotError):
    """A run that does not fit in the robot time left."""


class TruePlantAccess(HarnessError, RuntimeError):
    """The true plant of a stage was built outside a :class:`Robot` while :func:`sealed_plant` was active."""


class PolicyFileError(HarnessError, ValueError):
    """A policy file that is missing or has the wrong keys, shapes or values."""


class DeploymentOptionsError(HarnessError, ValueError):
    """An option of an MC-PILCO deployment that is unknown or has the wrong type or range (one line)."""


class InitPolicyError(HarnessError, ValueError):
    """An initial policy (``--init``) that cannot be used; the message is one line."""


class SettingsError(HarnessError, ValueError):
    """A recipe's settings that do not fit their declared types or ranges (one line)."""


class HeadConfigError(HarnessError, ValueError):
    """A balance-head file (``--balance-head``) that cannot be used; the message is one line."""


class RandomiseConfigError(HarnessError, ValueError):
    """A bad ``robust.yml`` (unknown key, wrong range)."""


class PipelineError(HarnessError, ValueError):
    """A plan or option the pipeline cannot use; the message is one line."""


class StepFailed(HarnessError, RuntimeError):
    """A step of the pipeline exited with an error (``failed``: [(step, exit status)])."""

    def __init__(self, failed: list[tuple[str, int]], out: Path, message: str | None = None):
        self.failed = failed
        name, rc = failed[0]
        super().__init__(message or f"step {name!r} failed (exit {rc}); its log: {out / name / 'console.log'}")


class RecordError(HarnessError, ValueError):
    """A mapping that does not fit its record's declared types (one line)."""
