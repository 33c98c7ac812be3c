"""Writing files so that a final name never holds a partial file, and hashing them.

Every file the project writes goes through :func:`atomic_path` (or its
shortcuts): the writer fills a hidden temporary file in the final folder,
which is fsynced and renamed over the final name only when the writer
succeeded, and deleted when it failed. The temporary name is always
``.<final name>.<pid><random>.tmp<suffix>`` (:data:`TEMP_FILE` matches it), so
leftovers of killed writers are recognised anywhere (:func:`remove_temp_files`).
Files get the mode the umask gives (0644 under umask 022): the temporary file
is created by ``open`` (or by whatever library writes it), never by
``mkstemp``'s private 0600.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import uuid
from pathlib import Path
from typing import Any, Iterator, Optional, Union

PathLike = Union[str, "os.PathLike[str]"]
TEMP_TAG = ".tmp"
RANDOM_HEX = 12  # hex digits of randomness in a temporary name
HASH_BLOCK = 1 << 22  # bytes read at a time when hashing a file
# ".<final name>.<pid><random>.tmp" plus the final name's suffix (np.savez and h5py want theirs); also the older
# ".<final name>.<pid>.<hex>.tmp" and the engine's ".<final name>.partial.tmp<suffix>"
# (workflows.cache.partial_path). Only these: a user's ".notes.tmp" is not the project's and is never deleted.
TEMP_FILE = re.compile(r"^\..+(\.[0-9]+\.?[0-9a-f]{3,}|\.[0-9a-f]{8,}|\.partial)\.tmp(\.[A-Za-z0-9]+)?$")


def temp_path_for(final: PathLike, suffix: Optional[str] = None) -> Path:
    """A hidden temporary name beside ``final`` that ends with ``suffix`` (default: ``final``'s)."""
    final = Path(final)
    suffix = final.suffix if suffix is None else suffix
    return final.with_name(f".{final.name}.{os.getpid()}{uuid.uuid4().hex[:RANDOM_HEX]}{TEMP_TAG}{suffix}")


@contextlib.contextmanager
def atomic_path(final: PathLike, suffix: Optional[str] = None) -> Iterator[Path]:
    """Yield a temporary path; on success it becomes ``final`` atomically.

    The caller writes the file at the yielded path (it ends with ``suffix``,
    by default ``final``'s). On leaving the block the file is fsynced and
    renamed over ``final``, and the folder is fsynced; if the block raises,
    the temporary file is deleted and ``final`` is untouched.

    Raises:
        FileNotFoundError: the block did not create the file.
        OSError: a write failed (a full disk); an error that names no file or
            the temporary one is raised again naming ``final``
            (:func:`named_os_errors`), so that every message has the user's path.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path_for(final, suffix)
    try:
        with named_os_errors(final):
            yield tmp
            if not tmp.is_file():
                raise FileNotFoundError(f"the writer did not create {tmp} (it must write exactly the path it is given)")
            _fsync_path(tmp, os.O_RDONLY)
            os.replace(tmp, final)
            _fsync_path(final.parent, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def os_error_in(exc: BaseException) -> Optional[OSError]:
    """``exc`` if it is an OSError with an errno, else the first such among its causes and contexts."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, OSError) and exc.errno is not None:
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def named_os_errors(final: PathLike) -> Iterator[None]:
    """Make an OS error of the block name ``final``, the file the user knows.

    A full disk often surfaces with no file name (ENOSPC at fsync), with the
    hidden temporary name, or wrapped in a library's own exception (torch's
    writer raises a ``RuntimeError`` from it). Such an error is raised again
    as ``OSError(errno, strerror, final)``; an OSError that names another
    file (an input the block read) and every other exception pass unchanged.
    """
    try:
        yield
    except Exception as exc:
        cause = os_error_in(exc)
        if cause is None:
            raise
        named = cause.filename is not None and not TEMP_FILE.match(Path(os.fsdecode(cause.filename)).name)
        if named and cause is exc:
            raise
        raise OSError(cause.errno, cause.strerror or str(cause), str(cause.filename if named else final)) from exc


def write_bytes_atomic(final: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``final`` atomically."""
    with atomic_path(final) as tmp:
        tmp.write_bytes(data)
    return Path(final)


def write_text_atomic(final: PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``final`` atomically."""
    return write_bytes_atomic(final, text.encode("utf-8"))


def write_json_atomic(final: PathLike, obj: Any, indent: int = 2) -> Path:
    """Write ``obj`` as indented JSON (keys in insertion order) to ``final`` atomically.

    Strict JSON: a NaN or infinity is refused (``ValueError`` naming ``final``)
    instead of written as the bare ``NaN`` that JSON readers reject.
    """
    try:
        text = json.dumps(obj, indent=indent, sort_keys=False, allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"{final}: refusing to write NaN or infinity as JSON ({exc})") from None
    return write_text_atomic(final, text + "\n")


def sha256_file(path: PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(HASH_BLOCK), b""):
            digest.update(block)
    return digest.hexdigest()


def remove_temp_files(*roots: PathLike, recursive: bool = True) -> int:
    """Delete the hidden temporary files of killed writers (names :data:`TEMP_FILE` matches) in ``roots``.

    Args:
        roots: folders to clear; missing ones are skipped. Symlinked folders
            below a root are not entered.
        recursive: also clear every folder below each root (False: the
            roots' own files only, for a folder that also holds a user's).

    Returns:
        How many files were deleted.
    """
    removed = 0
    for root in roots:
        if not Path(root).is_dir():
            continue
        for folder, subfolders, names in os.walk(root):
            if not recursive:
                subfolders.clear()
            for name in names:
                if TEMP_FILE.match(name):
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(os.path.join(folder, name))
                        removed += 1
    return removed


def _fsync_path(path: Path, flags: int) -> None:
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    except OSError as exc:
        # Some filesystems refuse fsync on directories; the rename is still atomic.
        if exc.errno not in (errno.EINVAL, errno.EBADF):
            raise
    finally:
        os.close(fd)
