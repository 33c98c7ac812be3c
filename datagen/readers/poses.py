"""Pose files: KITTI (row-major 3 x 4 per line) and TUM (``t tx ty tz qx qy qz qw``).

All poses are camera-to-world 4 x 4 matrices of the left camera, float64 here;
readers hand them on as float32 like the official loader.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.errors import DatasetError
from datagen.readers.text_files import read_text_file

# A rotation whose R^T R deviates from I by more than this is not rigid. KITTI
# files are written with 6-7 significant digits, so 1e-4 leaves ample room.
RIGIDITY_TOLERANCE = 1e-4


def check_rigid(pose: np.ndarray, path: Path, line: int) -> None:
    """Raise unless ``pose`` (4, 4) is finite with a proper rotation."""
    if not np.all(np.isfinite(pose)):
        raise DatasetError("pose has non-finite values", path, line)
    r = pose[:3, :3]
    err = np.abs(r.T @ r - np.eye(3)).max()
    if err > RIGIDITY_TOLERANCE or np.linalg.det(r) < 0:
        raise DatasetError(f"pose is not rigid (|R^T R - I| = {err:.2e}, det R = {np.linalg.det(r):.4f})", path, line)


def read_kitti_poses(path: Path) -> np.ndarray:
    """All poses of a KITTI poses file, line i = frame i.

    Returns:
        (N, 4, 4) float64 camera-to-world.
    """
    if not path.is_file():
        raise DatasetError("poses file not found", path)
    poses = []
    for number, line in enumerate(read_text_file(path, "poses file").splitlines(), start=1):
        if not line.strip():
            raise DatasetError("empty line (line i must hold the pose of frame i-1)", path, number)
        pose = np.eye(4)
        pose[:3, :] = _floats(line, 12, path, number).reshape(3, 4)
        check_rigid(pose, path, number)
        poses.append(pose)
    if not poses:
        raise DatasetError("poses file is empty", path)
    return np.stack(poses)


@dataclass(frozen=True)
class TumTrajectory:
    """A TUM trajectory file as read: times, positions and unit quaternions, one entry per pose line.

    Attributes:
        path: the file.
        stamps: (N,) float64 seconds, strictly increasing.
        positions: (N, 3) float64 ``tx ty tz``.
        quaternions: (N, 4) float64 unit ``qx qy qz qw`` (Hamilton).
        lines: (N,) the 1-based line number of each entry (for messages).
    """

    path: Path
    stamps: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    lines: np.ndarray

    def matrix(self, i: int) -> np.ndarray:
        """(4, 4) float64 camera-to-world of entry ``i``."""
        pose = np.eye(4)
        pose[:3, :3] = quaternion_to_matrix(self.quaternions[i])
        pose[:3, 3] = self.positions[i]
        return pose


def read_tum_trajectory(path: Path) -> TumTrajectory:
    """A TUM trajectory: ``timestamp tx ty tz qx qy qz qw`` per line, ``#`` comments and blank lines skipped.

    Raises:
        DatasetError: missing file, a line without 8 numbers, a quaternion not of unit length
            (|q| off by more than 1e-2), a non-rigid pose, no pose, or times that do not increase.
    """
    if not path.is_file():
        raise DatasetError("poses file not found", path)
    stamps, positions, quaternions, lines = [], [], [], []
    for number, line in enumerate(read_text_file(path, "poses file").splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        v = _floats(line, 8, path, number)
        q = v[4:8]
        norm = np.linalg.norm(q)
        if not np.isfinite(norm) or abs(norm - 1.0) > 1e-2:
            raise DatasetError(f"quaternion is not unit length (|q| = {norm:.4f})", path, number)
        pose = np.eye(4)
        pose[:3, :3] = quaternion_to_matrix(q / norm)
        pose[:3, 3] = v[1:4]
        check_rigid(pose, path, number)
        stamps.append(v[0])
        positions.append(v[1:4])
        quaternions.append(q / norm)
        lines.append(number)
    if not stamps:
        raise DatasetError("poses file has no poses", path)
    stamps_arr = np.array(stamps)
    if np.any(np.diff(stamps_arr) <= 0):
        bad = int(np.argmax(np.diff(stamps_arr) <= 0)) + 1
        raise DatasetError(f"timestamps must increase (entry {bad + 1})", path, lines[bad])
    return TumTrajectory(path, stamps_arr, np.array(positions), np.array(quaternions), np.array(lines))


def read_tum_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A TUM trajectory (:func:`read_tum_trajectory`) as matrices.

    Returns:
        timestamps (N,) float64 seconds, sorted; poses (N, 4, 4) float64.
    """
    trajectory = read_tum_trajectory(path)
    return trajectory.stamps, np.stack([trajectory.matrix(i) for i in range(len(trajectory.stamps))])


def detect_pose_format(path: Path) -> str:
    """'kitti' (12 values per line) or 'tum' (8 values per line)."""
    if not path.is_file():
        raise DatasetError("poses file not found", path)
    for number, line in enumerate(read_text_file(path, "poses file").splitlines(), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            n = len(line.split())
            if n == 12:
                return "kitti"
            if n == 8:
                return "tum"
            raise DatasetError(f"cannot tell the pose format: {n} values (KITTI has 12, TUM 8)", path, number)
    raise DatasetError("poses file is empty", path)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (qx, qy, qz, qw), Hamilton convention, to a 3 x 3 rotation."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def path_length(poses: np.ndarray) -> float:
    """Length in metres of the polyline through the camera centres of (N, 4, 4) poses."""
    if len(poses) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).sum())


def _floats(line: str, count: int, path: Path, number: int) -> np.ndarray:
    parts = line.split()
    if len(parts) != count:
        raise DatasetError(f"expected {count} values, got {len(parts)}", path, number)
    try:
        return np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise DatasetError("non-numeric value", path, number) from None
