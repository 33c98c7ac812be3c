"""Copy the planned annotated-depth PNGs out of the archive byte for byte, and summarise each sequence.

Members are read from the zip without unpacking it; each PNG is written
atomically (:func:`base.atomic_path`) under
``DATASET/sequences/<seq>/<folder>/<frame:06d>.png``. A file already there
with the member's size and CRC-32 (the archive's own checksum of the
member's bytes) is left as it is, so a rerun after an interruption copies
only what is missing.
"""

from __future__ import annotations

import shutil
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Union

from base import atomic_path, remove_temp_files
from datagen.errors import DatasetError
from datagen.kitti_import.drives import ODOMETRY_DRIVES, odometry_file_name
from datagen.kitti_import.members import DepthCopy, ImportPlan
from datagen.readers.sequence import IMAGE_SUFFIXES, depth_files

READ_BLOCK = 1 << 20  # bytes read at a time when checksumming a file already there
# What zipfile raises for a damaged member (CRC mismatch, bad header, truncated or corrupt data,
# an unsupported compression method, an encrypted member).
MEMBER_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError)


@dataclass
class CopyCounts:
    """What the copy did for one sequence: files written, and files already there with the member's bytes."""

    written: int = 0
    unchanged: int = 0
    replaced: int = 0  # of the written ones: a file with other bytes was there


@dataclass(frozen=True)
class SequenceSummary:
    """One sequence after an import.

    Attributes:
        sequence: odometry sequence name.
        drive: its raw drive.
        parts: the archive parts its files came from (``train``, ``val``).
        frames: the odometry frames the archive holds for it, sorted.
        counts: what the copy did.
        images: frames of its left images, None when the image folder is absent.
        without_gt: frames of ``images`` with no depth PNG in the folder (after the import), sorted.
    """

    sequence: str
    drive: str
    parts: tuple[str, ...]
    frames: tuple[int, ...]
    counts: CopyCounts
    images: Optional[frozenset[int]]
    without_gt: tuple[int, ...]


def open_archive(path: Union[str, Path]) -> zipfile.ZipFile:
    """Open the depth archive for reading.

    Raises:
        DatasetError: the path is no file, or the file is not a zip archive.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError("archive not found (expected KITTI's data_depth_annotated.zip)", path)
    try:
        return zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise DatasetError(f"not a zip archive ({exc})", path) from None


def target_folder(dataset: Path, sequence: str, folder: str) -> Path:
    """``DATASET/sequences/<sequence>/<folder>``: where a sequence's depth PNGs go."""
    return dataset / "sequences" / sequence / folder


def copy_planned(
    archive: zipfile.ZipFile,
    plan: ImportPlan,
    dataset: Path,
    folder: str,
    on_file: Callable[[], None] = lambda: None,
) -> dict[str, CopyCounts]:
    """Copy every planned member (archive order) unless the file is already there with its bytes.

    Args:
        archive: the open depth archive.
        plan: its :func:`~datagen.kitti_import.members.plan_import`.
        dataset: the dataset root.
        folder: the depth folder's name inside each sequence.
        on_file: called after each member (progress).

    Returns:
        Sequence name -> what was done, for every sequence with a planned member.

    Raises:
        DatasetError: a member cannot be read (damaged archive); the files
            copied before it stay, complete.
    """
    counts: dict[str, CopyCounts] = {}
    sequences = sorted({c.sequence for c in plan.copies})
    # The leftovers of a writer killed mid-file (hidden, never under a final name).
    remove_temp_files(*(target_folder(dataset, s, folder) for s in sequences))
    for copy in plan.copies:
        seq_counts = counts.setdefault(copy.sequence, CopyCounts())
        info = archive.getinfo(copy.member)
        target = target_folder(dataset, copy.sequence, folder) / odometry_file_name(copy.frame)
        if target.is_file() and file_matches_member(target, info):
            seq_counts.unchanged += 1
        else:
            if target.exists():
                seq_counts.replaced += 1
            copy_member(archive, info, target)
            seq_counts.written += 1
        on_file()
    return counts


def file_matches_member(path: Path, info: zipfile.ZipInfo) -> bool:
    """Whether ``path`` holds the member's bytes: the same size and CRC-32."""
    if path.stat().st_size != info.file_size:
        return False
    crc = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(READ_BLOCK), b""):
            crc = zlib.crc32(block, crc)
    return crc == info.CRC


def copy_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, target: Path) -> None:
    """Write the member's bytes, unchanged, to ``target`` atomically (zipfile checks the CRC at the end)."""
    with atomic_path(target) as tmp:
        try:
            with archive.open(info) as src, open(tmp, "wb") as dst:
                shutil.copyfileobj(src, dst, READ_BLOCK)
        except MEMBER_READ_ERRORS as exc:
            raise DatasetError(f"member {info.filename!r} cannot be read: {exc}", archive.filename) from None


def summarize(
    plan: ImportPlan, counts: dict[str, CopyCounts], dataset: Path, folder: str, image_dir: str
) -> list[SequenceSummary]:
    """A summary per sequence the archive holds files for, in sequence order.

    Args:
        plan: the import's plan.
        counts: :func:`copy_planned`'s result.
        dataset: the dataset root.
        folder: the depth folder's name.
        image_dir: the left image folder's name (``data.left_dir``), whose frames
            are checked for a depth PNG.
    """
    by_sequence: dict[str, list[DepthCopy]] = {}
    for copy in plan.copies:
        by_sequence.setdefault(copy.sequence, []).append(copy)
    drives = {d.sequence: d.drive for d in ODOMETRY_DRIVES}
    summaries = []
    for sequence in sorted(by_sequence):
        copies = by_sequence[sequence]
        images = image_frames(dataset / "sequences" / sequence / image_dir)
        present = depth_files(target_folder(dataset, sequence, folder), images or ())
        without_gt = tuple(sorted(set(images or ()) - set(present)))
        summaries.append(
            SequenceSummary(
                sequence=sequence,
                drive=drives[sequence],
                parts=tuple(sorted({c.part for c in copies})),
                frames=tuple(sorted(c.frame for c in copies)),
                counts=counts.get(sequence, CopyCounts()),
                images=images,
                without_gt=without_gt,
            )
        )
    return summaries


def image_frames(folder: Path) -> Optional[frozenset[int]]:
    """Frame numbers of the numbered images in ``folder``; None when it is absent or holds no image.

    Lenient on purpose: a summary line, not a dataset check (``datagen check`` names odd files).
    """
    if not folder.is_dir():
        return None
    frames = frozenset(int(p.stem) for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.stem.isdigit())
    return frames or None


def missing_sequences(summaries: list[SequenceSummary]) -> list[str]:
    """Sequences of the odometry table the archive holds no file for (03 is not in KITTI's depth benchmark)."""
    found = {s.sequence for s in summaries}
    return [d.sequence for d in ODOMETRY_DRIVES if d.sequence not in found]
