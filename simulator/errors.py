"""Domain exceptions. Every error a user can cause by bad input is one of these, with a one-line message."""


class HarnessError(Exception):
    """Base class: a user-facing error whose message fits on one line (CLIs print it and exit with status 2)."""


class ParameterError(HarnessError, ValueError):
    """A model-parameter file or value is missing, non-numeric or out of range."""


class StageError(HarnessError, ValueError):
    """An unknown stage or robot name, or a malformed stage file."""


class TrajectoryError(HarnessError, ValueError):
    """A trajectory CSV file that cannot be read or has the wrong layout."""


def one_line(text: object) -> str:
    """``text`` on one printable line: line breaks and other control characters (e.g. from a file name or a key
    in a user's file) are shown escaped, as in a Python string literal."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))
