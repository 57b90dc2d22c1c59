"""The ``.npz`` container: a deterministic writer and a checked, pickle-free reader.

The writer stores every array uncompressed as ``<key>.npy`` with fixed zip
time stamps and attributes, so equal arrays always give byte-identical files.
The reader uses :func:`numpy.load` with ``allow_pickle=False`` and inspects
every member's ``.npy`` header first, so an object array is refused with a
clear message instead of being unpickled.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelFileError

__all__ = ["check_readable", "read_npz", "write_npz"]

ZIP_MAGIC = b"PK\x03\x04"
EMPTY_ZIP_MAGIC = b"PK\x05\x06"
_EPOCH = (1980, 1, 1, 0, 0, 0)


def check_readable(path: str) -> int:
    """Refuse a path that is missing, a directory or empty; return its size in bytes."""
    if not os.path.exists(path):
        raise ModelFileError(path, "file does not exist")
    if os.path.isdir(path):
        raise ModelFileError(path, "is a directory, not a file")
    try:
        size = os.path.getsize(path)
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise ModelFileError(path, f"cannot be read: {exc.strerror or exc}") from None
    if size == 0:
        raise ModelFileError(path, "file is empty (0 bytes)")
    return size


def write_npz(fh: IO[bytes], arrays: Mapping[str, NDArray[Any]]) -> None:
    """Write ``arrays`` to the binary file object ``fh`` as a deterministic ``.npz`` archive.

    Raises
    ------
    ValueError
        If an array holds Python objects (they would need pickling).
    """
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for key, value in arrays.items():
            arr = np.asarray(value, order="C")
            if arr.dtype.hasobject:
                raise ValueError(f"array {key!r} holds Python objects; refusing to pickle")
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_EPOCH)
            info.create_system = 3
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_STORED
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arr, allow_pickle=False)


def _member_dtype(zf: zipfile.ZipFile, member: str) -> np.dtype[Any]:
    with zf.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            _, _, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            _, _, dtype = np.lib.format.read_array_header_2_0(fh)
    return dtype


def read_npz(path: str, *, kind: str = "an .npz archive") -> dict[str, NDArray[Any]]:
    """Read every array of an ``.npz`` archive, never unpickling.

    Parameters
    ----------
    path : str
        The file.
    kind : str, optional
        What the file should be, for messages ("a grid file", ...).

    Returns
    -------
    dict of str to ndarray
        Key (member name without ``.npy``) to array.

    Raises
    ------
    ModelFileError
        Missing, empty, not a zip archive, truncated or corrupt, a member that is
        not an ``.npy`` array, or an object array.
    """
    size = check_readable(path)
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic not in (ZIP_MAGIC, EMPTY_ZIP_MAGIC):
        raise ModelFileError(path, f"not {kind}: not a zip archive (starts with {magic!r})")
    try:
        npz = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise ModelFileError(
            path, f"truncated or corrupt zip archive ({size} bytes; {exc}); the file is incomplete") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):  # pragma: no cover - guarded by the magic check
        raise ModelFileError(path, f"not {kind}: not a zip archive")
    out: dict[str, NDArray[Any]] = {}
    with npz:
        zf = npz.zip
        if zf is None:  # pragma: no cover - np.load always opens the archive
            raise ModelFileError(path, f"not {kind}: the archive could not be opened")
        for member in zf.namelist():
            if not member.endswith(".npy"):
                raise ModelFileError(path, f"archive member {member!r} is not a .npy array")
            key = member[:-4]
            try:
                dtype = _member_dtype(zf, member)
            except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
                raise ModelFileError(path, f"array {key!r} is truncated or corrupt: {exc}") from None
            if dtype.hasobject:
                raise ModelFileError(
                    path, f"array {key!r} has dtype {dtype} (Python objects); loading it would need "
                    "unpickling, which is never done: store text as a unicode array (dtype '<U...')")
            try:
                out[key] = np.asarray(npz[key])
            except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
                raise ModelFileError(path, f"array {key!r} is truncated or corrupt: {exc}") from None
    return out
