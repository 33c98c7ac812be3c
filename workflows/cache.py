"""Stage results on disk: cache keys, atomic writes, leftovers of killed runs.

Layout under the run's work directory::

    WORK/<sequence>/<stage>/<frame:06d>-<key><suffix>   per-frame results
    WORK/<sequence>/<stage>/sequence-<key><suffix>      per-sequence results
    WORK/<sequence>/<stage>/<result>.sha256             the result's checksum
    WORK/manifest.json                                  what the last run did, per task
    WORK/.lock                                          held while a run uses WORK

``key`` hashes the stage's name and version, the config sections it reads,
the dataset's path, the state (size, mtime) of the dataset files the task
reads itself, and the keys of the inputs it consumed. Keys therefore chain:
changing a section recomputes the stages that read it and everything
downstream of them, and nothing else.

Every file is written with :func:`base.files.atomic_path` (a hidden
temporary name in its final folder, fsynced, then renamed), so a final name
never holds a partial file even when the writer is killed. Hidden ``*.tmp``
leftovers of killed writers are removed by
:func:`base.files.remove_temp_files` at the start of a run.

Every result has a checksum file beside it (:func:`checksum_path`: the
SHA-256 of the result's bytes, written before the result is renamed into
place). A result counts as cached only with its checksum file, and every
read of a result checks it (:func:`load_verified`): a truncated or damaged
entry raises :class:`CorruptCacheEntry`, which the engine treats as a
missing entry and recomputes once (docs/scaling.md).

A *partial* result (computed without an optional input that failed) is
stored under :func:`partial_path`, a hidden name beside the final one, for
the tasks of the same run that consume it; the run deletes it at its end.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union

from base import TEMP_TAG, config_hash, sha256_file, write_bytes_atomic
from workflows.locks import folder_lock

KEY_LENGTH = 16  # hex digits of sha256 kept in file names
FRAME_DIGITS = 6  # frame ids in file names are zero-padded like KITTI's
SEQUENCE_RESULT_NAME = "sequence"  # file stem of per-sequence results
MANIFEST_NAME = "manifest.json"
DEFAULT_WORK_DIR = ".work"  # under the output folder, when workflow.work_dir is null
PARTIAL_TAG = ".partial"  # a result computed without a failed optional input
CHECKSUM_SUFFIX = ".sha256"  # beside every cached result: the hex SHA-256 of its bytes
SHA256_HEX = 64


class CorruptCacheEntry(Exception):
    """A cached result whose bytes do not match its checksum (truncated, damaged) or that has none.

    Attributes:
        path: the result file.
        why: what was wrong.
    """

    def __init__(self, path: Path, why: str):
        self.path = Path(path)
        self.why = why
        super().__init__(f"{path}: corrupt cache entry ({why})")

    def __reduce__(self):  # travels back from dask workers
        return (CorruptCacheEntry, (self.path, self.why))


def stage_digest(config: Any, sections: Sequence[str]) -> str:
    """Hash of the config sections a stage reads.

    Args:
        config: the run's config object (frozen dataclasses).
        sections: attribute paths into it, e.g. ``"moving"`` or ``"perceptual.ssim"``.
    """
    picked = {}
    for dotted in sections:
        node = config
        for part in dotted.split("."):
            if not hasattr(node, part):
                raise ValueError(f"config has no section '{dotted}' (declared by a stage's config_sections)")
            node = getattr(node, part)
        picked[dotted] = node
    return config_hash(picked)


def task_key(
    stage: str,
    version: str,
    digest: str,
    dataset_id: str,
    inputs: Sequence[tuple[str, Optional[int], str]],
    sources: str = "",
) -> str:
    """The cache key of one task.

    Args:
        stage: stage name.
        version: the stage's code version (``StageSpec.version``).
        digest: :func:`stage_digest` of its config sections.
        dataset_id: identifies the source data (the resolved dataset root).
        inputs: ``(stage, frame, key)`` of every input present, in any order.
        sources: fingerprint of the dataset files the task reads itself
            (:func:`workflows.fingerprint.files_fingerprint`; "" for none).
    """
    text = json.dumps([stage, version, digest, dataset_id, sorted(inputs, key=_input_order), sources])
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def _input_order(item: tuple[str, Optional[int], str]) -> tuple:
    stage, frame, key = item
    return (stage, -1 if frame is None else frame, key)


def result_path(work_dir: Path, sequence: str, stage: str, frame: Optional[int], key: str, suffix: str) -> Path:
    """Where a task's result lives (``frame`` None for a per-sequence stage)."""
    for part, what in ((sequence, "sequence name"), (stage, "stage name")):
        if not part or part in (".", "..") or "/" in part or os.sep in part:
            raise ValueError(f"{what} {part!r} cannot be used as a folder name")
    stem = SEQUENCE_RESULT_NAME if frame is None else f"{frame:0{FRAME_DIGITS}d}"
    return Path(work_dir) / sequence / stage / f"{stem}-{key}{suffix}"


def partial_path(final: Path) -> Path:
    """Where a partial result of ``final``'s task lives during its run.

    It is hidden and named like a temporary file, so it is never taken for
    a cached result, and :func:`remove_temp_files` clears it if the run dies
    before it removes the file itself.
    """
    final = Path(final)
    return final.with_name(f".{final.name}{PARTIAL_TAG}{TEMP_TAG}{final.suffix}")


def checksum_path(result: Path) -> Path:
    """The checksum file of a cached result: ``<result>.sha256``."""
    result = Path(result)
    return result.with_name(result.name + CHECKSUM_SUFFIX)


def is_cached(result: Path) -> bool:
    """A result is cached when it and its checksum file exist."""
    return Path(result).is_file() and checksum_path(result).is_file()


def write_checksum(result: Path, digest: str) -> None:
    """Write the checksum file of ``result`` (atomically)."""
    write_bytes_atomic(checksum_path(result), (digest + "\n").encode())


def read_checksum(result: Path) -> Optional[str]:
    """The recorded checksum of ``result``; None when there is no valid checksum file."""
    try:
        text = checksum_path(result).read_text(errors="replace").strip()
    except OSError:
        return None
    return text if len(text) == SHA256_HEX and all(c in "0123456789abcdef" for c in text) else None


def verify_entry(path: Path, expected: Optional[str] = None) -> None:
    """Check a result's bytes against its checksum.

    Args:
        path: the result file.
        expected: the checksum to compare with; None reads the checksum file.

    Raises:
        CorruptCacheEntry: the file is missing, has no checksum, or its bytes differ.
    """
    path = Path(path)
    expected = expected or read_checksum(path)
    if expected is None:
        raise CorruptCacheEntry(path, f"no valid checksum file {checksum_path(path).name}")
    try:
        actual = sha256_file(path)
    except FileNotFoundError:
        raise CorruptCacheEntry(path, "the file is gone") from None
    if actual != expected:
        raise CorruptCacheEntry(path, f"checksum mismatch: {actual[:12]}... on disk, {expected[:12]}... recorded")


def load_verified(path: Path, load: Callable[[Path], Any], expected: Optional[str] = None) -> Any:
    """``load(path)`` after :func:`verify_entry`; a loader that fails on verified bytes is a bug, not corruption."""
    verify_entry(path, expected)
    return load(path)


def remove_entry(result: Path) -> None:
    """Delete a cached result and its checksum file (a corrupt entry, before it is recomputed)."""
    for path in (Path(result), checksum_path(result)):
        path.unlink(missing_ok=True)


def work_dir_for(out_dir: Union[str, Path], work_dir: Optional[Union[str, Path]] = None) -> Path:
    """The stage cache of a run: ``work_dir`` (``workflow.work_dir``), or ``<out_dir>/.work`` when it is None."""
    return Path(work_dir) if work_dir is not None else Path(out_dir) / DEFAULT_WORK_DIR


def work_dir_lock(work_dir: Path) -> contextlib.AbstractContextManager[Path]:
    """Hold an exclusive lock on ``work_dir`` for one run (``WORK/.lock``, :func:`workflows.locks.folder_lock`).

    The kernel releases it when the process dies, so a killed run never
    leaves a stale lock.

    Raises:
        WorkDirBusy: another live run holds it (the message names the holder).
    """
    return folder_lock(work_dir)


def read_manifest(work_dir: Path) -> dict:
    """The manifest the last finished run wrote (``{}`` when there is none)."""
    path = Path(work_dir) / MANIFEST_NAME
    if not path.is_file():
        return {}
    return json.loads(path.read_text())
