"""Creating an HDF5 file that a full disk (or any write error) cannot turn into a crash.

HDF5 buffers raw data: chunks in a chunk cache (8 MiB per dataset by default
since HDF5 2.0), small contiguous writes in a sieve buffer. Both are written
out when a dataset is closed. When that write fails (ENOSPC), HDF5 releases
part of the dataset's state but keeps its identifier valid, and h5py, which
closes a file by decrementing every open identifier until it is invalid,
then touches the released state: ``build-shards`` on a full disk printed a
``RuntimeError: Can't decrement id ref count`` traceback and died with a
segmentation fault (exit 139) at the next use of a handle or at interpreter
exit.

:func:`create_h5` therefore opens the file *write-through*: no chunk cache
and no sieve buffer, so every raw-data write reaches the file in the call
that makes it (``dset[i] = ...``) and a failure is raised there, with every
handle intact. What remains buffered is metadata, flushed once at the end by
an explicit ``flush``; if that (or anything in the block) fails, the file's
space is released first (it is a temporary file, deleted afterwards), so the
close that follows can write its last few kilobytes and does not crash. The
error is raised as :class:`OSError` with its errno and the final path.

Write-through also makes the layout independent of cache sizes: chunks lie
in the order they were written (one sample's chunks together), whatever
HDF5's defaults are.
"""

from __future__ import annotations

import contextlib
import errno as errno_codes
import os
import re
from pathlib import Path
from typing import Iterator, Optional

import h5py

# HDF5's file drivers describe a failed system call as "... errno = 28, error message = '...'".
HDF5_ERRNO = re.compile(r"errno = (\d+)")


def create_h5(tmp: Path, final: Optional[Path] = None) -> contextlib.AbstractContextManager[h5py.File]:
    """Create ``tmp`` as a new HDF5 file for writing, write-through (see the module docstring).

    Args:
        tmp: the file to create (a temporary name: on failure its content is discarded).
        final: the name errors mention (default ``tmp``).

    Returns:
        A context manager yielding the open :class:`h5py.File`; on leaving the
        block the file is flushed and closed.

    Raises:
        OSError: a write, the flush or the close failed; ``errno`` is the
            system's (e.g. ``ENOSPC``) and the message names ``final``.
    """
    return _created(Path(tmp), Path(final) if final is not None else Path(tmp))


@contextlib.contextmanager
def _created(tmp: Path, final: Path) -> Iterator[h5py.File]:
    handle = h5py.File(_file_id(tmp))
    try:
        yield handle
        handle.flush()
    except BaseException as exc:
        _release_and_close(handle, tmp)
        error = as_os_error(exc, final)
        if error is None:
            raise
        raise error from exc
    try:
        handle.close()
    except Exception as exc:  # noqa: BLE001 - nothing is buffered any more; report what the library said
        error = as_os_error(exc, final)
        if error is None:
            raise
        raise error from exc


def _file_id(path: Path) -> h5py.h5f.FileID:
    """h5py's defaults for a new file (earliest format, no times), without chunk cache and sieve buffer."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_EARLIEST, h5py.h5f.LIBVER_LATEST)
    mdc, slots, _, w0 = fapl.get_cache()
    fapl.set_cache(mdc, slots, 0, w0)  # raw-data chunk cache: 0 bytes
    fapl.set_sieve_buf_size(0)
    fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
    fcpl.set_obj_track_times(False)
    return h5py.h5f.create(os.fsencode(path), h5py.h5f.ACC_TRUNC, fapl=fapl, fcpl=fcpl)


def _release_and_close(handle: h5py.File, tmp: Path) -> None:
    """Close after a failure without crashing: free the file's space first, then let HDF5 write what it holds."""
    with contextlib.suppress(OSError):
        os.truncate(tmp, 0)
    with contextlib.suppress(Exception):
        handle.close()


def as_os_error(exc: BaseException, path: Path) -> Optional[OSError]:
    """``exc`` as an :class:`OSError` naming ``path``, when it is a system error (None otherwise)."""
    code = getattr(exc, "errno", None) if isinstance(exc, OSError) else None
    if code is None:
        found = HDF5_ERRNO.search(str(exc))
        code = int(found.group(1)) if found else None
    if code is None or code not in errno_codes.errorcode:
        return None
    return OSError(code, os.strerror(code), str(path))
