"""Folder locks (exclusive for writers, shared for readers) that name their holder and die with it.

:func:`exclusive_lock` takes a ``flock`` on a lock file and writes who holds
it (pid, host, command line) into the file, so a second command that finds
the lock taken can say who has it. The kernel releases a ``flock`` when its
process dies, so a killed command never leaves a stale lock. :func:`shared_lock`
is the readers' lock on the same file: readers together, never beside a writer.
:func:`folder_lock` holds ``FOLDER/.lock`` that way: the engine's
work-directory lock (:func:`workflows.cache.work_dir_lock`) and the folder
locks of the commands that write into one (``datagen``'s output folder and
shard folder) are all this one lock.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import sys
from pathlib import Path
from typing import Callable, Iterator, Optional, Union

from workflows.errors import WorkDirBusy

HOLDER_MAX_CHARS = 500  # of the holder's description read back into an error message
LOCK_NAME = ".lock"  # the lock file of a folder


def holder_text() -> str:
    """Who this process is: ``pid 123 on host: datagen build-masks ...``."""
    command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv and sys.argv[0] else "python"
    return f"pid {os.getpid()} on {socket.gethostname()}: {command}"


def read_holder(path: Path) -> str:
    """The holder description written into a lock file ("" when unreadable or empty)."""
    try:
        return Path(path).read_text(errors="replace").strip()[:HOLDER_MAX_CHARS]
    except OSError:
        return ""


@contextlib.contextmanager
def exclusive_lock(path: Path, busy: Callable[[str], Exception]) -> Iterator[Path]:
    """Hold an exclusive lock on the file ``path`` (created with its folders) for the block.

    Args:
        path: the lock file.
        busy: builds the exception to raise when another live process holds
            it (exclusive or shared), from the holder's description (what it
            wrote into the file).

    Raises:
        Exception: ``busy(holder)`` when the lock is taken.
    """
    with _flock(path, busy, fcntl.LOCK_EX) as held:
        yield held


@contextlib.contextmanager
def shared_lock(path: Path, busy: Callable[[str], Exception]) -> Iterator[Path]:
    """Hold a shared (reader) lock on the file ``path`` for the block: readers together, no writer meanwhile.

    A writer's :func:`exclusive_lock` on the same file is refused while any
    reader holds it, and a reader is refused while a writer does. A lock
    file that cannot be created (a read-only folder nobody of this user
    writes into) is opened read-only; without one, the block runs unlocked.

    Raises:
        Exception: ``busy(holder)`` when a writer holds the lock.
    """
    with _flock(path, busy, fcntl.LOCK_SH) as held:
        yield held


@contextlib.contextmanager
def _flock(path: Path, busy: Callable[[str], Exception], kind: int) -> Iterator[Path]:
    """Hold a ``flock`` of ``kind`` (``LOCK_EX`` or ``LOCK_SH``) on ``path`` and write who holds it."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(path, "a+")
    except OSError:
        if kind != fcntl.LOCK_SH:
            raise
        if not path.is_file():  # a read-only folder without a lock file: no writer of ours can lock it either
            yield path
            return
        handle = open(path)  # a shared lock needs no write access
    with handle:
        try:
            fcntl.flock(handle.fileno(), kind | fcntl.LOCK_NB)
        except BlockingIOError:
            raise busy(read_holder(path) or "holder unknown") from None
        try:
            with contextlib.suppress(OSError):  # who holds it is for messages only (readers: the last one)
                handle.seek(0)
                handle.truncate()
                handle.write(holder_text() + "\n")
                handle.flush()
            yield path
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


@contextlib.contextmanager
def folder_lock(
    folder: Union[str, Path], busy: Optional[Callable[[str, Path], Exception]] = None, shared: bool = False
) -> Iterator[Path]:
    """Hold ``FOLDER/.lock`` (created with its folders) for the block: one command at a time uses ``folder``.

    Args:
        folder: the folder to lock.
        busy: ``busy(holder, lock_file) -> exception`` to raise when another
            live process holds the lock; by default a :class:`WorkDirBusy`
            that names the folder, the holder and the lock file.
        shared: take the reader's lock (:func:`shared_lock`): any number of
            readers at once, never beside the writer's exclusive one.

    Yields:
        The lock file's path.

    Raises:
        WorkDirBusy: (or what ``busy`` builds) another command holds the lock.
    """
    folder = Path(folder)
    path = folder / LOCK_NAME

    def default_busy(holder: str, lock: Path) -> Exception:
        return WorkDirBusy(
            f"{folder} is in use by another running command ({holder}; it holds {lock}); "
            "wait for it or use another folder"
        )

    make = busy or default_busy
    take = shared_lock if shared else exclusive_lock
    with take(path, lambda holder: make(holder, path)) as held:
        yield held
