"""Atomic file output: write under a temporary name, fsync, rename.

An interrupted or failing write never leaves a partial file under the final
name: the data go to a temporary file in the destination directory, which is
flushed to disk and then renamed over the destination with :func:`os.replace`
(atomic on POSIX within one file system).  On any error, including
``KeyboardInterrupt``, the temporary file is removed and the old file (if any)
is left untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator

from ..errors import ModelFileError

__all__ = ["atomic_output"]


def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022


def _fsync_path(path: str, *, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:  # some file systems do not allow opening directories
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: str) -> Iterator[str]:
    """Context manager yielding a temporary path that replaces ``path`` on success.

    Parameters
    ----------
    path : str
        Final file name.  Its directory must exist.

    Yields
    ------
    str
        A fresh, empty temporary file in the same directory; write it (by name).

    Raises
    ------
    ModelFileError
        If the directory does not exist or the file cannot be created or renamed.
    """
    final = os.path.abspath(path)
    directory = os.path.dirname(final)
    if not os.path.isdir(directory):
        raise ModelFileError(path, f"cannot write: directory {directory!r} does not exist")
    if os.path.isdir(final):
        raise ModelFileError(path, "cannot write: the path is a directory")
    try:
        mode = os.stat(final).st_mode & 0o7777
    except OSError:
        mode = 0o666 & ~_umask()
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(final)}.", suffix=".partial", dir=directory)
    except OSError as exc:
        raise ModelFileError(path, f"cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        yield tmp
        _fsync_path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_path(directory, directory=True)
