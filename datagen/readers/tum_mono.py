"""The TUM-Mono VO layout with DSO poses (``data.layout: tum-mono``, docs/tum.md), as the official loader reads it.

```
DATASET/<seq>/images/<id:05d>.jpg   rectified images (8-bit grey; repeated to 3 channels)
DATASET/<seq>/times.txt             'id time exposure' per image
DATASET/<seq>/camera.txt            first line '[MODEL] fx fy cx cy', relative to width and height
DATASET/<seq>/pcalib.txt            the camera response, 256 values; pixels go through its inverse
DATASET/<seq>/result.txt            DSO's 'time tx ty tz qx qy qz qw' camera-to-world poses
```
Frame ids are the image ids of ``times.txt`` (the file names). Each pose
goes to the image with the same time; images without a pose (before DSO
initialised, or dropped by it) are left out, so their neighbours are no
samples. Translations are multiplied by ``data.tum_mono.pose_scale``. No
depth targets, no stereo frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.config import DataConfig
from datagen.errors import DatasetError
from datagen.readers.calibration import read_relative_camera
from datagen.readers.names import check_sequence_name
from datagen.readers.pose_interpolation import nearest_time
from datagen.readers.poses import TumTrajectory, read_tum_trajectory
from datagen.readers.response import inverse_response, read_response
from datagen.readers.sequence import SequenceSource, common_image_size, list_frame_images
from datagen.readers.text_files import read_text_file
from datagen.tum_config import TumMonoConfig


def find_tum_mono_sequence(root: Path, name: str, data: DataConfig) -> SequenceSource:
    """Find and check the files of one TUM-Mono sequence (metadata only)."""
    name = check_sequence_name(name)
    cfg = data.tum_mono
    seq_dir = root / name
    if not seq_dir.is_dir():
        raise DatasetError(f"sequence '{name}' not found (expected {seq_dir} holding {cfg.images_dir}/)", root)
    images_dir = seq_dir / cfg.images_dir
    if not images_dir.is_dir():
        raise DatasetError("image folder not found (unpack images.zip and rectify the images first)", images_dir)
    images = list_frame_images(images_dir, "TUM-Mono")
    times = read_times(seq_dir / cfg.times_file)
    trajectory = read_tum_trajectory(seq_dir / cfg.poses_file)
    poses = poses_by_image(trajectory, times, cfg)
    missing = sorted(set(poses) - set(images))
    if missing:
        raise DatasetError(f"frame {missing[0]} has a pose but no image ({len(missing)} such frame(s))", images_dir)
    left = {i: images[i] for i in sorted(poses)}
    size = common_image_size(left, "TUM-Mono", convert_grey=True)
    notes = []
    if len(left) < len(images):
        notes.append(f"{len(images) - len(left)} of {len(images)} images left out: no pose in {cfg.poses_file}")
    if cfg.pose_scale != 1.0:
        notes.append(f"pose translations x {cfg.pose_scale} (data.tum_mono.pose_scale)")
    pcalib = seq_dir / cfg.pcalib_file
    return SequenceSource(
        name=name,
        root=seq_dir,
        left=left,
        right={},
        poses=poses,
        poses_path=trajectory.path,
        calibration=read_relative_camera(seq_dir / cfg.camera_file, size),
        source_hw=size,
        layout="tum-mono",
        metadata_files=(seq_dir / cfg.times_file, trajectory.path, seq_dir / cfg.camera_file, pcalib),
        grey_images=True,
        response=inverse_response(read_response(pcalib)),
        notes=tuple(notes),
    )


def read_times(path: Path) -> dict[int, float]:
    """Image id -> time (seconds) from ``times.txt`` (``id time [exposure]`` per line; exposure unused).

    Raises:
        DatasetError: missing file, a bad line, an id twice, or times that do not increase with the ids.
    """
    if not path.is_file():
        raise DatasetError("times file not found ('id time exposure' per image)", path)
    times: dict[int, float] = {}
    last = None  # (id, time) of the previous line
    for number, line in enumerate(read_text_file(path, "times file").splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        try:
            frame_id, time = int(parts[0]), float(parts[1])
        except (ValueError, IndexError):
            raise DatasetError(f"expected 'id time exposure', got {line.strip()[:60]!r}", path, number) from None
        if frame_id in times:
            raise DatasetError(f"image id {frame_id} listed twice", path, number)
        if last is not None and (frame_id < last[0] or time <= last[1]):
            raise DatasetError("ids and times must increase line by line", path, number)
        times[frame_id], last = time, (frame_id, time)
    if not times:
        raise DatasetError("times file lists no images", path)
    return times


def poses_by_image(trajectory: TumTrajectory, times: dict[int, float], cfg: TumMonoConfig) -> dict[int, np.ndarray]:
    """Frame id -> (4, 4) float64 pose: each trajectory entry goes to the image with its time.

    Raises:
        DatasetError: a pose with no image within ``cfg.max_time_difference``
            seconds (naming the line), or two poses for one image.
    """
    ids = np.array(list(times))
    stamps = np.array([times[i] for i in ids])
    poses: dict[int, np.ndarray] = {}
    for k, time in enumerate(trajectory.stamps):
        j = nearest_time(stamps, time)
        line = int(trajectory.lines[k])
        if abs(stamps[j] - time) > cfg.max_time_difference:
            raise DatasetError(
                f"no image time within {cfg.max_time_difference} s of pose time {time:.6f} "
                f"(nearest: image {ids[j]} at {stamps[j]:.6f})",
                trajectory.path,
                line,
            )
        frame_id = int(ids[j])
        if frame_id in poses:
            raise DatasetError(f"a second pose for image {frame_id}", trajectory.path, line)
        pose = trajectory.matrix(k)
        pose[:3, 3] *= cfg.pose_scale
        poses[frame_id] = pose
    return poses
