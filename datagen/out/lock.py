"""The lock on an output folder: one command at a time writes into OUT.

Every command that writes into a mask output folder (``datagen
build-masks``, and the commands that add files beside the masks) holds
``OUT/.lock`` while it writes. The lock is on OUT itself, not on the stage
cache, so two commands with different ``workflow.work_dir`` cannot share
one OUT either. It is the engine's folder lock (:func:`workflows.locks.folder_lock`, a ``flock``):
the kernel drops it when its process dies, so a killed command never blocks
the next one, and the file says who holds it. ``build-shards`` holds it
shared while it reads the masks: it never packs masks a build-masks is
rewriting, and a build-masks meanwhile is refused. Its name is the engine's;
:func:`datagen.out.names.lock_path` says where it is.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator

from workflows import WorkDirBusy, folder_lock


class OutputFolderBusy(WorkDirBusy):
    """Another command holds the output folder's lock (a ``WorkflowError``: exit code 2 in the CLI)."""


@contextlib.contextmanager
def hold_out_lock(out: Path, shared: bool = False) -> Iterator[Path]:
    """Hold the lock on the output folder ``out`` (created if needed) for the block.

    Args:
        out: the output folder.
        shared: the readers' lock (``build-shards`` reading the masks): any
            number of readers together, never while a command writes into OUT.

    Yields:
        The lock file's path.

    Raises:
        OutputFolderBusy: another command holds it (a writer, or with
            ``shared`` False also a reader); the message names the lock
            file and the holder (pid, host, command line).
    """

    def busy(holder: str, lock: Path) -> OutputFolderBusy:
        if shared:
            return OutputFolderBusy(
                f"mask folder {Path(out)} is being written by another running command ({holder}; it holds {lock}): "
                "wait for it to finish, then run this again"
            )
        return OutputFolderBusy(
            f"output folder {Path(out)} is in use by another running command ({holder}; it holds {lock}); "
            "wait for it or use another --out"
        )

    with folder_lock(out, busy, shared=shared) as held:
        yield held
