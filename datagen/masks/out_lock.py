"""The lock on an output folder: one command at a time writes into OUT.

Every command that writes into a ``build-masks`` output folder (build-masks,
pointcloud, report) holds :func:`hold_out_lock` while it does. It is an
exclusive ``flock`` on ``OUT/.lock``; the kernel releases it when the process
dies, so a killed command never leaves a stale lock.

(A minimal version, with the names of the one the OUT-record work brings;
the two are to be reconciled.)
"""

from __future__ import annotations

import contextlib
import fcntl
from pathlib import Path
from typing import Iterator, Union

from workflows.errors import WorkDirBusy

OUT_LOCK_NAME = ".lock"


class OutputFolderBusy(WorkDirBusy):
    """Another command holds the output folder's lock (a ``WorkflowError``: exit code 2 in the CLI)."""


def out_lock_path(out: Union[str, Path]) -> Path:
    """``OUT/.lock``."""
    return Path(out) / OUT_LOCK_NAME


@contextlib.contextmanager
def hold_out_lock(out: Path) -> Iterator[Path]:
    """Hold the exclusive lock on ``out`` (created if needed) for the block.

    Yields:
        The lock file's path.

    Raises:
        OutputFolderBusy: another live command holds it.
    """
    path = out_lock_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputFolderBusy(
                f"output folder {Path(out)} is in use by another running command (it holds {path}); "
                "wait for it or use another --out"
            ) from None
        try:
            yield path
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
