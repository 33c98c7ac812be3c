"""``datagen import-kitti-depth``: KITTI's annotated depth (raw-drive names) into the odometry layout.

Reads ``data_depth_annotated.zip`` without unpacking it and copies each
left-camera PNG, bytes unchanged, to
``DATASET/sequences/<seq>/<folder>/<frame:06d>.png`` (docs/kitti.md). The
archive's names are all checked first: not a zip, another layout or a name
that would leave the dataset folder stops it with exit code 2 before a file
is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from base import CommandError, Progress
from datagen.config import DataConfig
from datagen.errors import DatasetError
from datagen.kitti_import.copy_depth import (
    SequenceSummary,
    copy_planned,
    missing_sequences,
    open_archive,
    summarize,
    target_folder,
)
from datagen.kitti_import.drives import DRIVES_BY_NAME
from datagen.kitti_import.members import ImportPlan, plan_import
from datagen.readers.names import check_sequence_name

DEFAULTS = DataConfig()  # the folder names the readers look in (data.gt_depth_dir, data.left_dir)
MAX_RANGES = 8  # frame ranges listed per line; the rest are counted


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``import-kitti-depth`` to the ``datagen`` parser."""
    p = sub.add_parser(
        "import-kitti-depth",
        help="copy KITTI's annotated depth into the odometry layout",
        description="Copy the left-camera PNGs of KITTI's data_depth_annotated.zip (train/ and val/, raw-drive "
        "names) into DATASET/sequences/<seq>/<folder>/ under odometry frame names, bytes unchanged, as the "
        "official MonoRec script does (sequence 08 starts at raw frame 1100). Reads the zip without unpacking "
        "it; a rerun copies only what is missing. Prints a summary per sequence.",
    )
    p.add_argument("--archive", type=Path, required=True, help="KITTI's data_depth_annotated.zip")
    p.add_argument("--dataset", type=Path, required=True, help="KITTI odometry root (holding sequences/)")
    p.add_argument(
        "--folder",
        default=DEFAULTS.gt_depth_dir,
        help=f"depth folder inside each sequence (default {DEFAULTS.gt_depth_dir}: data.gt_depth_dir)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``import-kitti-depth``: check the archive's names, copy, print the summary."""
    folder = _plain_folder(args.folder)
    with open_archive(args.archive) as archive:
        plan = plan_import(archive.namelist(), args.archive)
        if not args.dataset.is_dir():
            raise DatasetError("dataset folder not found (the KITTI odometry root, holding sequences/)", args.dataset)
        with Progress("import depth", len(plan.copies)) as bar:
            counts = copy_planned(archive, plan, args.dataset, folder, bar.advance)
    summaries = summarize(plan, counts, args.dataset, folder, DEFAULTS.left_dir)
    print(format_summary(args.archive, summaries, plan, args.dataset, folder))
    return 0


def _plain_folder(name: str) -> str:
    try:
        return check_sequence_name(name)
    except DatasetError:
        raise CommandError(f"--folder {name!r} is not a plain folder name (no path separators, '.' or '..')") from None


def format_summary(
    archive: Path, summaries: list[SequenceSummary], plan: ImportPlan, dataset: Path, folder: str
) -> str:
    """The command's report: a block per sequence, what was skipped, and the total."""
    lines = [
        f"archive {archive}: {plan.members} depth PNGs, {len(plan.copies)} of them left-camera frames of a sequence"
    ]
    for s in summaries:
        lines += format_sequence(s, dataset, folder)
    lines += format_skipped(plan)
    missing = missing_sequences(summaries)
    if missing:
        lines.append(f"no depth in the archive for sequence(s) {' '.join(missing)}")
    written = sum(s.counts.written for s in summaries)
    unchanged = sum(s.counts.unchanged for s in summaries)
    lines.append(
        f"ok: {written + unchanged} depth PNGs in {target_folder(dataset, '<seq>', folder)} "
        f"({written} written, {unchanged} already there)"
    )
    return "\n".join(lines)


def format_sequence(s: SequenceSummary, dataset: Path, folder: str) -> list[str]:
    """The lines of one sequence: where its files came from, how many, which frames, images without depth."""
    c = s.counts
    first, last = s.frames[0], s.frames[-1]
    raw = DRIVES_BY_NAME[s.drive].first_raw
    replaced = f", {c.replaced} of them replacing a file with other bytes" if c.replaced else ""
    lines = [
        f"sequence {s.sequence} ({'/'.join(s.parts)}/{s.drive}_sync -> {target_folder(dataset, s.sequence, folder)})",
        f"  files         {len(s.frames)} ({c.written} written{replaced}, {c.unchanged} already there)",
        f"  frames        {first} .. {last} (raw {first + raw} .. {last + raw})",
    ]
    if s.images is None:
        lines.append(f"  without GT    no images in {DEFAULTS.left_dir}/ to compare with")
    elif s.without_gt:
        lines.append(
            f"  without GT    {len(s.without_gt)} of {len(s.images)} images ({DEFAULTS.left_dir}): "
            f"{format_ranges(s.without_gt)}"
        )
    else:
        lines.append(f"  without GT    none of {len(s.images)} images ({DEFAULTS.left_dir})")
    return lines


def format_skipped(plan: ImportPlan) -> list[str]:
    """The skipped members, one line per reason (none when nothing was skipped)."""
    lines = []
    if plan.other_camera:
        lines.append(f"skipped       {plan.other_camera} image_03 files (right camera)")
    if plan.outside_range:
        outside = sum(len(f) for f in plan.outside_range.values())
        where = "; ".join(f"{seq}: raw {format_ranges(sorted(f))}" for seq, f in sorted(plan.outside_range.items()))
        lines.append(f"skipped       {outside} files outside their sequence's raw frames ({where})")
    if plan.unknown_drives:
        drives = ", ".join(f"{d} ({n})" for d, n in sorted(plan.unknown_drives.items()))
        lines.append(
            f"skipped       {sum(plan.unknown_drives.values())} files of drives not in the odometry table: {drives}"
        )
    return lines


def format_ranges(frames) -> str:
    """``0-4 8 10-12``: sorted frame numbers as ranges, at most ``MAX_RANGES`` then ``(+N more)``."""
    ranges: list[list[int]] = []
    for f in frames:
        if ranges and f == ranges[-1][1] + 1:
            ranges[-1][1] = f
        else:
            ranges.append([f, f])
    text = " ".join(str(a) if a == b else f"{a}-{b}" for a, b in ranges[:MAX_RANGES])
    return text + (f" (+{len(ranges) - MAX_RANGES} more ranges)" if len(ranges) > MAX_RANGES else "")
