"""The reduced grid file: a versioned, checksummed, pickle-free ``.npz`` archive.

Layout (schema version 1)
-------------------------
================== ============== ==========================================================
key                dtype, shape   content
================== ============== ==========================================================
``schema_version`` int64, ()      1
``checksum``       unicode, ()    SHA-256 (hex) of every other member, see below
``metadata``       unicode, ()    canonical JSON: ``parameter_name``, ``rigid_states``,
                                  ``state_names``, ``input_names``, ``disturbance_names``,
                                  ``output_names``, ``modes`` (list of ``{"name",
                                  "aligned_index", "size", "rigid"}`` in state order),
                                  ``provenance`` (the caller's dict, verbatim) and, only
                                  when the grid has them, ``mode_names`` (see below)
``parameter``      float64, (q,)  retained parameter values, strictly increasing
``A``              float64,       (q, n, n)
``B``              float64,       (q, n, nu)
``C``              float64,       (q, ny, n)
``D``              float64,       (q, ny, nu)
``E``              float64,       (q, n, nw), ``nw`` may be 0
================== ============== ==========================================================

Layout (schema version 2: grids of ``k > 1`` axes)
------------------------------------------------
As version 1, except: ``schema_version`` is 2; the metadata has ``parameter_names`` (the ``k``
axis names, in order) instead of ``parameter_name``; instead of ``parameter`` the retained
values of axis ``a`` are ``axis_<a>`` (float64, ``(q_a,)``, strictly increasing); and the
matrices carry the grid dimensions first, ``A (q1, ..., qk, n, n)`` and so on, in the C order
of :mod:`lpv_model_server.parameter_grid`.  A 1-D grid is always written as version 1, so its
file (and its :func:`grid_id`) is the same as before N-D grids existed.

Mode names (optional, both versions)
------------------------------------
``mode_names`` in the metadata: the physical names of the aeroelastic modes (the non-rigid
entries of ``modes``, in that order), e.g. ``"torsion 1"``, when the source set named its modes
(:attr:`~lpv_model_server.schedule.LpvGrid.mode_names`).  It is written only then: a grid
without names has exactly the file (and :func:`grid_id`) it had before names existed, and its
modes are labelled ``"mode k (w rad/s)"`` on loading
(:attr:`~lpv_model_server.schedule.LpvGrid.mode_labels`, computed from the file's first model).
Readers that predate the entry ignore it (the metadata's other fields are unchanged).

The checksum is :func:`~lpv_model_server.io.hashing.canonical_digest` with
domain ``"lpv_model_server.grid"`` over all members except ``checksum``: name,
dtype, shape and bytes of each, in name order.  The file is a pure function of
the grid (fixed zip time stamps, sorted JSON keys, no dates added), so equal
grids give byte-identical files and the same :func:`grid_id`; the caller puts
a date in the provenance if it wants one.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LpvError, ModelFileError
from ..model import ModelSet
from ..parameter_grid import ParameterGrid
from ..schedule import LpvGrid, ModeDescriptor
from .atomic import atomic_output
from .hashing import canonical_digest, canonical_json
from .npz_container import read_npz, write_npz

__all__ = ["SCHEMA_VERSION", "SCHEMA_VERSION_ND", "grid_id", "load_grid", "save_grid"]

SCHEMA_VERSION = 1
#: Schema version of grids with several axes (see the module documentation).
SCHEMA_VERSION_ND = 2
_DOMAIN = "lpv_model_server.grid"
_MATRICES = ("A", "B", "C", "D", "E")
_KEYS = ("schema_version", "checksum", "metadata", "parameter", *_MATRICES)
_META_FIELDS: dict[str, type] = {
    "parameter_name": str, "rigid_states": list, "state_names": list, "input_names": list,
    "disturbance_names": list, "output_names": list, "modes": list, "provenance": dict,
}
_META_FIELDS_ND: dict[str, type] = {**{k: v for k, v in _META_FIELDS.items() if k != "parameter_name"},
                                    "parameter_names": list}
_HEX64 = re.compile(r"[0-9a-f]{64}")


def _metadata(grid: LpvGrid) -> dict[str, Any]:
    ms = grid.models
    m0 = ms[0]
    axes: dict[str, Any] = ({"parameter_name": ms.parameter_name} if ms.grid.ndim == 1
                            else {"parameter_names": list(ms.grid.names)})
    return {
        **axes,
        "rigid_states": [int(k) for k in ms.rigid_states],
        "state_names": list(m0.state_names),
        "input_names": list(m0.input_names),
        "disturbance_names": list(m0.disturbance_names),
        "output_names": list(m0.output_names),
        "modes": [{"name": str(m.name), "aligned_index": int(m.aligned_index), "size": int(m.size),
                   "rigid": bool(m.rigid)} for m in grid.modes],
        "provenance": grid.provenance,
        **({"mode_names": list(grid.mode_names)} if grid.mode_names else {}),
    }


def _payload(grid: LpvGrid) -> dict[str, NDArray[Any]]:
    if not isinstance(grid, LpvGrid):
        raise TypeError(f"expected an LpvGrid, got {type(grid).__name__}")
    ms = grid.models
    meta = canonical_json(_metadata(grid), what="grid metadata (modes, names, provenance)")
    if ms.grid.ndim == 1:
        return {
            "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
            "metadata": np.array(meta, dtype=np.str_),
            "parameter": np.ascontiguousarray(ms.parameter, dtype=np.float64),
            "A": ms.a, "B": ms.b, "C": ms.c, "D": ms.d, "E": ms.e,
        }
    return {
        "schema_version": np.array(SCHEMA_VERSION_ND, dtype=np.int64),
        "metadata": np.array(meta, dtype=np.str_),
        **{f"axis_{a}": np.ascontiguousarray(v, dtype=np.float64) for a, v in enumerate(ms.grid.values)},
        **{k: np.ascontiguousarray(ms.stacked(k.lower())) for k in _MATRICES},
    }


def _checksum(payload: Mapping[str, NDArray[Any]]) -> str:
    return canonical_digest(_DOMAIN, {k: v for k, v in payload.items() if k != "checksum"})


def grid_id(grid: LpvGrid) -> str:
    """The grid's identity: the SHA-256 checksum (hex) its grid file carries.

    Equal grids (same arrays, names, modes and provenance) have equal ids,
    and ``grid_id(load_grid(f))`` equals the checksum stored in ``f``.

    Raises
    ------
    InvalidValueError
        If the provenance is not JSON-compatible.
    """
    return _checksum(_payload(grid))


def _write_payload(path: str, arrays: Mapping[str, NDArray[Any]]) -> None:
    with open(path, "wb") as fh:
        write_npz(fh, arrays)


def save_grid(grid: LpvGrid, path: str | os.PathLike[str]) -> str:
    """Write a grid file atomically and return its id (the checksum).

    The data are written to a temporary file in the destination directory,
    flushed with ``fsync`` and renamed over ``path``; on any failure the
    temporary file is removed and an existing file at ``path`` is untouched.

    Parameters
    ----------
    grid : LpvGrid
        The reduced grid; its provenance must be JSON-compatible.
    path : str or path-like
        Destination (conventionally ``.npz``).

    Returns
    -------
    str
        :func:`grid_id` of ``grid``.

    Raises
    ------
    InvalidValueError
        If the provenance cannot be stored as JSON.
    ModelFileError
        If the file cannot be written.
    """
    name = os.fspath(path)
    payload = _payload(grid)
    digest = _checksum(payload)
    arrays = {"schema_version": payload["schema_version"], "checksum": np.array(digest, dtype=np.str_),
              **{k: v for k, v in payload.items() if k != "schema_version"}}
    try:
        with atomic_output(name) as tmp:
            _write_payload(tmp, arrays)
    except ModelFileError:
        raise
    except OSError as exc:
        raise ModelFileError(name, f"cannot write the grid file: {exc}") from None
    return digest


# ------------------------------------------------------------------------------------- loading
def _scalar_text(path: str, arrays: Mapping[str, NDArray[Any]], key: str) -> str:
    arr = arrays[key]
    if arr.dtype.kind != "U" or arr.shape != ():
        raise ModelFileError(path, f"key {key!r} should be a unicode scalar but has dtype {arr.dtype} "
                                   f"and shape {arr.shape}")
    return str(arr[()])


def _schema_version(path: str, arrays: Mapping[str, NDArray[Any]]) -> int:
    if "schema_version" not in arrays:
        raise ModelFileError(path, f"missing key 'schema_version': not an lpv_model_server grid file "
                                   f"(keys found: {sorted(arrays)})")
    arr = arrays["schema_version"]
    if arr.dtype.kind not in "iu" or arr.size != 1:
        raise ModelFileError(path, f"key 'schema_version' should be one integer but has dtype {arr.dtype} "
                                   f"and shape {arr.shape}")
    version = int(arr.reshape(-1)[0])
    if version not in (SCHEMA_VERSION, SCHEMA_VERSION_ND):
        raise ModelFileError(path, f"grid file schema version {version} is not supported: this version of "
                                   f"lpv_model_server reads schema version {SCHEMA_VERSION} (one axis) and "
                                   f"schema version {SCHEMA_VERSION_ND} (several axes)")
    return version


def _parse_metadata(path: str, text: str, fields: Mapping[str, type] = _META_FIELDS) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(path, f"metadata is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ModelFileError(path, f"metadata should be a JSON object, found {type(meta).__name__}")
    missing = [k for k in fields if k not in meta]
    if missing:
        raise ModelFileError(path, f"metadata lacks field(s) {missing}")
    for key, kind in fields.items():
        if not isinstance(meta[key], kind):
            raise ModelFileError(path, f"metadata field {key!r} should be a JSON "
                                       f"{'object' if kind is dict else 'array' if kind is list else 'string'}, "
                                       f"found {type(meta[key]).__name__}")
    for key in ("state_names", "input_names", "disturbance_names", "output_names", "parameter_names"):
        if not all(isinstance(s, str) for s in meta.get(key, [])):
            raise ModelFileError(path, f"metadata field {key!r} should hold strings only")
    if not all(isinstance(k, int) and not isinstance(k, bool) for k in meta["rigid_states"]):
        raise ModelFileError(path, "metadata field 'rigid_states' should hold integers only")
    return meta


def _mode_names(path: str, meta: Mapping[str, Any]) -> tuple[str, ...]:
    """The optional metadata entry ``mode_names`` (empty when absent)."""
    names = meta.get("mode_names", [])
    if not isinstance(names, list) or (not names and "mode_names" in meta) \
            or not all(isinstance(n, str) for n in names):
        raise ModelFileError(path, f"metadata field 'mode_names' should be a non-empty JSON array of strings, "
                                   f"found {names!r}")
    return tuple(names)


def _modes(path: str, entries: list[Any]) -> tuple[ModeDescriptor, ...]:
    modes = []
    for k, entry in enumerate(entries):
        ok = (isinstance(entry, dict) and set(entry) == {"name", "aligned_index", "size", "rigid"}
              and isinstance(entry["name"], str) and isinstance(entry["rigid"], bool)
              and all(isinstance(entry[f], int) and not isinstance(entry[f], bool) for f in ("aligned_index", "size"))
              and entry["size"] > 0)
        if not ok:
            raise ModelFileError(path, f"metadata 'modes' entry {k} is malformed: {entry!r} (expected "
                                       "{'name': str, 'aligned_index': int, 'size': int > 0, 'rigid': bool})")
        modes.append(ModeDescriptor(entry["name"], entry["aligned_index"], entry["size"], entry["rigid"]))
    return tuple(modes)


def _float_array(path: str, arrays: Mapping[str, NDArray[Any]], key: str, ndim: int) -> NDArray[np.float64]:
    arr = arrays[key]
    if arr.dtype.kind != "f":
        raise ModelFileError(path, f"array {key!r} has dtype {arr.dtype} but should be float64")
    if arr.ndim != ndim:
        raise ModelFileError(path, f"wrong shape: array {key!r} has shape {arr.shape} but should be {ndim}-D")
    return np.asarray(arr, dtype=np.float64)


def _check_shapes(path: str, q: int, mats: Mapping[str, NDArray[np.float64]], meta: Mapping[str, Any]) -> None:
    if q == 0:
        raise ModelFileError(path, "wrong shape: 'parameter' is empty (no retained points)")
    a = mats["A"]
    n = a.shape[1]
    if a.shape != (q, n, n) or n == 0:
        raise ModelFileError(path, f"wrong shape: A has shape {a.shape} but should be (q, n, n) with q = {q} "
                                   "retained points and n > 0")
    nu, ny, nw = len(meta["input_names"]), len(meta["output_names"]), len(meta["disturbance_names"])
    want = {"B": (q, n, nu), "C": (q, ny, n), "D": (q, ny, nu), "E": (q, n, nw)}
    for key, shape in want.items():
        if mats[key].shape != shape:
            raise ModelFileError(path, f"wrong shape: {key} has shape {mats[key].shape} but should be {shape} "
                                       f"(q = {q}, n = {n}, nu = {nu}, ny = {ny}, nw = {nw} from the names)")
    if len(meta["state_names"]) != n:
        raise ModelFileError(path, f"wrong shape: {len(meta['state_names'])} state names for n = {n} states")


def load_grid(path: str | os.PathLike[str]) -> LpvGrid:
    """Load and verify a grid file written by :func:`save_grid`.

    Checks, in order: the file exists and is a zip archive; it is complete;
    no member needs unpickling; ``schema_version`` is present and equal to
    :data:`SCHEMA_VERSION` (one axis) or :data:`SCHEMA_VERSION_ND` (several axes); all keys of
    that version are present and no others; the checksum
    matches the content; the metadata are valid; the arrays have consistent
    shapes and finite values; the parameter is strictly increasing.

    Parameters
    ----------
    path : str or path-like
        The grid file.

    Returns
    -------
    LpvGrid

    Raises
    ------
    ModelFileError
        On any of the defects above; the message names the file and the problem.
    """
    name = os.fspath(path)
    arrays = read_npz(name, kind="a grid file (.npz)")
    version = _schema_version(name, arrays)
    keys = _KEYS if version == SCHEMA_VERSION else _keys_nd(name, arrays)
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ModelFileError(name, f"missing key(s) {missing} (keys found: {sorted(arrays)})")
    extra = sorted(set(arrays) - set(keys))
    if extra:
        raise ModelFileError(name, f"unexpected key(s) {extra} for schema version {version}")
    stored = _scalar_text(name, arrays, "checksum")
    if not _HEX64.fullmatch(stored):
        raise ModelFileError(name, f"checksum field is malformed ({stored[:80]!r}): expected 64 hex digits")
    actual = _checksum(arrays)
    if actual != stored:
        raise ModelFileError(name, f"checksum mismatch: the file records {stored} but its content hashes to "
                                   f"{actual}; the file was modified or corrupted")
    if version == SCHEMA_VERSION_ND:
        return _load_nd(name, arrays)
    meta = _parse_metadata(name, _scalar_text(name, arrays, "metadata"))
    modes = _modes(name, meta["modes"])
    par = _float_array(name, arrays, "parameter", 1)
    mats = {k: _float_array(name, arrays, k, 3) for k in _MATRICES}
    _check_shapes(name, par.shape[0], mats, meta)
    pname = meta["parameter_name"]
    bad = np.flatnonzero(~np.isfinite(par))
    if bad.size:
        raise ModelFileError(name, f"NaN or infinity inside: 'parameter' is {par[bad[0]]} at retained point "
                                   f"{int(bad[0])}")
    for key, arr in mats.items():
        nonfinite = np.argwhere(~np.isfinite(arr))
        if nonfinite.size:
            k, r, c = (int(v) for v in nonfinite[0])
            raise ModelFileError(name, f"NaN or infinity inside: {key} at retained point {k} ({pname} = "
                                       f"{float(par[k])!r}) has {arr[k, r, c]} at row {r}, column {c}")
    steps = np.diff(par)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ModelFileError(name, f"'parameter' is not strictly increasing at retained point {k + 1}")
    try:
        return LpvGrid.from_arrays(
            par, mats["A"], mats["B"], mats["C"], mats["D"], mats["E"], modes=modes,
            provenance=meta["provenance"], mode_names=_mode_names(name, meta), rigid_states=meta["rigid_states"],
            parameter_name=pname,
            state_names=meta["state_names"], input_names=meta["input_names"],
            disturbance_names=meta["disturbance_names"], output_names=meta["output_names"])
    except LpvError as exc:
        raise ModelFileError(name, f"inconsistent grid: {exc}") from None


def _keys_nd(path: str, arrays: Mapping[str, NDArray[Any]]) -> tuple[str, ...]:
    """The keys of a schema-2 file: those of version 1 with ``axis_0 ... axis_{k-1}`` for ``parameter``."""
    k = 0
    while f"axis_{k}" in arrays:
        k += 1
    if k < 2:
        raise ModelFileError(path, f"schema version {SCHEMA_VERSION_ND} needs at least two axis arrays axis_0, "
                                   f"axis_1 (found {k}; keys: {sorted(arrays)})")
    return ("schema_version", "checksum", "metadata", *(f"axis_{a}" for a in range(k)), *_MATRICES)


def _load_nd(path: str, arrays: Mapping[str, NDArray[Any]]) -> LpvGrid:
    """The rest of :func:`load_grid` for a schema-2 (several axes) file whose keys and checksum are verified."""
    meta = _parse_metadata(path, _scalar_text(path, arrays, "metadata"), _META_FIELDS_ND)
    modes = _modes(path, meta["modes"])
    names = meta["parameter_names"]
    k = sum(1 for key in arrays if key.startswith("axis_"))
    if len(names) != k or len(set(names)) != k:
        raise ModelFileError(path, f"metadata 'parameter_names' {names} should name the {k} axes, each once")
    axes: dict[str, NDArray[np.float64]] = {}
    for a, axis_name in enumerate(names):
        vals = _float_array(path, arrays, f"axis_{a}", 1)
        bad = np.flatnonzero(~np.isfinite(vals))
        if vals.size == 0 or bad.size:
            raise ModelFileError(path, f"axis {axis_name!r} (axis_{a}) is empty or has a non-finite value")
        if np.any(np.diff(vals) <= 0):
            j = int(np.argmax(np.diff(vals) <= 0))
            raise ModelFileError(path, f"axis {axis_name!r} (axis_{a}) is not strictly increasing at retained "
                                       f"index {j + 1}")
        axes[axis_name] = vals
    shape = tuple(v.size for v in axes.values())
    q = math.prod(shape)
    mats = {}
    for key in _MATRICES:
        arr = _float_array(path, arrays, key, k + 2)
        if arr.shape[:k] != shape:
            raise ModelFileError(path, f"wrong shape: {key} has shape {arr.shape} but its first {k} dimensions "
                                       f"should be the axes' sizes {shape}")
        mats[key] = arr.reshape(q, *arr.shape[k:])
    _check_shapes(path, q, mats, meta)
    try:
        grid = ParameterGrid(axes)
    except LpvError as exc:
        raise ModelFileError(path, f"inconsistent grid: {exc}") from None
    for key, arr in mats.items():
        nonfinite = np.argwhere(~np.isfinite(arr))
        if nonfinite.size:
            i, r, c = (int(v) for v in nonfinite[0])
            raise ModelFileError(path, f"NaN or infinity inside: {key} at retained {grid.describe(i)} has "
                                       f"{arr[i, r, c]} at row {r}, column {c}")
    try:
        ms = ModelSet.from_grid_arrays(
            grid, *(mats[key].reshape(*shape, *mats[key].shape[1:]) for key in ("A", "B", "C", "D", "E")),
            rigid_states=meta["rigid_states"], state_names=meta["state_names"], input_names=meta["input_names"],
            disturbance_names=meta["disturbance_names"], output_names=meta["output_names"])
        return LpvGrid(ms, modes, meta["provenance"], _mode_names(path, meta))
    except LpvError as exc:
        raise ModelFileError(path, f"inconsistent grid: {exc}") from None
