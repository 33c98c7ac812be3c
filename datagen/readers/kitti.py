"""The KITTI Odometry layout.

```
DATASET/sequences/<seq>/image_2/<frame:06d>.png   left colour images
DATASET/sequences/<seq>/image_3/<frame:06d>.png   right colour images (optional: monocular)
DATASET/sequences/<seq>/calib.txt                 P2 (and P3 for stereo)
DATASET/sequences/<seq>/times.txt                 timestamps (not needed by the pipeline)
DATASET/<poses>/<seq>.txt                         poses, line i = frame i (poses or poses_dvso)
DATASET/sequences/<seq>/image_depth_sparse/       optional DVSO depth
DATASET/sequences/<seq>/image_depth_annotated/    optional annotated LiDAR depth
```
Frame ids come from the image file names and index the poses file by line.
"""

from __future__ import annotations

from pathlib import Path

from datagen.config import DataConfig
from datagen.errors import DatasetError
from datagen.readers.calibration import read_kitti_calib
from datagen.readers.names import check_sequence_name
from datagen.readers.poses import read_kitti_poses
from datagen.readers.sequence import (
    SequenceSource,
    check_right_images,
    common_image_size,
    depth_files,
    list_frame_images,
)


def find_kitti_sequence(root: Path, name: str, data: DataConfig) -> SequenceSource:
    """Find and check the files of one KITTI Odometry sequence (metadata only)."""
    name = check_sequence_name(name)
    seq_dir = root / "sequences" / name
    if not seq_dir.is_dir():
        raise DatasetError(f"sequence '{name}' not found (expected {seq_dir}); found: {_available(root)}", root)
    left_dir = seq_dir / data.left_dir
    if not left_dir.is_dir():
        raise DatasetError("left image folder not found", left_dir)
    left = list_frame_images(left_dir, "left")
    if not left:
        raise DatasetError("no images (.png/.jpg) in the left image folder", left_dir)
    right_dir = seq_dir / data.right_dir
    right = list_frame_images(right_dir, "right") if right_dir.is_dir() else {}
    check_right_images(left, right, right_dir)
    right = {i: p for i, p in right.items() if i in left}

    calib_path = seq_dir / "calib.txt"
    calibration = read_kitti_calib(calib_path, need_right=bool(right))
    poses_path = root / data.poses / f"{name}.txt"
    all_poses = read_kitti_poses(poses_path)
    highest = max(left)
    if highest >= len(all_poses):
        raise DatasetError(
            f"has {len(all_poses)} poses but frame {highest} needs line {highest + 1} "
            f"(line i holds the pose of frame i-1)",
            poses_path,
        )
    size = common_image_size(left, "left", data.convert_grey)
    if right:
        right_size = common_image_size(right, "right", data.convert_grey)
        if right_size != size:
            raise DatasetError(
                f"right images are {right_size[1]}x{right_size[0]}, left images {size[1]}x{size[0]}", right_dir
            )
    return SequenceSource(
        name=name,
        root=seq_dir,
        left=left,
        right=right,
        poses={i: all_poses[i] for i in left},
        poses_path=poses_path,
        calibration=calibration,
        source_hw=size,
        sparse_depth=depth_files(seq_dir / data.sparse_depth_dir, left),
        gt_depth=depth_files(seq_dir / data.gt_depth_dir, left),
        layout="kitti",
        metadata_files=(calib_path, poses_path),
    )


def _available(root: Path) -> str:
    seqs = root / "sequences"
    names = sorted(p.name for p in seqs.iterdir() if p.is_dir()) if seqs.is_dir() else []
    return ", ".join(names) if names else f"nothing ({seqs} is empty or missing)"
