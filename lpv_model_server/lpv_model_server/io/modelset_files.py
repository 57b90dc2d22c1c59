"""Model-set files: ``.npz`` and MATLAB ``.mat`` (v5/v7 and v7.3) readers and writers.

Variables (the same names in every format)
------------------------------------------
======================  =========================================================  =========
name                    content                                                    required
======================  =========================================================  =========
``A``                   state matrices, a stack of ``p`` ``n x n`` matrices        yes
``B``                   control input matrices, ``n x nu`` each                    yes
``C``                   output matrices, ``ny x n`` each                           yes
``D``                   feed-through, ``ny x nu`` each (zero when absent)          no
``E``                   disturbance input matrices, ``n x nw`` each (none: absent) no
``mach``                the ``p`` parameter values, strictly increasing            yes
``rigid_states``        indices of the rigid-body states (see *Indexing*)          no
``state_names`` ...     ``state_names``, ``input_names``, ``disturbance_names``,   no
                        ``output_names``: unicode arrays (``.npz``) or cell
                        arrays of ``char`` (``.mat``)
``stack_axis``          ``"first"`` or ``"last"``: where the grid index is         no
``parameter_name``      name of the scheduling parameter (``"mach"`` if absent)    no
``index_base``          ``.mat`` only: 1 (default) or 0, the base of rigid_states  no
``station_names``       sensor stations (the ``<s>`` of outputs ``bend_<s>`` ...)  no
``station_positions``   their spanwise positions from the wing root (m), one per   no
                        station name (both or neither); see :func:`load_stations`
``mode_names``          names of the aeroelastic modes of the first model, in      no
                        modal-form order; see :func:`load_mode_names`
``point_mode_names``    the same for every model: ``p * m`` names, point by point  no
                        (flat C order), each point's in its own modal-form order;
                        see :func:`load_point_mode_names`
``flutter_altitude``    altitudes (m), the p-k solver's flutter Mach number at     no
``pk_flutter_mach``     each and the state-space models' onset (NaN: none in the
``ss_flutter_mach``     range); all three or none; see :func:`load_flutter_points`
======================  =========================================================  =========

Several scheduling parameters (N-D envelopes)
---------------------------------------------
A set on ``k`` axes (Mach x altitude x ...) names them in ``parameter_names`` (``k`` strings,
identifiers, none of the names above) and holds the values of each axis, strictly increasing, in
a vector variable of the axis' name; ``mach`` is then just the variable of an axis called
``mach``.  The stacks carry the grid dimensions first in ``.npz`` files, ``A (p1, ..., pk, n, n)``,
and last in ``.mat`` files, ``A`` ``n x n x p1 x ... x pk`` (MATLAB's ``ss`` arrays with a
``SamplingGrid``; trailing singleton dimensions may be dropped), chosen as below by
``stack_axis`` or by the only order that fits the axes' sizes.  Points are numbered in C order
(last axis fastest) as in :mod:`lpv_model_server.parameter_grid`.  A file without
``parameter_names`` is a 1-D set as described above.

Stack order
-----------
A stack is accepted with the grid index first, ``A (p, n, n)`` (NumPy's
natural order, the ``.npz`` default), or last, ``A (n, n, p)`` (what MATLAB's
``ss`` arrays give: ``[A, B, C, D] = ssdata(sys)``, the ``.mat`` default).  The
order used is, in this priority: the ``stack_axis`` argument of
:func:`load_model_set`; the ``stack_axis`` variable in the file; the only
order for which every stack holds ``len(mach)`` models with mutually
consistent dimensions; and, when both orders fit (possible only if
``n == nu == ny == p``, and ``nw`` too when ``E`` is present), the format's
default (first for ``.npz``, last for ``.mat``).  The writers always record
``stack_axis`` so that their files are never ambiguous.  With ``p == 1`` a 2-D
matrix is accepted (MATLAB drops trailing singleton dimensions), and trailing
singleton dimensions beyond the third are dropped (a ``1 x p`` ``ss`` array).

Indexing
--------
``rigid_states`` is 0-based in ``.npz`` files and 1-based (MATLAB's
convention) in ``.mat`` files, unless the ``.mat`` file holds
``index_base = 0``.

Every defect of a file raises :class:`~lpv_model_server.errors.ModelFileError`
naming the file and the problem.  Loading never unpickles.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import LpvError, ModelFileError
from ..model import ModelSet
from ..parameter_grid import ParameterGrid
from .atomic import atomic_output
from .matlab_files import MatOutput, MatValue, Unreadable, read_mat, write_mat_v5, write_mat_v73
from .npz_container import check_readable, read_npz, write_npz

__all__ = ["FlutterPoint", "StackAxis", "load_flutter_points", "load_mode_names", "load_model_set",
           "load_point_mode_names", "load_stations", "save_model_set"]

StackAxis = Literal["auto", "first", "last"]
_AXES = ("first", "last")
_STACKS = ("A", "B", "C", "D", "E")
_NAME_KEYS = ("state_names", "input_names", "disturbance_names", "output_names")
VARIABLES = (*_STACKS, "mach", "rigid_states", *_NAME_KEYS, "stack_axis", "parameter_name", "index_base",
             "station_names", "station_positions", "mode_names", "point_mode_names", "flutter_altitude",
             "pk_flutter_mach", "ss_flutter_mach", "parameter_names")
#: Names an axis of an N-D set cannot have (they are the file's other variables).
_RESERVED = frozenset(VARIABLES) - {"mach"}
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_AXIS_TEXT = {"first": "grid index first, (p, rows, cols)", "last": "grid index last, MATLAB's (rows, cols, p)"}

Raw = Mapping[str, "MatValue | Unreadable"]
_FLUTTER = ("flutter_altitude", "pk_flutter_mach", "ss_flutter_mach")


class FlutterPoint(NamedTuple):
    """The flutter onset at one altitude, Mach number (``None``: none in the analysed range).

    Attributes
    ----------
    pk_mach : float or None
        By the p-k solver (Theodorsen's function), :func:`~lpv_model_server.physics.flutter_analysis`.
    state_space_mach : float or None
        From the eigenvalues of the state-space models, :func:`~lpv_model_server.physics.state_space_flutter`.
    """

    pk_mach: float | None
    state_space_mach: float | None


# ------------------------------------------------------------------------------------- reading
def _npz_variables(path: str) -> dict[str, MatValue | Unreadable]:
    out: dict[str, MatValue | Unreadable] = {}
    for key, arr in read_npz(path, kind="an .npz model-set archive").items():
        if arr.dtype.kind == "U":
            out[key] = [str(s) for s in arr.reshape(-1)]
        elif arr.dtype.kind == "S":
            try:
                out[key] = [bytes(s).decode("utf-8") for s in arr.reshape(-1)]
            except UnicodeDecodeError:
                out[key] = Unreadable("holds bytes that are not UTF-8 text")
        else:
            out[key] = arr
    return out


def _numeric(path: str, raw: Raw, key: str) -> NDArray[np.float64] | None:
    value = raw.get(key)
    if value is None:
        return None
    if isinstance(value, Unreadable):
        raise ModelFileError(path, f"variable {key!r} {value.reason}")
    if isinstance(value, list):
        raise ModelFileError(path, f"variable {key!r} is text but should be a numeric array")
    if value.dtype.kind == "c":
        raise ModelFileError(path, f"variable {key!r} is complex; only real arrays are allowed")
    if value.dtype.kind not in "fiu":
        raise ModelFileError(path, f"variable {key!r} has type {value.dtype} but should be a real numeric array")
    return np.asarray(value, dtype=np.float64)


def _text(path: str, raw: Raw, key: str) -> list[str] | None:
    value = raw.get(key)
    if value is None:
        return None
    if isinstance(value, Unreadable):
        raise ModelFileError(path, f"variable {key!r} {value.reason}")
    if not isinstance(value, list):
        raise ModelFileError(path, f"variable {key!r} is numeric ({value.dtype}, shape {value.shape}) "
                                   "but should be text (a unicode array or a cell array of char)")
    return value


def _single_text(path: str, raw: Raw, key: str) -> str | None:
    value = _text(path, raw, key)
    if value is None:
        return None
    if len(value) != 1:
        raise ModelFileError(path, f"variable {key!r} should be one string but holds {len(value)}")
    return value[0]


def _vector(path: str, key: str, arr: NDArray[np.float64]) -> NDArray[np.float64]:
    if sum(1 for s in arr.shape if s != 1) > 1:
        raise ModelFileError(path, f"variable {key!r} has shape {arr.shape} but should be a vector")
    return arr.reshape(-1)


def _parameter(path: str, raw: Raw) -> NDArray[np.float64]:
    arr = _numeric(path, raw, "mach")
    if arr is None:
        raise ModelFileError(path, "missing required variable 'mach' (the parameter value of every model)")
    mach = _vector(path, "mach", arr)
    if mach.size == 0:
        raise ModelFileError(path, "variable 'mach' is empty: at least one grid point is needed")
    bad = np.flatnonzero(~np.isfinite(mach))
    if bad.size:
        k = int(bad[0])
        raise ModelFileError(path, f"variable 'mach' has a non-finite value {mach[k]} at grid point {k}")
    steps = np.diff(mach)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ModelFileError(path, f"variable 'mach' is not strictly increasing: grid point {k + 1} "
                                   f"({float(mach[k + 1])!r}) does not exceed grid point {k} ({float(mach[k])!r})")
    return mach


def _as_stack(path: str, key: str, arr: NDArray[np.float64], p: int) -> tuple[NDArray[np.float64], bool]:
    """Bring an array to 3-D; the flag tells that it is (1, rows, cols) whatever the stack order."""
    if arr.ndim > 3:
        rest = arr.shape[2:]
        if sum(1 for s in rest if s != 1) > 1:
            raise ModelFileError(path, f"variable {key!r} has shape {arr.shape}: {arr.ndim} dimensions, but a "
                                       "stack of matrices has 3")
        arr = arr.reshape(arr.shape[0], arr.shape[1], int(np.prod(rest)))
    if arr.ndim == 2:
        if p != 1:
            raise ModelFileError(path, f"variable {key!r} has shape {arr.shape}: a single matrix, but 'mach' "
                                       f"has {p} values; expected a 3-D stack (p, rows, cols) or (rows, cols, p)")
        return arr[np.newaxis], True  # one model, already (1, rows, cols) in either order
    if arr.ndim != 3:
        raise ModelFileError(path, f"variable {key!r} has shape {arr.shape}: {arr.ndim} dimension(s), but a "
                                   "stack of matrices has 3")
    return arr, False


def _canonical(arr: NDArray[np.float64], axis: str, fixed: bool) -> NDArray[np.float64]:
    """The stack in (p, rows, cols) order; ``fixed`` marks an array that is so already (a 2-D matrix)."""
    return arr if fixed or axis == "first" else np.moveaxis(arr, 2, 0)


def _problem(stacks: Mapping[str, NDArray[np.float64]], fixed: set[str], p: int, axis: str) -> str | None:
    """First inconsistency of the stacks read in stack order ``axis``, or None."""
    c = {k: _canonical(v, axis, k in fixed) for k, v in stacks.items()}
    for key, arr in c.items():
        if arr.shape[0] != p:
            return f"{key} holds {arr.shape[0]} models but 'mach' has {p} values"
    n = c["A"].shape[1]
    if c["A"].shape[2] != n:
        return f"A holds {c['A'].shape[1]} x {c['A'].shape[2]} matrices, which are not square"
    if n == 0:
        return "A holds empty (0 x 0) matrices"
    nu, ny = c["B"].shape[2], c["C"].shape[1]
    if c["B"].shape[1] != n:
        return f"B has {c['B'].shape[1]} rows but A has n = {n} states"
    if c["C"].shape[2] != n:
        return f"C has {c['C'].shape[2]} columns but A has n = {n} states"
    if "D" in c and c["D"].shape[1:] != (ny, nu):
        return f"D holds {c['D'].shape[1]} x {c['D'].shape[2]} matrices but should be ny x nu = {ny} x {nu}"
    if "E" in c and c["E"].shape[1] != n:
        return f"E has {c['E'].shape[1]} rows but A has n = {n} states"
    return None


def _shapes(stacks: Mapping[str, NDArray[np.float64]]) -> str:
    return ", ".join(f"{k} {v.shape}" for k, v in stacks.items())


def _choose_axis(path: str, stacks: Mapping[str, NDArray[np.float64]], fixed: set[str], p: int,
                 requested: str | None, default: str) -> str:
    if requested is not None:
        problem = _problem(stacks, fixed, p, requested)
        if problem is not None:
            raise ModelFileError(path, f"{problem} (reading stacks with the {_AXIS_TEXT[requested]}; "
                                       f"shapes: {_shapes(stacks)})")
        return requested
    problems = {ax: _problem(stacks, fixed, p, ax) for ax in _AXES}
    fits = [ax for ax in _AXES if problems[ax] is None]
    if len(fits) == 1:
        return fits[0]
    if fits:
        return default
    def plausibility(ax: str) -> tuple[bool, bool, bool]:  # report the order the file most likely uses
        c = _canonical(stacks["A"], ax, "A" in fixed)
        return c.shape[1] == c.shape[2], c.shape[0] == p, ax == default

    axis = max(_AXES, key=plausibility)
    raise ModelFileError(path, f"{problems[axis]} (reading stacks with the {_AXIS_TEXT[axis]}; the other order "
                               f"does not fit either; shapes: {_shapes(stacks)})")


def _check_finite(path: str, key: str, arr: NDArray[np.float64], mach: NDArray[np.float64], pname: str) -> None:
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        k, r, c = (int(v) for v in bad[0])
        raise ModelFileError(path, f"{key} at grid point {k} ({pname} = {float(mach[k])!r}) has a non-finite entry "
                                   f"{arr[k, r, c]} at row {r}, column {c} (0-based); {len(bad)} such entries")


def _rigid(path: str, raw: Raw, n: int, base: int) -> tuple[int, ...]:
    arr = _numeric(path, raw, "rigid_states")
    if arr is None or arr.size == 0:
        return ()
    vals = _vector(path, "rigid_states", arr)
    if not np.all(np.isfinite(vals)) or np.any(vals != np.round(vals)):
        raise ModelFileError(path, f"variable 'rigid_states' holds non-integer values {vals.tolist()}")
    idx = [int(v) for v in vals]
    label = "1-based, MATLAB's convention in .mat files" if base == 1 else "0-based"
    for v in idx:
        if not base <= v < n + base:
            raise ModelFileError(path, f"variable 'rigid_states' holds {v}, outside {base}..{n - 1 + base} "
                                       f"({label}; the model has n = {n} states)")
    if len(set(idx)) != len(idx):
        raise ModelFileError(path, f"variable 'rigid_states' repeats an index: {idx}")
    return tuple(v - base for v in idx)


def _index_base(path: str, raw: Raw, default: int) -> int:
    arr = _numeric(path, raw, "index_base")
    if arr is None:
        return default
    if arr.size != 1 or float(arr.reshape(-1)[0]) not in (0.0, 1.0):
        raise ModelFileError(path, f"variable 'index_base' should be 0 or 1, found {arr.reshape(-1).tolist()}")
    return int(arr.reshape(-1)[0])


def _signal_names(path: str, raw: Raw, canon: Mapping[str, NDArray[np.float64]]) -> dict[str, list[str] | None]:
    """The four name lists of the file (None where absent), checked against the stacks ``(p, rows, cols)``."""
    n, nu, ny = canon["A"].shape[1], canon["B"].shape[2], canon["C"].shape[1]
    nw = canon["E"].shape[2] if "E" in canon else 0
    names: dict[str, list[str] | None] = {}
    for key, count, what in zip(_NAME_KEYS, (n, nu, nw, ny),
                                ("states", "control inputs", "disturbance inputs", "outputs"), strict=True):
        value = _text(path, raw, key)
        if value is not None and len(value) != count:
            if not (count == 0 and value == [""]):
                raise ModelFileError(path, f"variable {key!r} has {len(value)} names but the models have "
                                           f"{count} {what}")
            value = []
        names[key] = value
    return names


def _stacks(path: str, raw: Raw) -> dict[str, NDArray[np.float64]]:
    """The numeric stacks present (``A``, ``B``, ``C`` required; an empty ``E`` is no disturbance)."""
    stacks: dict[str, NDArray[np.float64]] = {}
    for key in _STACKS:
        arr = _numeric(path, raw, key)
        if arr is None:
            if key in ("A", "B", "C"):
                raise ModelFileError(path, f"missing required variable {key!r}")
            continue
        if key == "E" and arr.size == 0:
            continue  # no disturbance inputs
        stacks[key] = arr
    return stacks


def _requested_axis(path: str, raw: Raw, stack_axis: StackAxis) -> str | None:
    """The stack order asked for by the argument, else by the file's ``stack_axis``, else None."""
    requested: str | None = None if stack_axis == "auto" else stack_axis
    if requested is not None and requested not in _AXES:
        raise ValueError(f"stack_axis={stack_axis!r}; expected 'auto', 'first' or 'last'")
    if requested is None:
        in_file = _single_text(path, raw, "stack_axis")
        if in_file is not None and in_file not in _AXES:
            raise ModelFileError(path, f"variable 'stack_axis' is {in_file!r} but should be 'first' or 'last'")
        requested = in_file
    return requested


def _axis_names(path: str, names: list[str]) -> list[str]:
    if not names:
        raise ModelFileError(path, "variable 'parameter_names' is empty: at least one axis is needed")
    for name in names:
        if not _IDENT.fullmatch(name) or name in _RESERVED:
            raise ModelFileError(path, f"axis name {name!r} in 'parameter_names' should be an identifier (a letter, "
                                       "then letters, digits, '_') and not one of the file's variable names "
                                       f"{sorted(_RESERVED)}")
    if len(set(names)) != len(names):
        raise ModelFileError(path, f"variable 'parameter_names' repeats an axis: {names}")
    return names


def _axis_values(path: str, raw: Raw, name: str) -> NDArray[np.float64]:
    arr = _numeric(path, raw, name)
    if arr is None:
        raise ModelFileError(path, f"missing variable {name!r}: the values of the axis named in 'parameter_names'")
    vals = _vector(path, name, arr)
    if vals.size == 0:
        raise ModelFileError(path, f"axis variable {name!r} is empty: at least one grid point is needed")
    bad = np.flatnonzero(~np.isfinite(vals))
    if bad.size:
        raise ModelFileError(path, f"axis variable {name!r} has a non-finite value {vals[bad[0]]} at index "
                                   f"{int(bad[0])}")
    steps = np.diff(vals)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ModelFileError(path, f"axis variable {name!r} is not strictly increasing: index {k + 1} "
                                   f"({float(vals[k + 1])!r}) does not exceed index {k} ({float(vals[k])!r}); "
                                   "the grid must be rectilinear with increasing axes")
    return vals


def _grid_stack(arr: NDArray[np.float64], axis: str, shape: tuple[int, ...]) -> NDArray[np.float64] | None:
    """A stack read in ``axis`` order as ``(p1, ..., pk, rows, cols)``, or None if its dimensions do not fit."""
    k = len(shape)
    if axis == "first":
        return arr if arr.ndim == k + 2 and arr.shape[:k] == shape else None
    if arr.ndim < 2 or arr.ndim > k + 2:
        return None
    full = arr.reshape(*arr.shape, *([1] * (k + 2 - arr.ndim)))  # MATLAB drops trailing singletons
    return np.moveaxis(full, (0, 1), (-2, -1)) if full.shape[2:] == shape else None


def _assemble_nd(path: str, raw: Raw, axis_names: list[str], stack_axis: StackAxis, default_axis: str,
                 default_base: int) -> ModelSet:
    names = _axis_names(path, axis_names)
    axes = {name: _axis_values(path, raw, name) for name in names}
    shape = tuple(v.size for v in axes.values())
    stacks = _stacks(path, raw)
    requested = _requested_axis(path, raw, stack_axis)
    orders = [requested] if requested is not None else list(_AXES)
    fits = [ax for ax in orders if all(_grid_stack(v, ax, shape) is not None for v in stacks.values())]
    if not fits:
        how = f"with the {_AXIS_TEXT[requested]}" if requested is not None else "in either stack order"
        raise ModelFileError(path, f"the stacks do not fit the grid {' x '.join(map(str, shape))} of the axes "
                                   f"{names} {how} (shapes: {_shapes(stacks)}); expected e.g. A "
                                   f"({', '.join(map(str, shape))}, n, n) or (n, n, {', '.join(map(str, shape))})")
    axis = fits[0] if len(fits) == 1 else default_axis
    p = math.prod(shape)
    canon: dict[str, NDArray[np.float64]] = {}
    for key, arr in stacks.items():
        g = _grid_stack(arr, axis, shape)
        assert g is not None
        canon[key] = np.ascontiguousarray(g.reshape(p, *g.shape[len(shape):]))
    problem = _problem(canon, set(), p, "first")
    if problem is not None:
        raise ModelFileError(path, f"{problem} (reading stacks with the {_AXIS_TEXT[axis]}; "
                                   f"shapes: {_shapes(stacks)})")
    grid = ParameterGrid(axes)
    for key, arr in canon.items():
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            i, r, c = (int(v) for v in bad[0])
            raise ModelFileError(path, f"{key} at {grid.describe(i)} has a non-finite entry {arr[i, r, c]} at row "
                                       f"{r}, column {c} (0-based); {len(bad)} such entries")
    signal_names = _signal_names(path, raw, canon)
    rigid = _rigid(path, raw, canon["A"].shape[1], _index_base(path, raw, default_base))
    full = {key: arr.reshape(*shape, *arr.shape[1:]) for key, arr in canon.items()}
    try:
        return ModelSet.from_grid_arrays(
            grid, full["A"], full["B"], full["C"], full.get("D"), full.get("E"), rigid_states=rigid,
            state_names=signal_names["state_names"], input_names=signal_names["input_names"],
            disturbance_names=signal_names["disturbance_names"], output_names=signal_names["output_names"])
    except LpvError as exc:
        raise ModelFileError(path, f"inconsistent model set: {exc}") from None


def _assemble(path: str, raw: Raw, stack_axis: StackAxis, default_axis: str, default_base: int) -> ModelSet:
    axis_names = _text(path, raw, "parameter_names")
    if axis_names is not None:
        return _assemble_nd(path, raw, axis_names, stack_axis, default_axis, default_base)
    mach = _parameter(path, raw)
    p = mach.size
    pname = _single_text(path, raw, "parameter_name") or "mach"
    stacks: dict[str, NDArray[np.float64]] = {}
    fixed: set[str] = set()
    for key, arr in _stacks(path, raw).items():
        stacks[key], is_fixed = _as_stack(path, key, arr, p)
        if is_fixed:
            fixed.add(key)
    requested = _requested_axis(path, raw, stack_axis)
    axis = _choose_axis(path, stacks, fixed, p, requested, default_axis)
    canon = {k: np.ascontiguousarray(_canonical(v, axis, k in fixed)) for k, v in stacks.items()}
    for key, arr in canon.items():
        _check_finite(path, key, arr, mach, pname)
    names = _signal_names(path, raw, canon)
    rigid = _rigid(path, raw, canon["A"].shape[1], _index_base(path, raw, default_base))
    try:
        return ModelSet.from_arrays(mach, canon["A"], canon["B"], canon["C"], canon.get("D"), canon.get("E"),
                                    rigid_states=rigid, parameter_name=pname, **names)
    except LpvError as exc:
        raise ModelFileError(path, f"inconsistent model set: {exc}") from None


def _raw_variables(path: str) -> Raw:
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".npz", ".mat"):
        check_readable(path)
        raise ModelFileError(path, f"unsupported model-set file type {suffix or '(no suffix)'!r}: "
                                   "expected .npz or .mat")
    if suffix == ".npz":
        return _npz_variables(path)
    raw = read_mat(path, VARIABLES)
    axes = raw.get("parameter_names")
    if isinstance(axes, list):  # an N-D set: its axes are variables of their own names
        return {**read_mat(path, [a for a in axes if a not in VARIABLES]), **raw}
    return raw


def load_model_set(path: str | os.PathLike[str], *, stack_axis: StackAxis = "auto") -> ModelSet:
    """Load a model set from an ``.npz`` or ``.mat`` (v5/v7 or v7.3) file.

    Parameters
    ----------
    path : str or path-like
        The file; the suffix (``.npz`` or ``.mat``) selects the format, and a
        ``.mat`` file's header tells v5/v7 from v7.3 (HDF5).
    stack_axis : {"auto", "first", "last"}, keyword-only
        Where the grid index is in the stacked arrays; ``"auto"`` (default)
        applies the rules of the module documentation.

    Returns
    -------
    ModelSet

    Raises
    ------
    ModelFileError
        If the file is missing, of an unknown type, not an archive/MAT-file,
        truncated or corrupt, lacks a required variable, has arrays of wrong
        dimensions, stacks whose model counts disagree with ``mach``, non-finite
        values (the message names the array and grid point), a ``mach`` that
        is not strictly increasing, object arrays, or bad names/indices.
    ValueError
        If ``stack_axis`` is not one of the allowed values.
    """
    name = os.fspath(path)
    raw = _raw_variables(name)
    if name.lower().endswith(".npz"):
        return _assemble(name, raw, stack_axis, "first", 0)
    return _assemble(name, raw, stack_axis, "last", 1)


def load_stations(path: str | os.PathLike[str]) -> dict[str, float]:
    """The sensor stations of a model-set file: name -> spanwise position from the root (m).

    Empty when the file has neither ``station_names`` nor ``station_positions``.

    Raises
    ------
    ModelFileError
        If the file cannot be read, or only one of the two variables is present, their lengths
        differ, a name repeats or is empty, or a position is not a finite number >= 0.
    """
    name = os.fspath(path)
    raw = _raw_variables(name)
    names = _text(name, raw, "station_names")
    pos = _numeric(name, raw, "station_positions")
    if names is None and pos is None:
        return {}
    if names is None or pos is None:
        have, lack = ("station_names", "station_positions") if pos is None else ("station_positions", "station_names")
        raise ModelFileError(name, f"variable {have!r} is present but {lack!r} is not: give both or neither")
    values = _vector(name, "station_positions", pos)
    if len(values) != len(names):
        raise ModelFileError(name, f"{len(names)} station names but {len(values)} station positions")
    if len(set(names)) != len(names) or not all(names):
        raise ModelFileError(name, f"station names must be distinct and non-empty, got {names}")
    bad = [f"{n}={v!r}" for n, v in zip(names, values.tolist(), strict=True) if not (math.isfinite(v) and v >= 0)]
    if bad:
        raise ModelFileError(name, "station positions must be finite numbers >= 0 (m from the root): "
                                   + ", ".join(bad))
    return dict(zip(names, values.tolist(), strict=True))


def load_mode_names(path: str | os.PathLike[str]) -> tuple[str, ...]:
    """The ``mode_names`` of a model-set file (empty when absent).

    ``mode_names[j]`` names the ``j``-th aeroelastic mode of the file's first model in the order
    of :func:`~lpv_model_server.modal.modal_form` (increasing natural frequency, the rigid-body
    partition excluded): ``"bending 1"``, ``"torsion 1"``, ``"lag 3 of torsion 1"``, ...

    Raises
    ------
    ModelFileError
        If the file cannot be read, the variable is not text, a name is empty, repeated or longer
        than 64 characters, or the number of names is not the number of aeroelastic modes of the
        first model (or that model has no modal form).
    """
    name = os.fspath(path)
    names = _text(name, _raw_variables(name), "mode_names")
    if names is None:
        return ()
    _check_names(name, "mode_names", names)
    n_modes = _mode_count(name, "mode_names")[1]
    if len(names) != n_modes:
        raise ModelFileError(name, f"{len(names)} mode names but the first model has {n_modes} aeroelastic modes")
    return tuple(names)


def _check_names(path: str, key: str, names: Sequence[str]) -> None:
    from ..errors import InvalidValueError
    from ..mode_names import check_mode_names

    try:
        check_mode_names(names, what=f"variable {key!r}")
    except InvalidValueError as exc:
        raise ModelFileError(path, str(exc)) from None


def _mode_count(path: str, key: str) -> tuple[int, int]:
    """The number of models of the file and of aeroelastic modes of its first model (to check ``key``)."""
    from ..errors import ModalFormError
    from ..modal import modal_form

    models = load_model_set(path)
    try:
        return len(models), modal_form(models[0], rigid_states=models.rigid_states).n_modes
    except ModalFormError as exc:
        raise ModelFileError(path, f"variable {key!r} cannot be checked: the first model has no modal form "
                                   f"({exc})") from None


def load_point_mode_names(path: str | os.PathLike[str]) -> tuple[tuple[str, ...], ...]:
    """The mode names of every model of a model-set file, each point's in its own modal-form order.

    Returns
    -------
    tuple of tuple of str
        ``p`` rows of ``m`` names (from ``point_mode_names``, points in flat C order); one row
        (:func:`load_mode_names`) when the file names the first model's modes only; empty when
        it has no names.  This is what :func:`~lpv_model_server.pipeline.build_grid` takes as
        ``mode_names``.

    Raises
    ------
    ModelFileError
        As :func:`load_mode_names`, and if ``point_mode_names`` does not hold ``p * m`` text
        entries, a point's names are not distinct, or the first point's names differ from
        ``mode_names``.
    """
    name = os.fspath(path)
    flat = _text(name, _raw_variables(name), "point_mode_names")
    first = load_mode_names(name)
    if flat is None:
        return (first,) if first else ()
    p, m = _mode_count(name, "point_mode_names")
    if len(flat) != p * m:
        raise ModelFileError(name, f"variable 'point_mode_names' holds {len(flat)} names but the file has {p} models "
                                   f"of {m} aeroelastic modes ({p * m} names, point by point)")
    rows = tuple(tuple(flat[i * m:(i + 1) * m]) for i in range(p))
    for i, row in enumerate(rows):
        _check_names(name, f"point_mode_names (model {i})", row)
    if first and rows[0] != first:
        raise ModelFileError(name, "the first model's 'point_mode_names' differ from its 'mode_names'")
    return rows


def load_flutter_points(path: str | os.PathLike[str]) -> dict[float, FlutterPoint]:
    """The flutter points of a model-set file: altitude (m) -> :class:`FlutterPoint`.

    Empty when the file has none of ``flutter_altitude``, ``pk_flutter_mach`` and
    ``ss_flutter_mach`` (``lpv-grid generate`` writes them for sets over several altitudes).

    Raises
    ------
    ModelFileError
        If only some of the three are present, their lengths differ, an altitude is not finite or
        they are not strictly increasing, or a Mach number is neither NaN nor a finite number > 0.
    """
    name = os.fspath(path)
    raw = _raw_variables(name)
    found = {k: _numeric(name, raw, k) for k in _FLUTTER}
    have = [k for k, v in found.items() if v is not None]
    if not have:
        return {}
    if len(have) != len(_FLUTTER):
        raise ModelFileError(name, f"variables {have} are present but not {[k for k in _FLUTTER if k not in have]}: "
                                   "give all three or none")
    h, pk, ss = (_vector(name, k, v) for k, v in found.items() if v is not None)
    if not h.size == pk.size == ss.size or h.size == 0:
        raise ModelFileError(name, f"{h.size} flutter altitudes but {pk.size} p-k and {ss.size} state-space flutter "
                                   "Mach numbers")
    if not np.all(np.isfinite(h)) or np.any(np.diff(h) <= 0):
        raise ModelFileError(name, f"'flutter_altitude' must be finite and strictly increasing, got {h.tolist()}")
    for key, mf in (("pk_flutter_mach", pk), ("ss_flutter_mach", ss)):
        if np.any(~np.isnan(mf) & ~(np.isfinite(mf) & (mf > 0))):
            raise ModelFileError(name, f"{key!r} must hold finite numbers > 0 or NaN (none), got {mf.tolist()}")

    def mach(v: float) -> float | None:
        return None if math.isnan(v) else v

    return {float(a): FlutterPoint(mach(u), mach(v)) for a, u, v in zip(h.tolist(), pk.tolist(), ss.tolist(),
                                                                       strict=True)}


# ------------------------------------------------------------------------------------- writing
def _variables(model_set: ModelSet, axis: str, matlab: bool, stations: Mapping[str, float] | None = None,
               mode_names: Sequence[str] = (), point_mode_names: Sequence[Sequence[str]] = (),
               flutter: Mapping[float, FlutterPoint] | None = None) -> dict[str, MatOutput]:
    m0 = model_set[0]
    out: dict[str, MatOutput] = {}
    keys = ("A", "B", "C", "D", "E") if m0.n_disturbances else ("A", "B", "C", "D")
    grid = model_set.grid
    nd = grid.ndim > 1
    for key in keys:
        arr = model_set.stacked(key.lower())
        out[key] = np.ascontiguousarray(np.moveaxis(arr, (-2, -1), (0, 1)) if axis == "last" else arr)
    if nd:
        for name in grid.names:
            if not _IDENT.fullmatch(name) or name in _RESERVED:
                raise ValueError(f"axis name {name!r} cannot be stored: it should be an identifier and not one of "
                                 f"{sorted(_RESERVED)}")
        out["parameter_names"] = list(grid.names)
        for name, vals in zip(grid.names, grid.values, strict=True):
            out[name] = vals.reshape(1, -1) if matlab else vals.copy()
    else:
        out["mach"] = model_set.parameter.reshape(1, -1) if matlab else model_set.parameter.copy()
    names = {"state_names": m0.state_names, "input_names": m0.input_names,
             "disturbance_names": m0.disturbance_names, "output_names": m0.output_names}
    for key, value in names.items():
        if value:
            out[key] = list(value)
    if model_set.rigid_states:
        rigid = np.array(model_set.rigid_states, dtype=np.int64)
        out["rigid_states"] = (rigid + 1).astype(np.float64).reshape(1, -1) if matlab else rigid
    out["stack_axis"] = axis
    if not nd:
        out["parameter_name"] = model_set.parameter_name
    if stations:
        pos = np.array([float(v) for v in stations.values()], dtype=np.float64)
        if not np.all(np.isfinite(pos) & (pos >= 0)) or not all(stations):
            raise ValueError(f"station positions must be finite numbers >= 0 under non-empty names: {dict(stations)}")
        out["station_names"] = list(stations)
        out["station_positions"] = pos.reshape(1, -1) if matlab else pos
    if mode_names:
        if len(set(mode_names)) != len(mode_names) or not all(mode_names):
            raise ValueError(f"mode names must be distinct and non-empty: {list(mode_names)}")
        out["mode_names"] = list(mode_names)
    if point_mode_names:
        if len(point_mode_names) != len(model_set) or len({len(r) for r in point_mode_names}) != 1:
            raise ValueError(f"point_mode_names should have one row of m names per model ({len(model_set)} rows)")
        out["point_mode_names"] = [n for row in point_mode_names for n in row]
    if flutter:
        alts = sorted(flutter)
        columns: dict[str, list[float | None]] = {
            "flutter_altitude": [float(a) for a in alts], "pk_flutter_mach": [flutter[a].pk_mach for a in alts],
            "ss_flutter_mach": [flutter[a].state_space_mach for a in alts]}
        for col_name, col_values in columns.items():
            col = np.array([np.nan if v is None else v for v in col_values], dtype=np.float64)
            out[col_name] = col.reshape(1, -1) if matlab else col
    return out


def _npz_arrays(variables: Mapping[str, MatOutput]) -> dict[str, NDArray[Any]]:
    out: dict[str, NDArray[Any]] = {}
    for key, value in variables.items():
        if isinstance(value, str):
            out[key] = np.array(value, dtype=np.str_)
        elif isinstance(value, list):
            out[key] = np.array(value, dtype=np.str_)
        else:
            out[key] = value
    return out


def save_model_set(model_set: ModelSet, path: str | os.PathLike[str], *,
                   stack_axis: Literal["first", "last"] | None = None,
                   mat_version: Literal["5", "7.3"] = "5", stations: Mapping[str, float] | None = None,
                   mode_names: Sequence[str] = (), point_mode_names: Sequence[Sequence[str]] = (),
                   flutter: Mapping[float, FlutterPoint] | None = None) -> None:
    """Write a model set as ``.npz`` or MATLAB ``.mat`` (chosen by the suffix), atomically.

    Parameters
    ----------
    model_set : ModelSet
        The models.
    path : str or path-like
        Destination ending in ``.npz`` or ``.mat``.  Written under a
        temporary name and renamed, so a failed write leaves no partial file.
    stack_axis : {"first", "last"}, optional
        Stack order; default ``"first"`` ``(p, rows, cols)`` for ``.npz``,
        ``"last"`` ``(rows, cols, p)`` (MATLAB's) for ``.mat``.  Always recorded
        in the file as the ``stack_axis`` variable.
    mat_version : {"5", "7.3"}, keyword-only
        MAT-file version for ``.mat``: v5 (readable by MATLAB, Octave and
        scipy) or v7.3 (HDF5).
    stations : mapping of str to float, keyword-only
        Sensor stations, name -> spanwise position from the root (m), written as
        ``station_names`` and ``station_positions`` (read back by :func:`load_stations`).
    mode_names : sequence of str, keyword-only
        Names of the first model's aeroelastic modes in modal-form order, written as
        ``mode_names`` (read back and checked by :func:`load_mode_names`).
    point_mode_names : sequence of sequence of str, keyword-only
        The names of every model's modes (one row per model, flat order, each in its own
        modal-form order), written as ``point_mode_names`` (:func:`load_point_mode_names`).
    flutter : mapping of float to FlutterPoint, keyword-only
        Altitude (m) -> the flutter onsets there, written as ``flutter_altitude``,
        ``pk_flutter_mach`` and ``ss_flutter_mach`` (:func:`load_flutter_points`).

    Notes
    -----
    All arrays are written as float64, bit for bit; ``E`` and
    ``disturbance_names`` only when ``nw > 0``.  In ``.mat`` files
    ``rigid_states`` is 1-based and ``mach`` a row vector.

    Raises
    ------
    ModelFileError
        If the suffix is unsupported or the file cannot be written.
    ValueError
        For an invalid ``stack_axis`` or ``mat_version``.
    """
    if not isinstance(model_set, ModelSet):
        raise TypeError(f"expected a ModelSet, got {type(model_set).__name__}")
    name = os.fspath(path)
    suffix = os.path.splitext(name)[1].lower()
    if suffix not in (".npz", ".mat"):
        raise ModelFileError(name, f"unsupported model-set file type {suffix or '(no suffix)'!r}: "
                                   "expected .npz or .mat")
    axis = stack_axis or ("first" if suffix == ".npz" else "last")
    if axis not in _AXES:
        raise ValueError(f"stack_axis={stack_axis!r}; expected 'first' or 'last'")
    if mat_version not in ("5", "7.3"):
        raise ValueError(f"mat_version={mat_version!r}; expected '5' or '7.3'")
    variables = _variables(model_set, axis, matlab=suffix == ".mat", stations=stations, mode_names=mode_names,
                           point_mode_names=point_mode_names, flutter=flutter)
    try:
        with atomic_output(name) as tmp:
            if suffix == ".npz":
                with open(tmp, "wb") as fh:
                    write_npz(fh, _npz_arrays(variables))
            elif mat_version == "5":
                with open(tmp, "wb") as fh:
                    write_mat_v5(fh, variables)
            else:
                write_mat_v73(tmp, variables)
    except ModelFileError:
        raise
    except OSError as exc:
        raise ModelFileError(name, f"cannot write: {exc}") from None
