"""The reduced, aligned grid and its online schedule (multilinear interpolation).

On one axis, between two bracketing retained points ``M_i <= M <= M_{i+1}`` every matrix is
interpolated elementwise, ``X(M) = (1 - t) X_i + t X_{i+1}`` with
``t = (M - M_i) / (M_{i+1} - M_i)``, and its slope is
``dX/dM = (X_{i+1} - X_i) / (M_{i+1} - M_i)``.  On ``k`` axes the point is bracketed on every
axis and ``X`` is the multilinear interpolant of the ``2^k`` corners of its cell (the weight of a
corner is the product over axes of ``1 - t_a`` or ``t_a``, as
``scipy.interpolate.RegularGridInterpolator(method="linear")`` computes it); the partial slope
along axis ``a`` is the multilinear interpolant, over the other axes, of the differences along
``a`` divided by the cell's width on ``a``.  This is meaningful only because the grid is in
aligned modal form (Section 2 of Al-Jiboory et al. 2017); it is exact at the nodes.  The 1-D
case is the same formula; :meth:`LpvGrid.evaluate` computes it with slopes precomputed per
interval (the node's hot path), tested against the general code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import DimensionError, InvalidValueError
from .mode_names import block_frequency, check_mode_names, fallback_name
from .model import ModelSet, StateSpaceModel
from .parameter_grid import ParameterGrid, cell_weights

__all__ = ["LpvGrid", "ModeDescriptor", "OutOfEnvelope", "ScheduledModel"]

FloatArray = NDArray[np.float64]
OutOfEnvelope = Literal["error", "clamp"]


@dataclass(frozen=True)
class ModeDescriptor:
    """One retained modal block of an :class:`LpvGrid`.

    Parameters
    ----------
    name : str
        Human-readable name ("rigid", "mode 3").
    aligned_index : int
        Index of the mode in the aligned full-order set (-1 for the rigid block).
    size : int
        Number of states of the block (2 for a complex pair, 1 for a real mode,
        ``len(rigid_states)`` for the rigid block).
    rigid : bool
        Whether this is the rigid-body block.
    """

    name: str
    aligned_index: int
    size: int
    rigid: bool = False


class ScheduledModel(NamedTuple):
    """Result of :meth:`LpvGrid.evaluate`.

    The first eight fields are those of a 1-D grid; on a grid of ``k > 1`` axes ``parameter``,
    ``requested`` and ``weight`` are NaN, ``lower`` and ``upper`` -1 and ``slopes`` is empty: use
    the per-axis fields, which every grid fills.

    Attributes
    ----------
    parameter : float
        The parameter value at which the model was evaluated (after clamping).
    requested : float
        The parameter value that was asked for.
    model : StateSpaceModel
        The interpolated model.
    slopes : dict of str to ndarray
        ``d(A, B, E, C, D)/dM`` under keys ``"a", "b", "e", "c", "d"``.
    lower, upper : int
        Indices of the bracketing retained points (equal at the last node).
    weight : float
        ``t`` in ``(1 - t) X_lower + t X_upper``.
    clamped : bool
        Whether the request lay outside the envelope (on any axis) and was clamped.
    point : tuple of float
        The point evaluated (after clamping), one value per axis.
    requested_point : tuple of float
        The point asked for.
    partials : dict of str to dict of str to ndarray
        ``{axis: {"a": dA/daxis, "b": ..., "e": ..., "c": ..., "d": ...}}`` (per unit of the axis).
    cells : tuple of (int, int)
        Per axis the bracketing retained indices ``(lower, upper)``.
    weights : tuple of float
        Per axis ``t``.
    clamped_axes : tuple of str
        The axes on which the request was clamped.
    """

    parameter: float
    requested: float
    model: StateSpaceModel
    slopes: dict[str, FloatArray]
    lower: int
    upper: int
    weight: float
    clamped: bool
    point: tuple[float, ...] = ()
    requested_point: tuple[float, ...] = ()
    partials: Mapping[str, Mapping[str, FloatArray]] = MappingProxyType({})
    cells: tuple[tuple[int, int], ...] = ()
    weights: tuple[float, ...] = ()
    clamped_axes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class LpvGrid:
    """Reduced, aligned LPV grid: the content of a grid file.

    Parameters
    ----------
    models : ModelSet
        Retained points with their aligned, reduced modal-form models.  The
        states are ordered block by block as described by ``modes``.
    modes : sequence of ModeDescriptor
        The modal blocks, in state order; their sizes add up to ``n``.
    provenance : mapping, optional
        JSON-compatible description of how the grid was made (source hash,
        norm, delta, sigma, strategies, tool version, ...).
    mode_names : sequence of str, optional
        Physical names of the aeroelastic modes (the non-rigid entries of ``modes``, in that
        order) from the source set: ``"torsion 1"``, ...; empty when it had none.  See
        :attr:`mode_labels`.
    """

    models: ModelSet
    modes: tuple[ModeDescriptor, ...]
    provenance: Mapping[str, Any] = field(default_factory=dict)
    mode_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        total = sum(m.size for m in modes)
        if total != self.models[0].n_states:
            raise DimensionError(
                f"mode blocks add up to {total} states but the models have {self.models[0].n_states}")
        n_aero = sum(1 for m in modes if not m.rigid)
        names = check_mode_names(self.mode_names, what="the grid's mode names")
        if names and len(names) != n_aero:
            raise DimensionError(f"{len(names)} mode names for {n_aero} aeroelastic modes")
        object.__setattr__(self, "mode_names", names)
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "provenance", dict(self.provenance))
        stacks = {k: getattr(self.models, k) for k in ("a", "b", "e", "c", "d")}  # fresh stacked copies
        # For evaluate(): all five matrices of each point side by side in one row, and the slopes
        # of every interval computed once, so that one interpolation is two vector operations.
        q = len(self.models)
        flat = np.concatenate([v.reshape(q, -1) for v in stacks.values()], axis=1)
        flat.setflags(write=False)
        if self.models.grid.ndim > 1:
            dflat = np.zeros((0, flat.shape[1]))
        elif q > 1:
            span = np.diff(self.models.parameter)[:, None]
            # Huge finite entries may overflow here: the slopes are then inf, which the server's
            # check (serving.check_servable) reports for the file instead of a warning here.
            with np.errstate(over="ignore"):  # finite entries: no 0/0 or inf - inf here
                dflat = (flat[1:] - flat[:-1]) / span
        else:
            dflat = np.zeros((1, flat.shape[1]))
        dflat.setflags(write=False)
        layout, o = [], 0
        for k, v in stacks.items():
            size = int(np.prod(v.shape[1:]))
            layout.append((k, o, o + size, v.shape[1:]))
            o += size
        object.__setattr__(self, "_flat", flat)
        object.__setattr__(self, "_dflat", dflat)
        object.__setattr__(self, "_layout", tuple(layout))
        object.__setattr__(self, "_names_ref", self.models[0])

    @property
    def parameter(self) -> FloatArray:
        """Retained parameter values, shape (q,), of a 1-D grid (GridError on several axes)."""
        return self.models.parameter

    @property
    def grid(self) -> ParameterGrid:
        """The retained values of every axis."""
        return self.models.grid

    @cached_property
    def mode_labels(self) -> tuple[str, ...]:
        """The name of every entry of :attr:`modes`, in state order (what the node publishes).

        The rigid block keeps its descriptor's name; an aeroelastic mode has its
        :attr:`mode_names` entry or, for a grid without names,
        :func:`~lpv_model_server.mode_names.fallback_name` ``"mode k (w rad/s)"``: ``k`` its 1-based
        aligned index, ``w`` its natural frequency at the grid's first point (the first point of
        the source set: grid reduction keeps both ends of every axis).
        """
        given = iter(self.mode_names)
        a0 = self.models[0].a
        out, o = [], 0
        for m in self.modes:
            if m.rigid:
                out.append(m.name)
            else:
                out.append(next(given) if self.mode_names else
                           fallback_name(m.aligned_index, block_frequency(a0[o:o + m.size, o:o + m.size])))
            o += m.size
        return tuple(out)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The axis names, in axis order."""
        return self.models.grid.names

    @property
    def envelope(self) -> tuple[float, float]:
        """``(min, max)`` of the retained parameter values of a 1-D grid (GridError on several axes)."""
        return float(self.parameter[0]), float(self.parameter[-1])

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        """Per axis ``(min, max)`` of the retained values: the envelope."""
        return tuple((float(v[0]), float(v[-1])) for v in self.grid.values)

    def evaluate(self, parameter: float | Sequence[float] | Mapping[str, float], *,
                 out_of_envelope: OutOfEnvelope = "error") -> ScheduledModel:
        """Interpolate the grid at one point of the envelope.

        Parameters
        ----------
        parameter : float, sequence of float or mapping of str to float
            The scheduling parameters: a number (1-D grid), one value per axis in axis order, or
            ``{axis: value}`` naming every axis.
        out_of_envelope : {"error", "clamp"}, keyword-only
            ``"error"`` raises :class:`EnvelopeError` when a value lies outside its axis' retained
            range; ``"clamp"`` evaluates at the nearest end of that axis instead (per axis; the
            result lists the clamped axes).

        Returns
        -------
        ScheduledModel

        Raises
        ------
        InvalidValueError
            If a value is not a finite number or the axes do not match.
        EnvelopeError
            If a value lies outside the envelope and ``out_of_envelope="error"``.
        """
        req = self.grid.coerce(parameter)
        if out_of_envelope not in ("error", "clamp"):
            raise InvalidValueError(f"out_of_envelope={out_of_envelope!r}; expected 'error' or 'clamp'")
        if self.grid.ndim > 1:
            return self._evaluate_cell(req, clamp=out_of_envelope == "clamp")
        (par,), clamped_axes, ((i, j),), (t,) = self.grid.cell(req, clamp=out_of_envelope == "clamp")
        r = req[0]
        clamped = bool(clamped_axes)
        flat: FloatArray = self._flat  # type: ignore[attr-defined]
        # (1 - t) X_i + t X_j: exactly X_i at t = 0 and X_j at t = 1 (the nodes).
        row = (1.0 - t) * flat[i] + t * flat[j]
        row.setflags(write=False)
        drow: FloatArray = self._dflat[i]  # type: ignore[attr-defined]
        values = self._unflatten(row)
        slopes = self._unflatten(drow)
        # Convex combinations of finite, validated matrices of fixed shapes: nothing to re-validate.
        model = StateSpaceModel._trusted(values["a"], values["b"], values["c"], values["d"], values["e"],
                                         self._names_ref)  # type: ignore[attr-defined]
        name = self.parameter_names[0]
        return ScheduledModel(par, r, model, slopes, i, j, float(t), clamped, (par,), req,
                              MappingProxyType({name: slopes}), ((i, j),), (float(t),),
                              (name,) if clamped else ())

    def _unflatten(self, row: FloatArray) -> dict[str, FloatArray]:
        return {k: row[lo_k:hi_k].reshape(shape) for k, lo_k, hi_k, shape in self._layout}  # type: ignore[attr-defined]

    def _evaluate_cell(self, req: tuple[float, ...], *, clamp: bool) -> ScheduledModel:
        """The multilinear interpolant of the point's cell, and its partial slopes (any number of axes):
        the cell's ``2^k`` corner rows gathered once, the slopes along every axis in one product with
        the derivatives of the corner weights (:func:`~lpv_model_server.parameter_grid.cell_weights`)."""
        pg = self.grid
        point, clamped, cells, weights = pg.cell(req, clamp=clamp)
        flat: FloatArray = self._flat  # type: ignore[attr-defined]
        corner_rows = flat[list(pg.corners(cells))]  # (2^k, L)
        widths = [float(v[hi] - v[lo]) for v, (lo, hi) in zip(pg.values, cells, strict=True)]
        cw, slopes = cell_weights(weights, widths)
        out = np.empty((1 + pg.ndim, flat.shape[1]))
        value, term = out[0], np.empty(flat.shape[1])  # (the same products and sums, without a temporary each)
        np.multiply(cw[0], corner_rows[0], out=value)
        for c in range(1, len(cw)):
            np.multiply(cw[c], corner_rows[c], out=term)
            np.add(value, term, out=value)
        np.divide(slopes @ corner_rows, [[w if w > 0 else 1.0] for w in widths], out=out[1:])
        out.setflags(write=False)
        rows = self._unflatten_rows(out)
        partials = {name: MappingProxyType({key: x[1 + a] for key, x in rows.items()})
                    for a, name in enumerate(pg.names)}
        model = StateSpaceModel._trusted(rows["a"][0], rows["b"][0], rows["c"][0], rows["d"][0], rows["e"][0],
                                         self._names_ref)  # type: ignore[attr-defined]
        nan = float("nan")
        return ScheduledModel(nan, nan, model, {}, -1, -1, nan, bool(clamped), point, req,
                              MappingProxyType(partials), cells, weights, clamped)

    def _unflatten_rows(self, rows: FloatArray) -> dict[str, FloatArray]:
        """:meth:`_unflatten` of every row of ``rows`` (r, L) at once: ``key -> (r, *shape)``."""
        return {k: rows[:, lo_k:hi_k].reshape(rows.shape[0], *shape)
                for k, lo_k, hi_k, shape in self._layout}  # type: ignore[attr-defined]

    @classmethod
    def from_arrays(cls, parameter: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike,
                    d: ArrayLike | None, e: ArrayLike | None, *, modes: Sequence[ModeDescriptor],
                    provenance: Mapping[str, Any] | None = None, mode_names: Sequence[str] = (),
                    **names: Any) -> LpvGrid:
        """Build from stacked arrays (see :meth:`ModelSet.from_arrays`)."""
        ms = ModelSet.from_arrays(parameter, a, b, c, d, e, **names)
        return cls(ms, tuple(modes), provenance or {}, tuple(mode_names))
