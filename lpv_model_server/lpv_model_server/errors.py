"""The project's one error hierarchy.

Every error says what was expected, what was found and where (grid point,
mode, file).  Library code raises these; command-line tools map them to a
one-line ``ERROR: ...`` message and an exit code.
"""

from __future__ import annotations

__all__ = [
    "AlignmentError",
    "ConvergenceError",
    "DimensionError",
    "EnvelopeError",
    "GridError",
    "InvalidValueError",
    "LpvError",
    "ModalFormError",
    "ModelFileError",
]


class LpvError(Exception):
    """Base class of every error raised by :mod:`lpv_model_server`."""


class DimensionError(LpvError, ValueError):
    """A matrix or array has the wrong shape."""


class InvalidValueError(LpvError, ValueError):
    """A value is NaN, infinite, out of its allowed range or of the wrong kind."""


class GridError(LpvError, ValueError):
    """A parameter grid is empty, not strictly increasing or inconsistent."""


class ModalFormError(LpvError, ValueError):
    """A model cannot be brought reliably into modal canonical form."""


class AlignmentError(LpvError, ValueError):
    """Modes cannot be matched between neighbouring grid points."""


class ConvergenceError(LpvError, RuntimeError):
    """An iterative algorithm did not converge within its iteration budget."""


class EnvelopeError(LpvError, ValueError):
    """A scheduling parameter lies outside the envelope of a grid."""


class ModelFileError(LpvError, OSError):
    """A model-set or grid file is missing, unreadable, corrupt or inconsistent.

    Parameters
    ----------
    path : str
        The file concerned.
    problem : str
        What is wrong with it.
    """

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem
