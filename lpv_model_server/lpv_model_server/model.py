"""Value types: a state-space model and a set of models on a grid of scheduling parameters.

The model of eq. (1) and (16) of Al-Jiboory et al. (2017)::

    x' = A x + B u + E w
    y  = C x + D u

with control inputs ``u``, disturbance inputs ``w`` (the paper's "D" matrix of
eq. (16) is called ``E`` here to keep ``D`` for the feed-through) and outputs
``y``.  Both types are frozen; their arrays are read-only copies.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import DimensionError, GridError, InvalidValueError
from .parameter_grid import ParameterGrid

if TYPE_CHECKING:  # pragma: no cover - typing only
    import control

__all__ = ["ModelSet", "StateSpaceModel", "as_matrix"]

FloatArray = NDArray[np.float64]


def as_matrix(value: ArrayLike, name: str, shape: tuple[int | None, int | None], *, where: str = "") -> FloatArray:
    """Validate one real matrix: 2-D, the given shape (``None``: any), finite.

    Parameters
    ----------
    value : array_like
        The matrix.
    name : str
        Its name in error messages ("A", "B", ...).
    shape : tuple
        Expected ``(rows, cols)``; ``None`` accepts any size.
    where : str, optional
        Location prefix for messages, e.g. ``"grid point 3: "``.

    Returns
    -------
    numpy.ndarray
        A read-only float64 copy.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidValueError(f"{where}matrix {name} is not a real numeric array: {exc}") from None
    if arr.ndim != 2:
        raise DimensionError(f"{where}matrix {name} has {arr.ndim} dimension(s) (shape {arr.shape}) but should be 2-D")
    exp = tuple(arr.shape[k] if s is None else s for k, s in enumerate(shape))
    if arr.shape != exp:
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise DimensionError(f"{where}matrix {name} has shape {arr.shape} but should be {want}")
    if not np.all(np.isfinite(arr)):
        r, c = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidValueError(f"{where}matrix {name} has a non-finite entry {arr[r, c]} at ({r}, {c})")
    arr.setflags(write=False)
    return arr


def _names(value: Sequence[str] | None, count: int, prefix: str, label: str, where: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{prefix}{k}" for k in range(count))
    names = tuple(str(v) for v in value)
    if len(names) != count:
        raise DimensionError(f"{where}{label} has {len(names)} names but the model has {count}")
    return names


class _Frozen:
    """Mixin: attributes are set once in ``__init__`` and never again."""

    __slots__ = ()

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; cannot set {name!r}")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; cannot delete {name!r}")

    def __setstate__(self, state: tuple[dict[str, object] | None, dict[str, object]]) -> None:
        """Set the slots once when unpickled (a Dask cluster sends models between its processes);
        arrays read-only again, as ``__init__`` leaves them."""
        for key, val in state[1].items():
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, key, val)


class StateSpaceModel(_Frozen):
    """A continuous-time LTI model ``x' = A x + B u + E w, y = C x + D u``.

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix (1/s).
    b : array_like, shape (n, nu)
        Control input matrix.
    c : array_like, shape (ny, n)
        Output matrix.
    d : array_like, shape (ny, nu), optional
        Feed-through; zero when omitted.
    e : array_like, shape (n, nw), optional
        Disturbance input matrix; no disturbance (``nw = 0``) when omitted.
    state_names, input_names, disturbance_names, output_names : sequence of str, optional, keyword-only
        Signal names; ``x0, x1, ...``, ``u0, ...``, ``w0, ...``, ``y0, ...`` by default.
    where : str, optional, keyword-only
        Location prefix for validation messages (not stored), e.g. ``"grid point 3: "``.
    """

    __slots__ = ("a", "b", "c", "d", "disturbance_names", "e", "input_names", "output_names", "state_names")
    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    e: FloatArray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def __init__(self, a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike | None = None,
                 e: ArrayLike | None = None, *, state_names: Sequence[str] | None = None,
                 input_names: Sequence[str] | None = None, disturbance_names: Sequence[str] | None = None,
                 output_names: Sequence[str] | None = None, where: str = "") -> None:
        w = where
        am = as_matrix(a, "A", (None, None), where=w)
        n = am.shape[0]
        if am.shape[1] != n:
            raise DimensionError(f"{w}matrix A has shape {am.shape} but should be square")
        bm = as_matrix(b, "B", (n, None), where=w)
        cm = as_matrix(c, "C", (None, n), where=w)
        nu, ny = bm.shape[1], cm.shape[0]
        dm = as_matrix(np.zeros((ny, nu)) if d is None else d, "D", (ny, nu), where=w)
        em = as_matrix(np.zeros((n, 0)) if e is None else e, "E", (n, None), where=w)
        set_ = object.__setattr__
        set_(self, "a", am)
        set_(self, "b", bm)
        set_(self, "c", cm)
        set_(self, "d", dm)
        set_(self, "e", em)
        set_(self, "state_names", _names(state_names, n, "x", "state_names", w))
        set_(self, "input_names", _names(input_names, nu, "u", "input_names", w))
        set_(self, "disturbance_names", _names(disturbance_names, em.shape[1], "w", "disturbance_names", w))
        set_(self, "output_names", _names(output_names, ny, "y", "output_names", w))

    @classmethod
    def _trusted(cls, a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, e: FloatArray,
                 names: StateSpaceModel, *, state_names: tuple[str, ...] | None = None) -> StateSpaceModel:
        """Internal: a model from read-only float64 arrays already known to be valid (shapes, finite),
        with the names of ``names`` (its state names replaced by ``state_names`` if given); used on hot paths
        (serving, modal form), where validation is proven upstream."""
        obj = object.__new__(cls)
        set_ = object.__setattr__
        for key, val in (("a", a), ("b", b), ("c", c), ("d", d), ("e", e)):
            set_(obj, key, val)
        for key in ("state_names", "input_names", "disturbance_names", "output_names"):
            set_(obj, key, getattr(names, key))
        if state_names is not None:
            set_(obj, "state_names", state_names)
        return obj

    def __repr__(self) -> str:
        return (f"StateSpaceModel(n_states={self.n_states}, n_inputs={self.n_inputs}, "
                f"n_disturbances={self.n_disturbances}, n_outputs={self.n_outputs})")

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return int(self.a.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of control inputs ``nu``."""
        return int(self.b.shape[1])

    @property
    def n_disturbances(self) -> int:
        """Number of disturbance inputs ``nw``."""
        return int(self.e.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``ny``."""
        return int(self.c.shape[0])

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A`` (rad/s), sorted by natural frequency."""
        lam = np.linalg.eigvals(self.a).astype(np.complex128)
        return np.asarray(lam[np.lexsort((lam.imag, np.abs(lam)))], dtype=np.complex128)

    def with_arrays(self, **arrays: ArrayLike) -> StateSpaceModel:
        """Return a copy with some of ``a, b, c, d, e`` replaced (names kept when sizes allow)."""
        kw: dict[str, Any] = {k: getattr(self, k) for k in ("a", "b", "c", "d", "e")}
        kw.update(arrays)
        return StateSpaceModel(
            kw["a"], kw["b"], kw["c"], kw["d"], kw["e"],
            state_names=self.state_names if np.shape(kw["a"])[0] == self.n_states else None,
            input_names=self.input_names, disturbance_names=self.disturbance_names,
            output_names=self.output_names,
        )

    def to_control(self, *, include_disturbance: bool = True) -> control.StateSpace:
        """Convert to :class:`control.StateSpace`.

        Parameters
        ----------
        include_disturbance : bool, optional
            When true (default) the inputs are ``[u, w]`` with ``D = [D, 0]``.
        """
        import control

        if include_disturbance:
            b = np.hstack([self.b, self.e])
            d = np.hstack([self.d, np.zeros((self.n_outputs, self.n_disturbances))])
            inputs = list(self.input_names + self.disturbance_names)
        else:
            b, d, inputs = self.b, self.d, list(self.input_names)
        return control.ss(self.a, b, self.c, d, inputs=inputs, outputs=list(self.output_names),
                          states=list(self.state_names))

    @classmethod
    def from_control(cls, sys: control.StateSpace, *, n_disturbances: int = 0) -> StateSpaceModel:
        """Build from :class:`control.StateSpace`; its last ``n_disturbances`` inputs become ``w``.

        Raises
        ------
        InvalidValueError
            If the system is discrete-time or ``n_disturbances`` is out of range.
        """
        if getattr(sys, "dt", 0) not in (0, None):
            raise InvalidValueError(f"system is discrete-time (dt={sys.dt}); only continuous-time models are supported")
        nin = int(sys.ninputs)
        if not 0 <= n_disturbances <= nin:
            raise InvalidValueError(f"n_disturbances={n_disturbances} but the system has {nin} inputs")
        nu = nin - n_disturbances
        names = list(sys.input_labels)
        d = np.asarray(sys.D)
        if n_disturbances and np.any(d[:, nu:] != 0):
            raise InvalidValueError("the disturbance inputs have a non-zero feed-through; "
                                    "this model type has none (y = C x + D u)")
        return cls(
            np.asarray(sys.A), np.asarray(sys.B)[:, :nu], np.asarray(sys.C), d[:, :nu], np.asarray(sys.B)[:, nu:],
            state_names=list(sys.state_labels), input_names=names[:nu],
            disturbance_names=names[nu:], output_names=list(sys.output_labels),
        )


class ModelSet(_Frozen):
    """LTI models on a rectilinear grid of scheduling parameters, eq. (1).

    The constructor is the paper's case, one parameter (Mach); :meth:`on_grid` builds a set on
    ``k >= 1`` named axes (Mach x altitude x ...), see :mod:`lpv_model_server.parameter_grid`.
    ``models[i]`` is the model of flat point ``i`` (C order over the axes).

    Parameters
    ----------
    parameter : array_like, shape (p,)
        Strictly increasing, finite parameter values.
    models : sequence of StateSpaceModel, length p
        One model per point; all with the same dimensions and signal names.
    rigid_states : sequence of int, optional
        Indices of the rigid-body states (e.g. the short period) kept apart
        from the aeroelastic modes.
    parameter_name : str, optional
        Name of the scheduling parameter, ``"mach"`` by default.
    """

    __slots__ = ("grid", "models", "rigid_states")
    grid: ParameterGrid
    models: tuple[StateSpaceModel, ...]
    rigid_states: tuple[int, ...]

    def __init__(self, parameter: ArrayLike, models: Sequence[StateSpaceModel], rigid_states: Sequence[int] = (),
                 parameter_name: str = "mach") -> None:
        mods = tuple(models)
        if not mods:
            raise GridError("the model set is empty: at least one grid point is needed")
        try:
            par = np.array(parameter, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InvalidValueError(f"parameter values are not numeric: {exc}") from None
        if par.size != len(mods):
            raise DimensionError(f"{par.size} parameter values but {len(mods)} models")
        if not np.all(np.isfinite(par)):
            k = int(np.argmax(~np.isfinite(par)))
            raise InvalidValueError(f"parameter value at grid point {k} is {par[k]}")
        steps = np.diff(par)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise GridError(
                f"parameter values must be strictly increasing: point {k + 1} ({par[k + 1]}) "
                f"does not exceed point {k} ({par[k]})")
        self._set(ParameterGrid({str(parameter_name): par}), mods, rigid_states)

    def _set(self, grid: ParameterGrid, mods: tuple[StateSpaceModel, ...], rigid_states: Sequence[int]) -> None:
        ref = mods[0]
        for i, mdl in enumerate(mods):
            if not isinstance(mdl, StateSpaceModel):
                raise InvalidValueError(f"grid point {i}: expected a StateSpaceModel, got {type(mdl).__name__}")
            dims, want = _dims(mdl), _dims(ref)
            if dims != want:
                raise DimensionError(
                    f"grid point {i}: (n, nu, nw, ny) = {dims} but grid point 0 has {want}")
            for attr in ("input_names", "disturbance_names", "output_names"):
                if getattr(mdl, attr) != getattr(ref, attr):
                    raise InvalidValueError(f"grid point {i}: {attr} differ from grid point 0's")
        rigid = tuple(int(k) for k in rigid_states)
        n = ref.n_states
        if len(set(rigid)) != len(rigid) or any(not 0 <= k < n for k in rigid):
            raise InvalidValueError(f"rigid_states {rigid} must be distinct state indices in [0, {n})")
        set_ = object.__setattr__
        set_(self, "grid", grid)
        set_(self, "models", mods)
        set_(self, "rigid_states", rigid)

    @classmethod
    def on_grid(cls, grid: ParameterGrid | Mapping[str, ArrayLike], models: Sequence[StateSpaceModel], *,
                rigid_states: Sequence[int] = ()) -> ModelSet:
        """A model set on a rectilinear grid of ``k >= 1`` named axes.

        Parameters
        ----------
        grid : ParameterGrid or mapping of str to array_like
            The axes (name -> strictly increasing values), in axis order.
        models : sequence of StateSpaceModel, length p1 x ... x pk
            One model per point in flat (C) order: the last axis varies fastest.
        rigid_states : sequence of int, optional, keyword-only

        Raises
        ------
        GridError, InvalidValueError
            For a bad axis (see :class:`ParameterGrid`).
        DimensionError
            If the number of models is not the number of grid points.
        """
        pg = grid if isinstance(grid, ParameterGrid) else ParameterGrid(grid)
        mods = tuple(models)
        if len(mods) != pg.size:
            raise DimensionError(f"{len(mods)} models for a grid of {' x '.join(map(str, pg.shape))} = "
                                 f"{pg.size} points")
        obj = object.__new__(cls)
        obj._set(pg, mods, rigid_states)
        return obj

    def __repr__(self) -> str:
        if self.grid.ndim == 1:
            return (f"ModelSet(p={len(self)}, {self.parameter_name} {self.parameter[0]:g}..{self.parameter[-1]:g}, "
                    f"{self.models[0]!r}, rigid_states={self.rigid_states})")
        axes = ", ".join(f"{n} {v[0]:g}..{v[-1]:g}" for n, v in zip(self.grid.names, self.grid.values, strict=True))
        return (f"ModelSet(p={len(self)} = {' x '.join(map(str, self.grid.shape))}, {axes}, {self.models[0]!r}, "
                f"rigid_states={self.rigid_states})")

    @property
    def parameter(self) -> FloatArray:
        """The parameter values, shape (p,), of a 1-D set.

        Raises
        ------
        GridError
            On a set of several axes (use :attr:`grid`).
        """
        return self.grid.values[_one_axis(self.grid, "parameter")]

    @property
    def parameter_name(self) -> str:
        """The name of the scheduling parameter of a 1-D set (GridError on several axes: use :attr:`grid`)."""
        return self.grid.names[_one_axis(self.grid, "parameter_name")]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The axis names, in axis order."""
        return self.grid.names

    @property
    def shape(self) -> tuple[int, ...]:
        """Points per axis ``(p1, ..., pk)``."""
        return self.grid.shape

    @classmethod
    def from_arrays(
        cls,
        parameter: ArrayLike,
        a: ArrayLike,
        b: ArrayLike,
        c: ArrayLike,
        d: ArrayLike | None = None,
        e: ArrayLike | None = None,
        *,
        rigid_states: Sequence[int] = (),
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        disturbance_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        parameter_name: str = "mach",
    ) -> ModelSet:
        """Build from stacked arrays ``A (p, n, n)``, ``B (p, n, nu)``, ... ."""
        models = _stacked_models({"A": a, "B": b, "C": c, "D": d, "E": e}, state_names=state_names,
                                 input_names=input_names, disturbance_names=disturbance_names,
                                 output_names=output_names)
        return cls(parameter, models, tuple(rigid_states), parameter_name)

    @classmethod
    def from_grid_arrays(
        cls,
        grid: ParameterGrid | Mapping[str, ArrayLike],
        a: ArrayLike,
        b: ArrayLike,
        c: ArrayLike,
        d: ArrayLike | None = None,
        e: ArrayLike | None = None,
        *,
        rigid_states: Sequence[int] = (),
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        disturbance_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> ModelSet:
        """Build from arrays with the grid dimensions first: ``A (p1, ..., pk, n, n)``, ``B (p1, ..., pk, n, nu)``...

        Raises
        ------
        DimensionError
            If a stack's leading dimensions are not the grid's shape.
        """
        pg = grid if isinstance(grid, ParameterGrid) else ParameterGrid(grid)
        flat: dict[str, ArrayLike | None] = {}
        for key, val in {"A": a, "B": b, "C": c, "D": d, "E": e}.items():
            if val is None:
                flat[key] = None
                continue
            arr = np.asarray(val)
            if arr.ndim != pg.ndim + 2 or arr.shape[:pg.ndim] != pg.shape:
                raise DimensionError(f"stacked {key} has shape {arr.shape} but should be "
                                     f"({', '.join(map(str, pg.shape))}, rows, cols) for the grid's axes "
                                     f"{list(pg.names)}")
            flat[key] = arr.reshape(pg.size, *arr.shape[pg.ndim:])
        models = _stacked_models(flat, state_names=state_names, input_names=input_names,
                                 disturbance_names=disturbance_names, output_names=output_names)
        return cls.on_grid(pg, models, rigid_states=rigid_states)

    def stacked(self, name: str) -> FloatArray:
        """A stacked matrix with the grid dimensions first: ``"a"`` gives ``A (p1, ..., pk, n, n)``."""
        arr = self._stack(name)
        return arr.reshape(*self.grid.shape, *arr.shape[1:])

    def __len__(self) -> int:
        return len(self.models)

    def __getitem__(self, i: int) -> StateSpaceModel:
        return self.models[i]

    def _stack(self, name: str) -> FloatArray:
        return np.stack([getattr(m, name) for m in self.models])

    @property
    def a(self) -> FloatArray:
        """Stacked state matrices, shape (p, n, n)."""
        return self._stack("a")

    @property
    def b(self) -> FloatArray:
        """Stacked control input matrices, shape (p, n, nu)."""
        return self._stack("b")

    @property
    def c(self) -> FloatArray:
        """Stacked output matrices, shape (p, ny, n)."""
        return self._stack("c")

    @property
    def d(self) -> FloatArray:
        """Stacked feed-through matrices, shape (p, ny, nu)."""
        return self._stack("d")

    @property
    def e(self) -> FloatArray:
        """Stacked disturbance matrices, shape (p, n, nw)."""
        return self._stack("e")

    def subset(self, indices: Sequence[int]) -> ModelSet:
        """The 1-D model set restricted to the given grid points (in increasing order)."""
        _one_axis(self.grid, "subset")
        return self.subgrid([indices])

    def subgrid(self, indices: Sequence[Sequence[int]]) -> ModelSet:
        """The model set on the tensor sub-grid of the given indices per axis (each increasing)."""
        sub, flat = self.grid.subgrid(indices)
        obj = object.__new__(type(self))
        obj._set(sub, tuple(self.models[int(i)] for i in flat), self.rigid_states)
        return obj

    @classmethod
    def from_control(cls, parameter: ArrayLike, systems: Sequence[control.StateSpace], *,
                     n_disturbances: int = 0, rigid_states: Sequence[int] = ()) -> ModelSet:
        """Build from a sequence of :class:`control.StateSpace` (see :meth:`StateSpaceModel.from_control`)."""
        models = tuple(StateSpaceModel.from_control(s, n_disturbances=n_disturbances) for s in systems)
        return cls(parameter, models, tuple(rigid_states))

    def to_control(self) -> list[control.StateSpace]:
        """Each point as :class:`control.StateSpace` with inputs ``[u, w]``."""
        return [m.to_control() for m in self.models]


def _dims(m: StateSpaceModel) -> tuple[int, int, int, int]:
    return (m.n_states, m.n_inputs, m.n_disturbances, m.n_outputs)


def _one_axis(grid: ParameterGrid, what: str) -> int:
    """0, the axis of a 1-D grid; GridError naming ``what`` on several axes."""
    if grid.ndim != 1:
        raise GridError(f"{what} is defined for a 1-D set only; this one has {grid.ndim} axes {list(grid.names)} "
                        "(use .grid)")
    return 0


def _stacked_models(stacks: Mapping[str, ArrayLike | None], **names: Sequence[str] | None
                    ) -> tuple[StateSpaceModel, ...]:
    """Models from stacks ``(p, rows, cols)`` (``"A", "B", "C"`` required, ``"D", "E"`` optional)."""
    arrs: dict[str, Any] = {}
    for key, val in stacks.items():
        if val is None:
            arrs[key] = None
            continue
        arr = np.asarray(val)
        if arr.ndim != 3:
            raise DimensionError(f"stacked {key} has shape {arr.shape} but should be 3-D (p, rows, cols)")
        arrs[key] = arr
    p = arrs["A"].shape[0]
    for key, arr in arrs.items():
        if arr is not None and arr.shape[0] != p:
            raise DimensionError(f"stacked {key} holds {arr.shape[0]} models but A holds {p}")
    return tuple(
        StateSpaceModel(
            arrs["A"][i], arrs["B"][i], arrs["C"][i],
            None if arrs["D"] is None else arrs["D"][i],
            None if arrs["E"] is None else arrs["E"][i],
            where=f"grid point {i}: ", **names,
        )
        for i in range(p)
    )

