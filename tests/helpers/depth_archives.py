"""Test-made ``data_depth_annotated.zip`` archives with KITTI's member names (tests/datagen/kitti_import, cli)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image

DRIVE_07 = "2011_09_30_drive_0027"  # sequence 07, raw frames 0 - 1100
DRIVE_08 = "2011_09_30_drive_0028"  # sequence 08, raw frames 1100 - 5170
DRIVE_00 = "2011_10_03_drive_0027"  # sequence 00, raw frames 0 - 4540
UNKNOWN_DRIVE = "2011_09_26_drive_0001"  # a raw drive of no odometry sequence


def member_name(part: str, drive: str, raw_frame: int, camera: int = 2) -> str:
    """``<part>/<drive>_sync/proj_depth/groundtruth/image_0<camera>/<raw_frame:010d>.png``."""
    return f"{part}/{drive}_sync/proj_depth/groundtruth/image_0{camera}/{raw_frame:010d}.png"


def depth_png(seed: int, size=(5, 7)) -> bytes:
    """A real 16-bit single-channel PNG (KITTI's depth * 256 encoding), different for each seed."""
    rng = np.random.default_rng(seed)
    values = rng.integers(0, 65535, size=size, dtype=np.uint16)
    buf = io.BytesIO()
    Image.fromarray(values).save(buf, format="PNG")
    return buf.getvalue()


def write_archive(path: Path, members: dict[str, bytes], directories: bool = True) -> Path:
    """Write ``members`` (name -> bytes, in order) as a deflated zip, with directory entries like KITTI's."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        written_dirs: set[str] = set()
        for name, data in members.items():
            if directories:
                parts = name.split("/")[:-1]
                for i in range(1, len(parts) + 1):
                    folder = "/".join(parts[:i]) + "/"
                    if folder not in written_dirs:
                        zf.writestr(folder, b"")
                        written_dirs.add(folder)
            zf.writestr(name, data)
    return path


def mixed_members() -> dict[str, bytes]:
    """Both parts, drive 0028 below / at / above 1100 and past 5170, image_03, an unknown drive.

    What it becomes: 07 frames 5 6 7 (val), 08 frames 0 1 4070 (raw 1100 1101 5170),
    00 frames 5 6 (train); skipped: 2 image_03, 2 outside (08 raw 1099 and 5171),
    2 of the unknown drive.
    """
    names = [
        member_name("train", DRIVE_08, 1099),
        member_name("train", DRIVE_08, 1100),
        member_name("train", DRIVE_08, 1101),
        member_name("train", DRIVE_08, 5170),
        member_name("train", DRIVE_08, 5171),
        member_name("train", DRIVE_08, 1100, camera=3),
        member_name("train", DRIVE_00, 5),
        member_name("train", DRIVE_00, 6),
        member_name("train", UNKNOWN_DRIVE, 5),
        member_name("train", UNKNOWN_DRIVE, 5, camera=3),
        member_name("val", DRIVE_07, 5),
        member_name("val", DRIVE_07, 6),
        member_name("val", DRIVE_07, 7),
        member_name("val", DRIVE_07, 5, camera=3),
    ]
    return {name: depth_png(seed) for seed, name in enumerate(names)}


# member of mixed_members() -> the file it becomes under DATASET/sequences/
MIXED_TARGETS = {
    member_name("train", DRIVE_08, 1100): "08/{folder}/000000.png",
    member_name("train", DRIVE_08, 1101): "08/{folder}/000001.png",
    member_name("train", DRIVE_08, 5170): "08/{folder}/004070.png",
    member_name("train", DRIVE_00, 5): "00/{folder}/000005.png",
    member_name("train", DRIVE_00, 6): "00/{folder}/000006.png",
    member_name("val", DRIVE_07, 5): "07/{folder}/000005.png",
    member_name("val", DRIVE_07, 6): "07/{folder}/000006.png",
    member_name("val", DRIVE_07, 7): "07/{folder}/000007.png",
}


def files_under(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones included): relative path -> bytes."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
