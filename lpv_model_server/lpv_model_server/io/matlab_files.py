"""MATLAB MAT-files: v5/v7 (via :mod:`scipy.io`) and v7.3 (HDF5, via :mod:`h5py`).

Variables are exchanged as

* numeric arrays in MATLAB's dimension order (an ``n x n x p`` MATLAB array
  is a NumPy array of shape ``(n, n, p)``), whatever the file format;
* text (a ``char`` array or a cell array of ``char`` vectors) as ``list[str]``.

MATLAB stores arrays column-major; in a v7.3 (HDF5) file a MATLAB array of
size ``d1 x d2 x ... x dk`` is therefore an HDF5 dataset of shape
``(dk, ..., d2, d1)``.  The reader transposes every dataset back and the
writer transposes every array, so files round-trip with MATLAB's ``load`` and
``save -v7.3``.  The v7.3 writer produces what MATLAB itself writes: a 512-byte
user block starting with the ``MATLAB 7.3 MAT-file`` header, ``MATLAB_class``
attributes on every dataset, ``char`` as UTF-16 code units
(``MATLAB_int_decode = 2``), cell arrays as object references into the
``#refs#`` group and empty arrays as their dimensions with ``MATLAB_empty = 1``.

Nothing here unpickles: MATLAB structs, objects (``string``, ``ss``, function
handles) and complex arrays are reported as unreadable with a reason, and only
refused when the caller actually needs that variable.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelFileError
from .npz_container import check_readable

# scipy.io and h5py are imported by the functions that use them: together 0.15 s that `lpv-grid --help`
# and the npz-only paths do not pay.
if TYPE_CHECKING:
    import h5py

__all__ = ["MatOutput", "MatValue", "Unreadable", "mat_format", "read_mat", "write_mat_v5", "write_mat_v73"]

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
USERBLOCK = 512
_NUMERIC_KINDS = "fiub"


@dataclass(frozen=True)
class Unreadable:
    """A variable that exists but cannot be used, with the reason (for messages)."""

    reason: str


MatValue = NDArray[Any] | list[str]
"""What a reader returns: a numeric array in MATLAB order, or text (one string per row or cell)."""

MatOutput = NDArray[Any] | str | list[str]
"""What a writer takes: a numeric array in MATLAB order, a ``str`` (``char``) or a ``list[str]`` (cell)."""


def mat_format(path: str) -> Literal["v5", "v7.3"]:
    """Tell a MAT v5/v7 file from a v7.3 (HDF5) file by its header.

    Raises
    ------
    ModelFileError
        If the file is missing, empty or neither kind of MAT-file.
    """
    size = check_readable(path)
    with open(path, "rb") as fh:
        head = fh.read(USERBLOCK + 8)
    if head[:8] == HDF5_MAGIC:
        return "v7.3"
    if len(head) >= 128 and head[126:128] in (b"IM", b"MI"):
        order = "<" if head[126:128] == b"IM" else ">"
        (version,) = struct.unpack(order + "H", head[124:126])
        if version == 0x0200:
            if head[USERBLOCK:USERBLOCK + 8] == HDF5_MAGIC:
                return "v7.3"
            raise ModelFileError(path, f"truncated or corrupt MAT v7.3 file: the header says v7.3 but no HDF5 "
                                       f"data follow it ({size} bytes)")
        if version == 0x0100:
            return "v5"
    if len(head) < 128 and head[:6] == b"MATLAB":
        raise ModelFileError(path, f"truncated MAT-file: only {size} bytes, shorter than the 128-byte header")
    raise ModelFileError(path, f"not a MAT-file: no MAT v5/v7 header and no HDF5 (v7.3) signature "
                               f"(starts with {head[:16]!r})")


# --------------------------------------------------------------------------------------------- v5
def _check_v5_complete(path: str) -> None:
    """Walk the top-level data elements; a file cut short fails here with a clear message."""
    with open(path, "rb") as fh:
        head = fh.read(128)
        order = "<" if head[126:128] == b"IM" else ">"
        fh.seek(0, 2)
        size = fh.tell()
        pos, k = 128, 0
        while pos < size:
            fh.seek(pos)
            tag = fh.read(8)
            if len(tag) < 8:
                raise ModelFileError(path, f"truncated MAT v5 file: data element {k} at byte {pos} has an "
                                           f"incomplete tag ({len(tag)} of 8 bytes)")
            mtype, nbytes = struct.unpack(order + "II", tag)
            if mtype >> 16:  # small data element: 4 bytes of data inside the tag
                pos, k = pos + 8, k + 1
                continue
            end = pos + 8 + nbytes
            if end > size:
                raise ModelFileError(path, f"truncated MAT v5 file: data element {k} at byte {pos} needs "
                                           f"{8 + nbytes} bytes but only {size - pos} remain")
            pos = end if mtype == 15 else pos + 8 + (nbytes + 7) // 8 * 8  # 15: miCOMPRESSED, unpadded
            k += 1


def _v5_text(value: NDArray[Any]) -> list[str]:
    if value.size == 0:
        return [""] if value.ndim <= 1 else []
    rows = [str(s) for s in value.ravel(order="F")]
    return rows if len(rows) == 1 else [r.rstrip(" ") for r in rows]


def _v5_value(value: object) -> MatValue | Unreadable:
    if not isinstance(value, np.ndarray):
        return Unreadable(f"is a MATLAB {type(value).__name__}, not an array")
    if value.dtype.kind == "U":
        return _v5_text(value)
    if value.dtype.kind == "c":
        return Unreadable("is complex; only real arrays are allowed")
    if value.dtype.names is not None:
        return Unreadable("is a MATLAB struct, not an array")
    if value.dtype.kind == "O":
        out: list[str] = []
        for k, item in enumerate(value.ravel(order="F")):
            if not (isinstance(item, np.ndarray) and item.dtype.kind == "U" and len(_v5_text(item)) == 1):
                return Unreadable(f"is a cell array whose element {k} is not a character vector")
            out.extend(_v5_text(item))
        return out
    if value.dtype.kind not in _NUMERIC_KINDS:
        return Unreadable(f"has unsupported type {value.dtype}")
    return np.asarray(value)


def _read_v5(path: str, names: Collection[str]) -> dict[str, MatValue | Unreadable]:
    import scipy.io
    _check_v5_complete(path)
    try:
        with open(path, "rb") as fh:
            data = scipy.io.loadmat(fh, variable_names=list(names), squeeze_me=False, chars_as_strings=True,
                                    mat_dtype=False, struct_as_record=True,
                                    verify_compressed_data_integrity=True)
    except Exception as exc:  # scipy raises a wide variety of types on corrupt input
        raise ModelFileError(path, f"corrupt MAT v5 file: {type(exc).__name__}: {exc}") from None
    return {k: _v5_value(v) for k, v in data.items() if not k.startswith("__")}


def write_mat_v5(fh: IO[bytes], variables: Mapping[str, MatOutput]) -> None:
    """Write variables as a MAT v5 file (numeric arrays as ``double``).

    A ``str`` becomes a ``char`` row vector, a ``list[str]`` a ``1 x k`` cell
    array of ``char``.
    """
    import scipy.io
    mdict: dict[str, Any] = {}
    for name, value in variables.items():
        if isinstance(value, str):
            mdict[name] = np.array(value)
        elif isinstance(value, list):
            cell = np.empty((1, len(value)), dtype=object)
            for k, s in enumerate(value):
                cell[0, k] = np.array(s)
            mdict[name] = cell
        else:
            mdict[name] = np.asarray(value, dtype=np.float64)
    scipy.io.savemat(fh, mdict, format="5", oned_as="row", do_compression=False)


# ------------------------------------------------------------------------------------------ v7.3
def _attr_text(value: object) -> str:
    if isinstance(value, bytes):
        return value.decode("ascii", "replace")
    if isinstance(value, np.ndarray) and value.size == 1:
        return _attr_text(value.reshape(-1)[0])
    return "" if value is None else str(value)


def _h5_chars(data: NDArray[Any]) -> list[str]:
    codec = {1: "latin-1", 2: "utf-16-le", 4: "utf-32-le"}.get(data.dtype.itemsize)
    if codec is None or data.dtype.kind not in "ui":
        raise ValueError(f"character data of type {data.dtype}")
    mat = np.atleast_2d(data.T)  # MATLAB order: rows x columns
    rows = [np.ascontiguousarray(r, dtype=data.dtype.newbyteorder("<")).tobytes().decode(codec, "replace")
            for r in mat]
    return rows if len(rows) == 1 else [r.rstrip(" ") for r in rows]


def _h5_value(f: h5py.File, obj: object, depth: int = 0) -> MatValue | Unreadable:
    import h5py
    if isinstance(obj, h5py.Group):
        cls = _attr_text(obj.attrs.get("MATLAB_class"))
        return Unreadable(f"is a MATLAB {cls or 'struct'} (an HDF5 group), not an array")
    if not isinstance(obj, h5py.Dataset):
        return Unreadable(f"is an HDF5 {type(obj).__name__}, not an array")
    cls = _attr_text(obj.attrs.get("MATLAB_class"))
    if "MATLAB_object_decode" in obj.attrs or cls in ("string", "function_handle", "struct"):
        return Unreadable(f"is a MATLAB {cls or 'object'}, which cannot be read outside MATLAB "
                          "(store text as a cell array of char, e.g. cellstr(names), and numbers as arrays)")
    if int(np.asarray(obj.attrs.get("MATLAB_empty", 0)).reshape(-1)[0]):
        if cls == "char":
            return [""]
        if cls == "cell":
            return []
        dims = tuple(int(d) for d in np.asarray(obj[()]).reshape(-1))
        return np.zeros(dims)
    if cls == "cell" or h5py.check_dtype(ref=obj.dtype) is not None:
        if depth > 0:
            return Unreadable("is a nested cell array")
        out: list[str] = []
        for k, ref in enumerate(np.asarray(obj[()]).ravel()):
            try:
                item = _h5_value(f, f[ref], depth + 1)
            except (ValueError, KeyError, OSError) as exc:
                return Unreadable(f"is a cell array whose element {k} cannot be resolved ({exc})")
            if isinstance(item, Unreadable) or not isinstance(item, list) or len(item) != 1:
                return Unreadable(f"is a cell array whose element {k} is not a character vector")
            out.extend(item)
        return out
    if h5py.check_string_dtype(obj.dtype) is not None:
        return [str(s) for s in np.asarray(obj.asstr()[()]).reshape(-1)]
    if obj.dtype.names is not None:
        if set(obj.dtype.names) == {"real", "imag"}:
            return Unreadable("is complex; only real arrays are allowed")
        return Unreadable(f"has a compound HDF5 type {obj.dtype}")
    if cls == "char":
        try:
            return _h5_chars(np.asarray(obj[()]))
        except ValueError as exc:
            return Unreadable(f"is char with unreadable {exc}")
    if obj.dtype.kind not in _NUMERIC_KINDS:
        return Unreadable(f"has unsupported HDF5 type {obj.dtype}")
    return np.asarray(obj[()]).T


def _read_v73(path: str, names: Collection[str]) -> dict[str, MatValue | Unreadable]:
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        msg = str(exc)
        what = "truncated" if "truncated" in msg or "eof" in msg.lower() else "corrupt"
        raise ModelFileError(path, f"{what} MAT v7.3 (HDF5) file: {msg}") from None
    try:
        with f:
            out: dict[str, MatValue | Unreadable] = {}
            for name in names:
                if name in f:
                    out[name] = _h5_value(f, f[name])
            return out
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        raise ModelFileError(path, f"truncated or corrupt MAT v7.3 (HDF5) file: {exc}") from None


def read_mat(path: str, names: Collection[str]) -> dict[str, MatValue | Unreadable]:
    """Read the named variables (those present) of a MAT v5/v7 or v7.3 file.

    Parameters
    ----------
    path : str
        The file.
    names : collection of str
        Variables wanted; others are not decoded.

    Returns
    -------
    dict
        Variable name to a numeric array (MATLAB order), ``list[str]``, or
        :class:`Unreadable`.

    Raises
    ------
    ModelFileError
        If the file is missing, not a MAT-file, truncated or corrupt.
    """
    if mat_format(path) == "v5":
        return _read_v5(path, names)
    return _read_v73(path, names)


def _v73_header() -> bytes:
    text = ("MATLAB 7.3 MAT-file, Platform: posix, Created on: "
            + time.strftime("%a %b %d %H:%M:%S %Y", time.gmtime()) + " HDF5 schema 1.00 .")
    raw = text.encode("ascii")[:116].ljust(116, b" ")
    raw += b"\x00" * 8 + struct.pack("<H", 0x0200) + b"IM"
    return raw.ljust(USERBLOCK, b"\x00")


def _h5_char(group: h5py.Group, name: str, text: str) -> h5py.Dataset:
    if not text:
        ds = group.create_dataset(name, data=np.array([0, 0], dtype=np.uint64))
        ds.attrs.create("MATLAB_class", np.bytes_(b"char"))
        ds.attrs.create("MATLAB_empty", np.uint8(1))
        return ds
    codes = np.frombuffer(text.encode("utf-16-le"), dtype="<u2")
    ds = group.create_dataset(name, data=codes.reshape(-1, 1))  # MATLAB 1 x L
    ds.attrs.create("MATLAB_class", np.bytes_(b"char"))
    ds.attrs.create("MATLAB_int_decode", np.int32(2))
    return ds


def _as_matlab_numeric(value: NDArray[Any]) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return arr.reshape(1, 1)
    if arr.ndim == 1:
        return arr.reshape(1, -1)
    return arr


def write_mat_v73(path: str, variables: Mapping[str, MatOutput]) -> None:
    """Write variables as a MATLAB v7.3 (HDF5) MAT-file that MATLAB's ``load`` accepts.

    Numeric arrays are written as ``double``; a ``str`` as a ``char`` row
    vector, a ``list[str]`` as a ``1 x k`` cell array of ``char``.
    """
    import h5py
    with h5py.File(path, "w", userblock_size=USERBLOCK, libver="earliest") as f:
        refs: h5py.Group | None = None
        for name, value in variables.items():
            if isinstance(value, str):
                _h5_char(f, name, value)
            elif isinstance(value, list):
                refs = f.require_group("#refs#") if refs is None else refs
                items: Sequence[str] = value
                handles = [_h5_char(refs, f"{name}_{k}", s).ref for k, s in enumerate(items)]
                data = np.empty((len(handles), 1), dtype=h5py.ref_dtype)  # MATLAB 1 x k
                for k, h in enumerate(handles):
                    data[k, 0] = h
                ds = f.create_dataset(name, data=data)
                ds.attrs.create("MATLAB_class", np.bytes_(b"cell"))
            else:
                arr = _as_matlab_numeric(value)
                ds = f.create_dataset(name, data=np.asarray(arr.T, order="C"))
                ds.attrs.create("MATLAB_class", np.bytes_(b"double"))
    with open(path, "r+b") as fh:
        fh.write(_v73_header())
