"""The custom layout for users' own stereo videos (docs/custom-datasets.md).

```
DATASET/sequences/<seq>/left/        images; names are frame numbers (000042.png)
                                     or timestamps in seconds (1305031102.175304.png)
DATASET/sequences/<seq>/right/       optional: same names as left/ (absent = monocular)
DATASET/sequences/<seq>/camera.yaml  fx, fy, cx, cy (pixels of these images), baseline (m)
DATASET/sequences/<seq>/poses.txt    KITTI lines (12 values, line i = frame i) or
                                     TUM lines (timestamp tx ty tz qx qy qz qw)
DATASET/sequences/<seq>/times.txt    optional: one timestamp per frame (TUM poses with
                                     numbered images)
DATASET/sequences/<seq>/depth_sparse/, depth_gt/   optional depth PNGs as in KITTI
```
Numbered images keep their numbers as frame ids. Timestamp-named images are
numbered 0, 1, ... in time order, and those numbers are the frame ids.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.config import CustomLayoutConfig, DataConfig
from datagen.errors import DatasetError
from datagen.readers.calibration import read_camera_yaml
from datagen.readers.names import check_sequence_name
from datagen.readers.poses import detect_pose_format, read_kitti_poses, read_tum_poses
from datagen.readers.sequence import IMAGE_SUFFIXES, SequenceSource, check_right_images, common_image_size
from datagen.readers.text_files import read_text_file


def find_custom_sequence(root: Path, name: str, data: DataConfig) -> SequenceSource:
    """Find and check the files of one custom-layout sequence (metadata only)."""
    name = check_sequence_name(name)
    cfg = data.custom
    seq_dir = root / "sequences" / name
    if not seq_dir.is_dir():
        raise DatasetError(f"sequence '{name}' not found (expected {seq_dir})", root)
    left_dir = seq_dir / cfg.left_dir
    if not left_dir.is_dir():
        raise DatasetError("left image folder not found", left_dir)
    left_files = _images(left_dir)
    if not left_files:
        raise DatasetError("no images (.png/.jpg) in the left image folder", left_dir)
    ids, stamps = _frame_ids(left_files, left_dir)
    left = dict(zip(ids, left_files))
    right_dir = seq_dir / cfg.right_dir
    right: dict[int, Path] = {}
    if right_dir.is_dir():
        by_name = {p.name: p for p in _images(right_dir)}
        right = {i: by_name[p.name] for i, p in left.items() if p.name in by_name}
        if by_name:
            check_right_images(left, right, right_dir)
    calibration = read_camera_yaml(seq_dir / cfg.camera_file, need_right=bool(right))
    poses_path = seq_dir / cfg.poses_file
    poses = _poses(poses_path, cfg, left, stamps, seq_dir)
    size = common_image_size(left, "left", data.convert_grey)
    if right and common_image_size(right, "right", data.convert_grey) != size:
        raise DatasetError("right images differ in size from the left images", right_dir)
    return SequenceSource(
        name=name,
        root=seq_dir,
        left=left,
        right=right,
        poses=poses,
        poses_path=poses_path,
        calibration=calibration,
        source_hw=size,
        sparse_depth=_depth(seq_dir / cfg.sparse_depth_dir, left),
        gt_depth=_depth(seq_dir / cfg.gt_depth_dir, left),
        layout="custom",
        # The times file counts even where unused: its state is then stable.
        metadata_files=(seq_dir / cfg.camera_file, poses_path, seq_dir / cfg.times_file),
    )


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _frame_ids(files: list[Path], folder: Path) -> tuple[list[int], "np.ndarray | None"]:
    """Frame ids from numbered names, or time-ordered indices for timestamp names."""
    stems = [p.stem for p in files]
    if all(s.isdigit() for s in stems):
        ids = [int(s) for s in stems]
        if len(set(ids)) != len(ids):
            raise DatasetError("two images have the same frame number", folder)
        return ids, None
    try:
        stamps = np.array([float(s) for s in stems])
    except ValueError:
        bad = next(p for p in files if not _is_float(p.stem))
        raise DatasetError("image name is neither a frame number nor a timestamp", bad) from None
    order = np.argsort(stamps, kind="stable")
    files[:] = [files[i] for i in order]
    return list(range(len(files))), stamps[order]


def _poses(path: Path, cfg: CustomLayoutConfig, left: dict, stamps, seq_dir: Path) -> dict[int, np.ndarray]:
    fmt = detect_pose_format(path) if cfg.pose_format == "auto" else cfg.pose_format
    if fmt == "kitti":
        all_poses = read_kitti_poses(path)
        highest = max(left)
        if highest >= len(all_poses):
            raise DatasetError(f"has {len(all_poses)} poses but frame {highest} needs line {highest + 1}", path)
        return {i: all_poses[i] for i in left}
    pose_stamps, poses = read_tum_poses(path)
    if stamps is None:
        stamps = _times(seq_dir / cfg.times_file, sorted(left))
    out = {}
    for frame_id, stamp in zip(sorted(left), stamps):
        j = int(np.argmin(np.abs(pose_stamps - stamp)))
        if abs(pose_stamps[j] - stamp) > cfg.max_time_difference:
            raise DatasetError(
                f"no pose within {cfg.max_time_difference} s of image time {stamp:.6f} "
                f"(nearest {pose_stamps[j]:.6f}) for frame {frame_id}",
                left[frame_id],
            )
        out[frame_id] = poses[j]
    return out


def _times(path: Path, frame_ids: list[int]) -> np.ndarray:
    if not path.is_file():
        raise DatasetError("TUM poses need image timestamps: name images by time or give this file", path)
    values = []
    for number, line in enumerate(read_text_file(path, "times file").splitlines(), start=1):
        if line.strip():
            try:
                values.append(float(line.split()[0]))
            except ValueError:
                raise DatasetError("non-numeric timestamp", path, number) from None
    if max(frame_ids) >= len(values):
        raise DatasetError(
            f"has {len(values)} timestamps but frame {max(frame_ids)} needs line {max(frame_ids) + 1}", path
        )
    return np.array([values[i] for i in frame_ids])


def _depth(folder: Path, left: dict[int, Path]) -> dict[int, Path]:
    if not folder.is_dir():
        return {}
    return {i: folder / (p.stem + ".png") for i, p in left.items() if (folder / (p.stem + ".png")).is_file()}


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
