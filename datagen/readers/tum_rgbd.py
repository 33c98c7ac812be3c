"""The TUM RGB-D layout (``data.layout: tum-rgbd``, docs/tum.md), read as the official MonoRec loader reads it.

```
DATASET/<seq>/rgb.txt           'timestamp path' per colour image ('#' comment lines)
DATASET/<seq>/rgb/*.png         colour images, 640 x 480
DATASET/<seq>/depth.txt         'timestamp path' per depth image (optional: no depth targets)
DATASET/<seq>/depth/*.png       uint16 depth, metres = value * 1.035 / 5000 (0 = unknown)
DATASET/<seq>/groundtruth.txt   'timestamp tx ty tz qx qy qz qw' camera-to-world poses
```
Frame ids are the images' positions in ``rgb.txt`` (0, 1, ...), as the
official loader's ``image_id``. Each image gets the ground truth
interpolated to its time (:mod:`datagen.readers.pose_interpolation`) and the
depth image nearest in time; an image without a pose is left out, one
without a near depth image has no depth target. No stereo frame: the
sequences are monocular.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from datagen.config import DataConfig
from datagen.errors import DatasetError
from datagen.readers.calibration import Calibration
from datagen.readers.names import check_sequence_name
from datagen.readers.pose_interpolation import interpolate_pose, nearest_time
from datagen.readers.poses import read_tum_trajectory
from datagen.readers.sequence import SequenceSource, common_image_size
from datagen.readers.text_files import read_text_file


@dataclass(frozen=True)
class ListedFile:
    """One ``timestamp path`` line of ``rgb.txt`` or ``depth.txt``."""

    stamp: float
    path: Path
    line: int


def find_tum_rgbd_sequence(root: Path, name: str, data: DataConfig) -> SequenceSource:
    """Find and check the files of one TUM RGB-D sequence (metadata only)."""
    name = check_sequence_name(name)
    cfg = data.tum_rgbd
    seq_dir = root / name
    if not seq_dir.is_dir():
        raise DatasetError(f"sequence '{name}' not found (expected {seq_dir} holding {cfg.rgb_list})", root)
    rgb_list = seq_dir / cfg.rgb_list
    images = read_file_list(rgb_list, seq_dir, "colour image list")
    trajectory = read_tum_trajectory(seq_dir / cfg.groundtruth_file)
    left, poses = {}, {}
    for frame_id, entry in enumerate(images):
        pose = interpolate_pose(trajectory, entry.stamp, cfg.max_pose_gap)
        if pose is not None:
            left[frame_id], poses[frame_id] = entry.path, pose
    if not left:
        raise DatasetError(
            f"no image of {rgb_list.name} lies within the ground truth's times "
            f"({trajectory.stamps[0]:.6f} .. {trajectory.stamps[-1]:.6f}) "
            f"between poses at most {cfg.max_pose_gap} s apart",
            trajectory.path,
        )
    depth_list = seq_dir / cfg.depth_list
    gt_depth = nearest_depth(images, left, depth_list, seq_dir, cfg.max_depth_time_difference)
    fx, fy, cx, cy = cfg.intrinsics
    units = cfg.depth_correction / cfg.depth_factor
    notes = []
    if len(left) < len(images):
        notes.append(
            f"{len(images) - len(left)} of {len(images)} images left out: no ground-truth pose "
            f"(outside its times, or in a gap over {cfg.max_pose_gap} s)"
        )
    return SequenceSource(
        name=name,
        root=seq_dir,
        left=left,
        right={},
        poses=poses,
        poses_path=trajectory.path,
        calibration=Calibration(fx, fy, cx, cy, None),
        source_hw=common_image_size(left, "colour", data.convert_grey),
        gt_depth=gt_depth,
        layout="tum-rgbd",
        metadata_files=(rgb_list, depth_list, trajectory.path),
        gt_depth_units=units,
        notes=tuple(notes),
    )


def read_file_list(path: Path, seq_dir: Path, what: str) -> list[ListedFile]:
    """The ``timestamp path`` lines of a TUM list file, in order (``#`` and blank lines skipped).

    Raises:
        DatasetError: missing file, a line that is not ``timestamp path``, a
            path outside the sequence folder or missing, or times that do not increase.
    """
    if not path.is_file():
        raise DatasetError(f"{what} not found", path)
    entries: list[ListedFile] = []
    for number, line in enumerate(read_text_file(path, what).splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 2:
            raise DatasetError(f"expected 'timestamp path', got {line.strip()[:60]!r}", path, number)
        try:
            stamp = float(parts[0])
        except ValueError:
            raise DatasetError(f"non-numeric timestamp {parts[0]!r}", path, number) from None
        relative = PurePosixPath(parts[1])
        if relative.is_absolute() or ".." in relative.parts:
            raise DatasetError(f"path {parts[1]!r} is not inside the sequence folder", path, number)
        file = seq_dir / relative
        if not file.is_file():
            raise DatasetError(f"listed file {parts[1]} not found", path, number)
        if entries and stamp <= entries[-1].stamp:
            raise DatasetError(f"timestamps must increase ({stamp:.6f} after {entries[-1].stamp:.6f})", path, number)
        entries.append(ListedFile(stamp, file, number))
    if not entries:
        raise DatasetError(f"{what} lists no files", path)
    return entries


def nearest_depth(
    images: list[ListedFile], frame_ids, depth_list: Path, seq_dir: Path, max_difference: float
) -> dict[int, Path]:
    """Frame id -> the depth PNG nearest in time, for the frames with one within ``max_difference`` seconds.

    Empty when the depth list is absent (a sequence without depth targets).
    """
    if not depth_list.is_file():
        return {}
    depth = read_file_list(depth_list, seq_dir, "depth image list")
    stamps = np.array([d.stamp for d in depth])
    out = {}
    for frame_id in frame_ids:
        time = images[frame_id].stamp
        j = nearest_time(stamps, time)  # of two equally near the earlier, as the official scan
        if abs(stamps[j] - time) <= max_difference:
            out[frame_id] = depth[j].path
    return out
