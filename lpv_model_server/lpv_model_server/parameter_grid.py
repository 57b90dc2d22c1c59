"""The rectilinear grid of scheduling parameters that every model set and LPV grid lives on.

Design note (N-D envelopes)
---------------------------
A flight envelope is a rectilinear grid of ``k >= 1`` named axes (``mach``; ``mach x altitude``;
``mach x altitude x mass`` ...), each with strictly increasing, finite values, ``p = p1 x ... x pk``
points.  The paper's Mach grid (Al-Jiboory et al. 2017, Table 1) is the case ``k = 1`` of the same
code, not a second copy of it:

* **Numbering.** Points are numbered in C order (the last axis varies fastest), so a stack of
  matrices ``A (p1, ..., pk, n, n)`` reshaped to ``(p, n, n)`` is indexed by the flat point number;
  on a 1-D grid the flat number is the grid index of today.  Every algorithm works on flat
  numbers; only this module converts between flat and multi-indices.
* **Graph.** Two points are neighbours when they differ by one step along one axis
  (:meth:`ParameterGrid.edges`); the elementary faces are the four points around one cell in two
  axes (:meth:`ParameterGrid.faces`).  Modal alignment follows a spanning tree of this graph and
  checks every face; on a 1-D grid the graph is a path, its only spanning tree is the walk of
  Algorithm 1, and there are no faces.
* **Sub-grids.** Grid reduction keeps a tensor sub-grid, a subset of each axis' indices with
  both ends kept (:meth:`ParameterGrid.subgrid`), so that multilinear interpolation between the
  retained points stays defined.
* **Interpolation.** :meth:`ParameterGrid.cell` brackets a point on every axis and gives the
  per-axis weights; the ``2^k`` corner weights are their products (:func:`corner_weights`).

The value types built on it (:class:`~lpv_model_server.model.ModelSet`,
:class:`~lpv_model_server.schedule.LpvGrid`) keep their 1-D constructors and accessors
(``parameter``, ``parameter_name``); on ``k > 1`` those accessors raise
:class:`~lpv_model_server.errors.GridError` naming the general one.  Files: a 1-D set or grid is
written exactly as before (same bytes, same checksums); ``k > 1`` uses the N-D layouts described
in :mod:`lpv_model_server.io.modelset_files` and :mod:`lpv_model_server.io.grid_file`.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import DimensionError, EnvelopeError, GridError, InvalidValueError

__all__ = ["ParameterGrid", "cell_weights", "corner_weights"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

class ParameterGrid:
    """A rectilinear grid of named scheduling-parameter axes.

    Parameters
    ----------
    axes : mapping of str to array_like
        Axis name -> its values, in axis order.  Names are distinct, non-empty text (MATLAB files
        need identifiers, checked where they are written); values are finite and strictly
        increasing (at least one per axis).

    Raises
    ------
    GridError
        If there is no axis, an axis is empty or not strictly increasing.
    InvalidValueError
        If a name is not an identifier or repeats, or a value is not a finite number.
    """

    __slots__ = ("_lists", "_strides", "names", "shape", "values")
    names: tuple[str, ...]
    values: tuple[FloatArray, ...]
    shape: tuple[int, ...]
    _strides: tuple[int, ...]
    _lists: tuple[list[float], ...]

    def __init__(self, axes: Mapping[str, ArrayLike]) -> None:
        if not isinstance(axes, Mapping):
            raise InvalidValueError(f"axes should be a mapping of axis name to values, got {type(axes).__name__}")
        if not axes:
            raise GridError("a parameter grid needs at least one axis")
        names: list[str] = []
        values: list[FloatArray] = []
        for name, vals in axes.items():
            if not isinstance(name, str) or not name.strip():
                raise InvalidValueError(f"axis name {name!r} should be non-empty text")
            label = name
            if label in names:
                raise InvalidValueError(f"axis name {label!r} repeats")
            names.append(label)
            values.append(_axis_values(label, vals))
        set_ = object.__setattr__
        set_(self, "names", tuple(names))
        set_(self, "values", tuple(values))
        shape = tuple(int(v.size) for v in values)
        set_(self, "shape", shape)
        strides = [1] * len(shape)
        for a in range(len(shape) - 2, -1, -1):
            strides[a] = strides[a + 1] * shape[a + 1]
        set_(self, "_strides", tuple(strides))
        set_(self, "_lists", tuple([float(x) for x in v] for v in values))  # for bisect on the hot path

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"ParameterGrid is immutable; cannot set {name!r}")

    def __reduce__(self) -> tuple[type[ParameterGrid], tuple[dict[str, FloatArray]]]:
        """Pickled as its axes (rebuilt by the constructor: the slots are immutable), e.g. for a Dask worker."""
        return ParameterGrid, (dict(zip(self.names, self.values, strict=True)),)

    def __repr__(self) -> str:
        axes = ", ".join(f"{n}: {v.size} from {v[0]:g} to {v[-1]:g}" for n, v in zip(self.names, self.values,
                                                                                        strict=True))
        return f"ParameterGrid({axes})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ParameterGrid):
            return NotImplemented
        return self.names == other.names and self.shape == other.shape and all(
            np.array_equal(a, b) for a, b in zip(self.values, other.values, strict=True))

    def __hash__(self) -> int:
        return hash((self.names, tuple(v.tobytes() for v in self.values)))

    # ----------------------------------------------------------------------------- sizes, points
    @property
    def ndim(self) -> int:
        """Number of axes ``k``."""
        return len(self.names)

    @property
    def size(self) -> int:
        """Number of points ``p = p1 x ... x pk``."""
        return math.prod(self.shape)

    def axis(self, name: str) -> int:
        """Position of the axis called ``name``.

        Raises
        ------
        InvalidValueError
            If the grid has no such axis.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise InvalidValueError(f"no axis {name!r}: the grid's axes are {list(self.names)}") from None

    def flat_index(self, multi: Sequence[int]) -> int:
        """Flat point number of the multi-index ``(i1, ..., ik)`` (C order)."""
        if len(multi) != self.ndim:
            raise DimensionError(f"multi-index {tuple(multi)} has {len(multi)} entries but the grid has "
                                 f"{self.ndim} axes")
        for a, (i, p) in enumerate(zip(multi, self.shape, strict=True)):
            if not 0 <= int(i) < p:
                raise InvalidValueError(f"index {int(i)} on axis {self.names[a]!r} is outside 0..{p - 1}")
        return int(sum(int(i) * s for i, s in zip(multi, self._strides, strict=True)))

    def multi_index(self, flat: int) -> tuple[int, ...]:
        """Multi-index ``(i1, ..., ik)`` of flat point number ``flat``."""
        if not 0 <= int(flat) < self.size:
            raise InvalidValueError(f"point {int(flat)} is outside 0..{self.size - 1}")
        return tuple(int(i) for i in np.unravel_index(int(flat), self.shape))

    def point(self, flat: int) -> tuple[float, ...]:
        """Parameter values of point ``flat``, one per axis."""
        return tuple(float(v[i]) for v, i in zip(self.values, self.multi_index(flat), strict=True))

    @property
    def points(self) -> FloatArray:
        """Parameter values of every point, shape ``(p, k)``, in flat order."""
        mesh = np.meshgrid(*self.values, indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)

    def describe(self, flat: int) -> str:
        """Point ``flat`` for messages: ``"grid point 7 (mach 0.7, altitude 9000)"``."""
        vals = ", ".join(f"{n} {v:g}" for n, v in zip(self.names, self.point(flat), strict=True))
        return f"grid point {int(flat)} ({vals})"

    def as_dict(self) -> dict[str, list[float]]:
        """``{axis: values}`` as plain lists (JSON)."""
        return {n: [float(x) for x in v] for n, v in zip(self.names, self.values, strict=True)}

    # ----------------------------------------------------------------------------- the grid graph
    def edges(self) -> IntArray:
        """Every pair of neighbours: rows ``(i, j, axis)`` with ``j = i + stride(axis)``, shape ``(E, 3)``.

        Ordered by axis, then by ``i``.  On a 1-D grid: ``(0, 1, 0), (1, 2, 0), ...``.
        """
        idx = np.arange(self.size, dtype=np.intp).reshape(self.shape)
        rows = []
        for a in range(self.ndim):
            lo = np.take(idx, np.arange(self.shape[a] - 1), axis=a).reshape(-1)
            hi = lo + self._strides[a]
            rows.append(np.stack([np.sort(lo), np.sort(hi), np.full(lo.size, a, dtype=np.intp)], axis=1))
        return np.concatenate(rows).astype(np.intp)  # a grid has at least one axis

    def faces(self) -> Iterator[tuple[tuple[int, int], tuple[int, int, int, int]]]:
        """Every elementary face: ``((axis_r, axis_s), (i00, i10, i11, i01))``.

        ``i00`` is the corner with the lower index on both axes, ``i10`` one step along ``axis_r``,
        ``i11`` one step along both and ``i01`` one step along ``axis_s``: a cycle of four neighbours.
        None on a 1-D grid.
        """
        idx = np.arange(self.size, dtype=np.intp).reshape(self.shape)
        st = self._strides
        for r, s in itertools.combinations(range(self.ndim), 2):
            sl = [slice(None)] * self.ndim
            sl[r] = slice(0, self.shape[r] - 1)
            sl[s] = slice(0, self.shape[s] - 1)
            for i00 in idx[tuple(sl)].reshape(-1):
                c = int(i00)
                yield (r, s), (c, c + st[r], c + st[r] + st[s], c + st[s])

    # ----------------------------------------------------------------------------- sub-grids
    def subgrid(self, indices: Sequence[Sequence[int]]) -> tuple[ParameterGrid, IntArray]:
        """The tensor sub-grid of the given indices per axis, and the flat numbers of its points.

        Parameters
        ----------
        indices : sequence of sequence of int
            One increasing index list per axis.

        Returns
        -------
        ParameterGrid
            The sub-grid (same axis names).
        ndarray of int, shape (q,)
            Flat numbers (in this grid) of the sub-grid's points, in the sub-grid's flat order.
        """
        if len(indices) != self.ndim:
            raise DimensionError(f"{len(indices)} index lists for a grid of {self.ndim} axes")
        picked = []
        for a, ix in enumerate(indices):
            arr = np.asarray([int(i) for i in ix], dtype=np.intp)
            if arr.size == 0 or np.any(np.diff(arr) <= 0) or arr[0] < 0 or arr[-1] >= self.shape[a]:
                raise GridError(f"indices {arr.tolist()} on axis {self.names[a]!r} must be increasing, "
                                f"within 0..{self.shape[a] - 1}, and at least one")
            picked.append(arr)
        sub = ParameterGrid({n: v[ix] for n, v, ix in zip(self.names, self.values, picked, strict=True)})
        flat = np.ravel_multi_index(np.meshgrid(*picked, indexing="ij"), self.shape).reshape(-1)
        return sub, flat.astype(np.intp)

    # ----------------------------------------------------------------------------- interpolation
    def coerce(self, point: float | Sequence[float] | Mapping[str, float] | Any) -> tuple[float, ...]:
        """A point given as a float (1-D), a sequence in axis order or a mapping ``{axis: value}``.

        Raises
        ------
        InvalidValueError
            If the point has the wrong axes or count, or a value is not a finite number.
        """
        if self.ndim == 1 and type(point) is float and math.isfinite(point):  # the node's hot path
            return (point,)
        if isinstance(point, Mapping):
            missing = [n for n in self.names if n not in point]
            extra = sorted(str(n) for n in point if n not in self.names)
            if missing or extra:
                raise InvalidValueError(f"point {dict(point)!r} should give exactly the axes {list(self.names)}"
                                        + (f"; missing {missing}" if missing else "")
                                        + (f"; unknown {extra}" if extra else ""))
            raw: Sequence[Any] = [point[n] for n in self.names]
        elif isinstance(point, (str, bytes)):
            raise InvalidValueError(f"parameter {point!r} is not a number")
        elif isinstance(point, Sequence) or (isinstance(point, np.ndarray) and point.ndim == 1):
            raw = list(point)
            if len(raw) != self.ndim:
                raise InvalidValueError(f"point {raw!r} has {len(raw)} values but the grid has {self.ndim} axes "
                                        f"{list(self.names)}")
        else:
            if self.ndim != 1:
                raise InvalidValueError(f"a single number {point!r} was given but the grid has {self.ndim} axes "
                                        f"{list(self.names)}: give a sequence or a mapping")
            raw = [point]
        out = []
        for name, v in zip(self.names, raw, strict=True):
            where = "" if self.ndim == 1 else f" (axis {name!r})"
            try:
                x = float(v)
            except (TypeError, ValueError):
                raise InvalidValueError(f"parameter {v!r} is not a number{where}") from None
            if not math.isfinite(x):
                raise InvalidValueError(f"parameter {x} is not finite{where}")
            out.append(x)
        return tuple(out)

    def cell(self, point: Sequence[float], *, clamp: bool) -> tuple[tuple[float, ...], tuple[str, ...],
                                                                    tuple[tuple[int, int], ...], tuple[float, ...]]:
        """Bracket a (coerced) point on every axis.

        Parameters
        ----------
        point : sequence of float
            One finite value per axis (see :meth:`coerce`).
        clamp : bool, keyword-only
            Clamp a value outside an axis' range to the nearest end; otherwise raise.

        Returns
        -------
        point : tuple of float
            The point after clamping.
        clamped : tuple of str
            The axes that were clamped.
        cells : tuple of (int, int)
            Per axis the bracketing indices ``(lower, upper)`` (equal on a one-value axis).
        weights : tuple of float
            Per axis ``t`` in ``(1 - t) X_lower + t X_upper``.

        Raises
        ------
        EnvelopeError
            If a value lies outside its axis' range and ``clamp`` is false.
        """
        pts, clamped, cells, weights = [], [], [], []
        for name, grid, req in zip(self.names, self._lists, point, strict=True):
            lo, hi = grid[0], grid[-1]
            if not lo <= req <= hi:
                if not clamp:
                    label = name if self.ndim == 1 else f"axis {name!r}: {name}"
                    raise EnvelopeError(f"{label} = {req} lies outside the envelope [{lo}, {hi}]")
                clamped.append(name)
            par = min(max(req, lo), hi)
            q = len(grid)
            if q == 1:
                i, j, t = 0, 0, 0.0
            else:
                i = min(max(bisect.bisect_right(grid, par) - 1, 0), q - 2)  # numpy's searchsorted(side="right")
                j = i + 1
                t = (par - grid[i]) / (grid[j] - grid[i])
            pts.append(par)
            cells.append((i, j))
            weights.append(float(t))
        return tuple(pts), tuple(clamped), tuple(cells), tuple(weights)

    def corners(self, cells: Sequence[tuple[int, int]]) -> tuple[int, ...]:
        """Flat numbers of the ``2^k`` corners of a cell (per axis ``(lower, upper)``), in the order of
        :func:`corner_weights` (C order of the cell: corner 0 all-lower, the last axis' bit lowest)."""
        flat = [0]
        for (lo, hi), st in zip(cells, self._strides, strict=True):
            flat = [f + i * st for f in flat for i in (lo, hi)]
        return tuple(flat)


def corner_weights(weights: NDArray[np.float64]) -> NDArray[np.float64]:
    """Multilinear corner weights from per-axis weights.

    Parameters
    ----------
    weights : ndarray, shape (..., k)
        Per-axis ``t`` of each point.

    Returns
    -------
    ndarray, shape (..., 2^k)
        Weight of corner ``c`` (bit ``k - 1 - a`` of ``c`` set: the upper index on axis ``a``, so
        corner 0 is all-lower and the corners are in C order of the cell), the product over axes
        of ``1 - t_a`` or ``t_a``.  For ``k = 1``: ``(1 - t, t)``.
    """
    w = np.asarray(weights, dtype=np.float64)
    out = np.ones((*w.shape[:-1], 1))
    for a in range(w.shape[-1]):
        t = w[..., a:a + 1]
        out = np.stack([out * (1.0 - t), out * t], axis=-1).reshape(*w.shape[:-1], 2 << a)
    return out


def cell_weights(weights: Sequence[float], widths: Sequence[float]) -> tuple[list[float], FloatArray]:
    """The corner weights of one point in its cell, and their derivatives along each axis.

    Parameters
    ----------
    weights : sequence of float, length k
        Per-axis ``t_a`` of the point in its cell.
    widths : sequence of float, length k
        Per-axis width of the cell (0 on a one-value axis).

    Returns
    -------
    corner : list of float, length 2^k
        The weight of each corner, as :func:`corner_weights` computes it (the same products in the
        same order).
    slopes : ndarray, shape (k, 2^k)
        Row ``a``: ``width_a`` times the derivative of each corner's weight with respect to the
        value on axis ``a``: ``+-prod_{b != a} (1 - t_b or t_b)`` (+ at the upper index of ``a``),
        zero where ``width_a`` is 0.  ``slopes @ X / width`` is the partial slope of the
        interpolant of the corner values ``X`` (2^k, ...); on one axis exactly
        ``(X_upper - X_lower) / width``.
    """
    corner = [1.0]
    for t in weights:
        corner = [w * f for w in corner for f in (1.0 - t, t)]
    k = len(weights)
    slopes = np.zeros((k, 1 << k))
    for a in range(k):
        if widths[a] > 0:
            row = [1.0]
            for b, t in enumerate(weights):
                row = [w * f for w in row for f in ((-1.0, 1.0) if b == a else (1.0 - t, t))]
            slopes[a] = row
    return corner, slopes


def _axis_values(name: str, vals: ArrayLike) -> FloatArray:
    try:
        arr = np.array(vals, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidValueError(f"values of axis {name!r} are not numeric: {exc}") from None
    if arr.size == 0:
        raise GridError(f"axis {name!r} has no values: at least one grid point is needed")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise InvalidValueError(f"axis {name!r}: value {arr[bad[0]]} at index {int(bad[0])} is not finite")
    steps = np.diff(arr)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise GridError(f"axis {name!r} must be strictly increasing: index {k + 1} ({arr[k + 1]!r}) does not "
                        f"exceed index {k} ({arr[k]!r})")
    arr.setflags(write=False)
    return arr
