"""Exception types of granlp.

Every error granlp raises on purpose derives from :class:`GranlpError`, so that the
command line can print it as one clear line.
"""

__all__ = [
    "GranlpError",
    "InvalidParameterError",
    "ParameterTypeError",
    "NetworkViolationError",
    "NetworkFileError",
    "BuilderStalledError",
    "SolverError",
]


class GranlpError(Exception):
    """Base class of the errors granlp raises deliberately."""


class InvalidParameterError(GranlpError, ValueError):
    """A parameter is outside the range the model allows (the message says which)."""


class ParameterTypeError(InvalidParameterError, TypeError):
    """A parameter has the wrong type (None or a string where a number is needed).

    Both an :class:`InvalidParameterError` and a :class:`TypeError`.
    """


class NetworkViolationError(GranlpError):
    """A force network violates equilibrium or the contact law.

    Parameters
    ----------
    message : str
        The checker's one-line verdict.
    report : granlp.check.CheckReport, optional
        The checker's full report (also the attribute ``report``).
    """

    def __init__(self, message, report=None):
        super().__init__(message)
        self.report = report


class NetworkFileError(GranlpError):
    """A network file is unreadable, truncated or does not follow docs/file-format.md."""


class BuilderStalledError(GranlpError):
    """The sequential builder exhausted its draw budget before finishing a network.

    Parameters
    ----------
    message : str
        What stalled, and what to try.
    effort : dict, optional
        The builder's cost record so far (also the attribute ``effort``).
    """

    def __init__(self, message, effort=None):
        super().__init__(message)
        self.effort = effort


class SolverError(GranlpError):
    """An LP backend failed (time limit, numerical trouble, missing package).

    Parameters
    ----------
    message : str
        What failed.
    raw_status : str, optional
        The backend's own status (also the attribute ``raw_status``).
    """

    def __init__(self, message, raw_status=None):
        super().__init__(message)
        self.raw_status = raw_status
