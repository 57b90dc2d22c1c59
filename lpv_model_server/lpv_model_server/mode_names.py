"""Names of the aligned aeroelastic modes: the source's names carried through alignment, or a fallback.

A generated model set names the modes of every grid point from their shapes (``"bending 1"``,
``"torsion 1"``, ``"lag 3 of torsion 1"``, :mod:`lpv_model_server.physics.naming`), each point in
its own modal-form order.  After alignment, aligned mode ``j`` is named after the mode it is at
the first grid point (:func:`name_aligned_modes`).  Where the names of the other points are
known too, the mode's *character* is checked at every point: the name up to its first digit
(``"bending"``, ``"torsion"``, ``"lag"``).  A mode whose character changes along the grid (a
torsion mode that has become mostly bending past a frequency coalescence, a structural mode
that has become a lag) keeps its first-point name, and the change is listed in
:attr:`ModeNaming.changes` (and so in the JSON summary) as a warning: the name is then only the
name of the mode at the first point.  Numbers are not compared: a mode changing character
renumbers the modes of both kinds above it, which is no change of theirs.

A set without names (a user's) gets :func:`fallback_name`: ``"mode k (w rad/s)"``, ``k`` the
1-based aligned index and ``w`` the mode's natural frequency at the first grid point.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidValueError
from .modal import ModalModel
from .parameter_grid import ParameterGrid

__all__ = ["MAX_NAME_LENGTH", "ModeNaming", "block_frequency", "character", "check_mode_names", "fallback_name",
           "name_aligned_modes"]

#: Longest accepted mode name (characters).
MAX_NAME_LENGTH = 64
_FIRST_DIGIT = re.compile(r"\s*\d")


@dataclass(frozen=True)
class ModeNaming:
    """The names of the aligned modes of a set (see the module documentation).

    Attributes
    ----------
    names : tuple of str, length m
        Name of each aligned mode: its name at the first grid point, or :func:`fallback_name`.
    given : bool
        Whether the names came with the set (``False``: fallback names).
    checked : bool
        Whether the names of every grid point were known, so that :attr:`changes` was checked.
    changes : tuple of dict
        One entry per aligned mode whose character changes along the grid: ``{"mode": j,
        "name": names[j], "points": [flat point numbers where the character differs],
        "names": [the mode's name at each of those points], "message": one line saying so}``.
    """

    names: tuple[str, ...]
    given: bool
    checked: bool
    changes: tuple[dict[str, object], ...] = ()


def check_mode_names(names: Sequence[str], *, what: str) -> tuple[str, ...]:
    """The names as a tuple, checked: non-empty, distinct, at most :data:`MAX_NAME_LENGTH` characters.

    Raises
    ------
    InvalidValueError
        Naming ``what`` (e.g. ``"grid point 3"``) and the offending names.
    """
    out = tuple(str(n) for n in names)
    bad = [n for n in out if not n or len(n) > MAX_NAME_LENGTH]
    if bad or len(set(out)) != len(out):
        dup = sorted({n for n in out if out.count(n) > 1})
        raise InvalidValueError(f"{what}: mode names must be non-empty, distinct and at most {MAX_NAME_LENGTH} "
                                f"characters (empty or too long: {bad}, repeated: {dup})")
    return out


def character(name: str) -> str:
    """The character of a mode name: its text up to the first digit (``"torsion 1"`` -> ``"torsion"``)."""
    return _FIRST_DIGIT.split(name, maxsplit=1)[0].strip()


def block_frequency(block: NDArray[np.float64]) -> float:
    """Natural frequency ``|lambda|`` (rad/s) of a modal block: ``[[a, b], [-b, a]]`` (2x2) or ``[lambda]`` (1x1)."""
    return float(math.hypot(block[0, 0], block[0, 1])) if block.shape[0] == 2 else float(abs(block[0, 0]))


def fallback_name(index: int, frequency: float) -> str:
    """``"mode k (w rad/s)"``, the name of a mode of a set without names.

    Parameters
    ----------
    index : int
        0-based aligned index; ``k = index + 1`` is 1-based.
    frequency : float
        The mode's natural frequency at the first grid point, rad/s (three significant digits,
        no exponent).
    """
    w = float(frequency)
    digits = 0 if w >= 100 else 1 if w >= 10 else 2 if w >= 1 else 3
    return f"mode {index + 1} ({w:.{digits}f} rad/s)"


def name_aligned_modes(permutations: NDArray[np.intp], first: ModalModel, grid: ParameterGrid,
                       point_names: Sequence[Sequence[str]] = ()) -> ModeNaming:
    """Name the aligned modes after their first-point names and check their character over the grid.

    Parameters
    ----------
    permutations : ndarray of int, shape (p, m)
        :attr:`~lpv_model_server.alignment.AlignmentResult.permutations`: ``permutations[i, j]``
        is aligned mode ``j``'s index in point ``i``'s own modal-form order.
    first : ModalModel
        The (aligned) modal model of the first grid point, for the fallback frequencies.
    grid : ParameterGrid
        The grid of the points (for the messages).
    point_names : sequence of sequence of str, optional
        Names in each point's own modal-form order: ``p`` rows (every point: checked), one row (the
        first point only: not checked) or none (fallback names).

    Returns
    -------
    ModeNaming

    Raises
    ------
    InvalidValueError
        If a row has not ``m`` names, the names of a point are not distinct, or the number of rows
        is neither 0, 1 nor ``p``.
    """
    p, m = permutations.shape
    rows = [check_mode_names(r, what=grid.describe(i) if len(point_names) > 1 else "the first grid point")
            for i, r in enumerate(point_names)]
    if not rows:
        names = tuple(fallback_name(j, block_frequency(first.model.a[first.block(j), first.block(j)]))
                      for j in range(m))
        return ModeNaming(names, given=False, checked=False)
    if len(rows) not in (1, p):
        raise InvalidValueError(f"mode names are given for {len(rows)} grid points but the grid has {p}: give "
                                "them for the first point or for every point")
    for i, r in enumerate(rows):
        if len(r) != m:
            raise InvalidValueError(f"{grid.describe(i)}: {len(r)} mode names for {m} aeroelastic modes")
    names = tuple(rows[0][int(k)] for k in permutations[0])
    changes: list[dict[str, object]] = []
    if len(rows) == p:
        for j in range(m):
            there = [rows[i][int(permutations[i, j])] for i in range(p)]
            moved = [i for i in range(p) if character(there[i]) != character(names[j])]
            if moved:
                kinds = sorted({character(there[i]) for i in moved})
                changes.append({
                    "mode": j, "name": names[j], "points": moved, "names": [there[i] for i in moved],
                    "message": f"aligned mode {j} ({names[j]}) is mostly {' / '.join(kinds)} at {len(moved)} of {p} "
                               f"grid points, first at {grid.describe(moved[0])}: its name is that of the first "
                               "point"})
    return ModeNaming(names, given=True, checked=len(rows) == p, changes=tuple(changes))
