"""Domain exceptions. Every error a user can cause by bad input is one of these, with a one-line message."""


class HarnessError(Exception):
    """Base class: a user-facing error whose message fits on one line (CLIs print it and exit with status 2)."""


class ParameterError(HarnessError, ValueError):
    """A model-parameter file or value is missing, non-numeric or out of range."""


class StageError(HarnessError, ValueError):
    """An unknown stage or robot name, or a malformed stage file."""


class TrajectoryError(HarnessError, ValueError):
    """A trajectory CSV file that cannot be read or has the wrong layout."""
