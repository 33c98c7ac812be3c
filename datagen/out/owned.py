"""The folders and files the project owns under OUT, and what is not its own in them.

OUT may be a folder of its own or a folder the user already has, such as
the dataset root (docs/mask-layout.md: the masks then land beside
``image_2/``). So the project owns only these folders, and only these are
refused when they are symlinks, cleared of temporary files and searched for
files the record does not list:

```
OUT/sequences/<seq>/mvobj_mask/    OUT/sequences/<seq>/mvobj_ignore/    OUT/sequences/<seq>/aux/
OUT/.work/                         (the default stage cache; a workflow.work_dir elsewhere is the user's choice)
```

OUT itself, ``OUT/sequences`` and ``OUT/sequences/<seq>`` are the user's
too: a symlink there is followed, and of their files only the temporary
files of the names OUT's layout writes there (``.summary.json.<pid><hex>.tmp``,
``.index_mask.json.<pid><hex>.tmp``, ...) are removed. A user's ``*.tmp``
anywhere is kept (:data:`base.files.TEMP_FILE` matches only the project's
temporary names).

A command's output file (``datagen pointcloud --out/--preview``,
``datagen evaluate --json``) may lie in OUT, but never over OUT's own files
(:func:`check_output_path`): the names of OUT's layout, anything in the
owned folders, and every file the record lists as another command's.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Mapping

from base import TEMP_FILE, CommandError, remove_temp_files
from datagen.out import names
from workflows import WorkflowError

OWNED_SEQUENCE_DIRS = (names.MASK_DIR, names.IGNORE_DIR, names.AUX_DIR)
STRAYS_SHOWN = 10  # stray files named in a printed line; the summary and the report list them all
# The names OUT's layout writes into the user's folders (OUT itself, sequences/<seq>): their temporary files are ours.
ROOT_FILES = (
    names.SUMMARY_NAME,
    names.RECORD_NAME,
    names.RUN_REPORT_NAME,
    names.RUN_CONFIG_NAME,
    names.REPORT_PAGE_NAME,
    names.CLOUD_RECORD_NAME,
    names.EVALUATION_NAME,
)
SEQUENCE_FILES = (names.INDEX_MASK_FILE,)


class OutputPathError(CommandError):
    """A command's output file would replace one of OUT's own, or names a folder (exit code 2)."""


class SymlinkedFolderError(WorkflowError):
    """A folder the project owns under OUT is a symlink (exit code 2: nothing is written through it)."""


def owned_dirs(out: names.PathLike, sequences: Iterable[str]) -> list[Path]:
    """``mvobj_mask/``, ``mvobj_ignore/`` and ``aux/`` of each sequence (whether they exist or not)."""
    return [names.sequence_dir(out, s) / d for s in sequences for d in OWNED_SEQUENCE_DIRS]


def sequences_in(out: names.PathLike) -> list[str]:
    """The sequences with a folder under ``OUT/sequences`` (a dataset root's too), by name."""
    folder = names.sequences_dir(out)
    return sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []


def check_not_symlinked(out: names.PathLike, sequences: Iterable[str], work_dir: names.PathLike) -> None:
    """Refuse when a folder the project owns is a symlink, so that nothing is written or deleted outside OUT.

    Args:
        out: the output folder (itself may be a symlink: the user's).
        sequences: the run's sequences.
        work_dir: the run's stage cache; checked only when it is OUT's default ``OUT/.work``.

    Raises:
        SymlinkedFolderError: naming the folder and where it points.
    """
    folders = owned_dirs(out, sequences)
    if Path(work_dir).absolute() == names.work_dir_path(out).absolute():
        folders.append(names.work_dir_path(out))
    for folder in folders:
        if folder.is_symlink():
            raise SymlinkedFolderError(
                f"{folder} is a symlink (to {os.readlink(folder)}): the project writes and deletes files in this "
                "folder, so it must be a real folder inside OUT; remove the link (or use another --out)"
            )


def remove_own_temp_files(out: names.PathLike, sequences: Iterable[str]) -> int:
    """Delete what killed writers left in OUT: in the owned folders, and beside OUT's own names in the user's.

    Returns:
        How many files were deleted.
    """
    sequences = list(sequences)
    removed = remove_temp_files(*(d for d in owned_dirs(out, sequences) if not d.is_symlink()))
    for folder, finals in [(Path(out), ROOT_FILES)] + [(names.sequence_dir(out, s), SEQUENCE_FILES) for s in sequences]:
        if not folder.is_dir():
            continue
        for entry in os.scandir(folder):
            if entry.is_file(follow_symlinks=False) and _temp_of(entry.name, finals):
                Path(entry.path).unlink(missing_ok=True)
                removed += 1
    return removed


def _temp_of(name: str, finals: Iterable[str]) -> bool:
    """Whether ``name`` is the project's temporary name of one of ``finals``."""
    return TEMP_FILE.match(name) is not None and any(name.startswith(f".{final}.") for final in finals)


def stray_files(out: names.PathLike, recorded: Mapping[str, object]) -> list[str]:
    """Files in the owned folders of every sequence of OUT that ``recorded`` (the record's names) does not list.

    They are kept (a user may have put them there) and ignored by every
    command that reads OUT; build-masks and the report name them.

    Returns:
        Their names relative to OUT (``/`` separators), sorted.
    """
    strays = []
    for folder in owned_dirs(out, sequences_in(out)):
        if not folder.is_dir() or folder.is_symlink():
            continue
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not TEMP_FILE.match(path.name):
                name = path.relative_to(Path(out)).as_posix()
                if name not in recorded:
                    strays.append(name)
    return sorted(strays)


def describe_strays(strays: list[str]) -> str:
    """``N file(s) ... : a, b, ... (and M more)``: one line for the printed summary."""
    shown = ", ".join(strays[:STRAYS_SHOWN]) + (
        f" (and {len(strays) - STRAYS_SHOWN} more)" if len(strays) > STRAYS_SHOWN else ""
    )
    return f"{len(strays)} file(s) in OUT's folders are not in its record (kept, and ignored): {shown}"


def is_own_file(name: str) -> bool:
    """Whether ``name`` (relative to OUT, ``/`` separators) lies where the project may delete a file.

    In an owned folder of a sequence, or one of the names this layout writes
    at OUT's top or in ``sequences/<seq>/``. A record that names anything else
    (hand-edited, or hostile) never makes a run delete it.
    """
    parts = name.split("/")
    if any(part in ("", ".", "..") for part in parts):
        return False
    if len(parts) == 1:
        return name in ROOT_FILES
    if parts[0] != names.SEQUENCES_DIR or len(parts) < 3:
        return False
    return (len(parts) == 3 and parts[2] in SEQUENCE_FILES) or (len(parts) > 3 and parts[2] in OWNED_SEQUENCE_DIRS)


def check_output_path(
    out: names.PathLike,
    path: names.PathLike,
    option: str,
    recorded: Mapping[str, Mapping],
    own_stage: str = "",
    allowed: Iterable[str] = (),
) -> None:
    """Refuse an output file that is a folder, or that would replace one of OUT's own files.

    Args:
        out: the ``build-masks`` output folder the command works on.
        path: the file the command is about to write.
        option: the flag that named it (for the message).
        recorded: OUT's record (name -> entry with ``stage``).
        own_stage: the command's own record stage: a file it recorded before
            (a PLY it wrote into OUT) may be written again.
        allowed: names of OUT's layout the command writes itself (``evaluation.json`` for ``evaluate --json``).

    Raises:
        OutputPathError: naming the option, the path and whose file it is.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{option} {path} is a folder: give the file to write")
    try:
        name = path.resolve().relative_to(Path(out).resolve()).as_posix()
    except ValueError:
        return  # outside OUT
    # What a run may delete, plus the stage cache and the lock (never deleted, never to be overwritten either).
    own = is_own_file(name) or name.split("/")[0] == names.WORK_DIR_NAME or name == names.LOCK_NAME
    entry = recorded.get(name)
    others = entry is not None and entry.get("stage") != own_stage
    if name not in set(allowed) and (own or others):
        whose = f"written by {entry.get('stage')}" if entry is not None else "a name of OUT's layout"
        raise OutputPathError(
            f"{option} {path} is one of OUT's own files ({name}: {whose}, docs/mask-layout.md); "
            "writing it would replace it: give another path"
        )
