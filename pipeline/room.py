"""Is there room to write?  A read-only or full output folder, said in one line before a run.

A run that finds ``results/`` read-only or its disk full used to fail deep inside a stage (a
Python traceback, or COLMAP's "No registered database factory succeeded").  The workflow checks
the folders it writes when it starts (:func:`check_room`), and the command line turns a write
error that still gets through into one ``error:`` line naming the file (:func:`os_error_line`).
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from pipeline.errors import InputError

MIB = 1 << 20
# What one case needs free at least: the bundled case's complete results are 74 MB, and the
# reconstruction's staging folder (working images, COLMAP database, depth maps) holds about twice
# its final size while it runs.  Plus a few times the photos or scan, which are copied and decoded.
MIN_FREE_BYTES = 256 * MIB
SOURCE_FACTOR = 4

# errno -> what to do about it, for write errors a user can fix
_WRITE_ERRORS = {
    errno.ENOSPC: "free space on that disk, or point the working directory elsewhere",
    errno.EDQUOT: "free space within your disk quota, or point the working directory elsewhere",
    errno.EROFS: "a folder on a writable file system (the working directory holds results/ and logs/)",
    errno.EACCES: "a folder this user may write (check its owner and permissions)",
    errno.EPERM: "a folder this user may write (check its owner and permissions)",
}


def existing_ancestor(path: str | os.PathLike) -> Path:
    """``path`` itself if it exists, else its nearest existing parent (what a mkdir would write into)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_room(folder: str | os.PathLike, need_bytes: int = MIN_FREE_BYTES) -> None:
    """InputError naming ``folder`` if it (or the parent it would be created in) is not writable,
    or its file system has less than ``need_bytes`` free."""
    at = existing_ancestor(folder)
    if not os.access(at, os.W_OK | os.X_OK):
        ro = _read_only(at)
        raise InputError(f"{folder}: cannot write {at} ({'read-only file system' if ro else 'permission denied'}); "
                         f"expected {_WRITE_ERRORS[errno.EROFS if ro else errno.EACCES]}")
    free = shutil.disk_usage(at).free
    if free < need_bytes:
        raise InputError(f"{folder}: only {free / MIB:.1f} MB free on its file system; a run needs at least "
                         f"{need_bytes / MIB:.0f} MB there ({_WRITE_ERRORS[errno.ENOSPC]})")


def need_bytes_for(source: str | os.PathLike | None) -> int:
    """Free space a case asks for: MIN_FREE_BYTES plus SOURCE_FACTOR × its photos' or scan's size."""
    if not source:
        return MIN_FREE_BYTES
    p = Path(source)
    size = sum(f.stat().st_size for f in p.iterdir() if f.is_file()) if p.is_dir() else (
        p.stat().st_size if p.is_file() else 0)
    return MIN_FREE_BYTES + SOURCE_FACTOR * size


def _read_only(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def os_error_line(exc: OSError) -> str | None:
    """One line for a write error a user can fix (disk full, quota, read-only, permission), naming
    the file; None for any other OSError (a bug, to be shown with its traceback)."""
    hint = _WRITE_ERRORS.get(exc.errno or -1)
    if hint is None:
        return None
    where = exc.filename if exc.filename is not None else "an output file"
    return f"{where}: {exc.strerror or os.strerror(exc.errno)}; expected {hint}"
