"""Point-cloud files: a streaming binary PLY writer, voxel down-sampling, and a reader of what it writes.

The format (version 1 of this project's clouds, docs/pointcloud.md) is a
binary little-endian PLY that Open3D, MeshLab and CloudCompare open::

    ply
    format binary_little_endian 1.0
    comment monorec-datagen point cloud 1
    element vertex N
    property float x          (metres, world frame of the poses)
    property float y
    property float z
    property uchar red
    property uchar green
    property uchar blue
    end_header
    N records of 15 bytes

:class:`PlyWriter` keeps no points in memory: it appends each batch to a
hidden body file beside the final name and, when closed, writes the header
(which needs N) and the body to the final name atomically
(:func:`base.files.atomic_path`), so memory does not grow with the cloud
and a final name never holds a partial cloud. With voxel down-sampling the
writer keeps one 8-byte key per point written (:class:`VoxelFilter`), so
memory grows only with the points written.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path
from typing import Optional, Union

import numpy as np

from base import atomic_path, temp_path_for

PLY_VERSION = 1
VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
HEADER = (
    "ply\n"
    "format binary_little_endian 1.0\n"
    f"comment monorec-datagen point cloud {PLY_VERSION}\n"
    "element vertex {count}\n"
    "property float x\n"
    "property float y\n"
    "property float z\n"
    "property uchar red\n"
    "property uchar green\n"
    "property uchar blue\n"
    "end_header\n"
)
KEY_BITS = 21  # bits per voxel index in a packed key (three fit in an int64)
KEY_RANGE = 1 << (KEY_BITS - 1)  # voxel indices must lie in [-KEY_RANGE, KEY_RANGE)
COPY_BLOCK = 1 << 22  # bytes copied at a time from the body to the final file

PathLike = Union[str, Path]


class VoxelFilter:
    """Keeps the first point that lands in each voxel of side ``size`` metres, over all batches.

    The occupied voxels are one sorted int64 array (8 bytes per point kept);
    a batch is looked up with a binary search and inserted in one pass.

    Args:
        size: voxel side in metres.
    """

    def __init__(self, size: float):
        if not size > 0:
            raise ValueError(f"voxel size must be > 0 metres, got {size}")
        self.size = float(size)
        self._keys = np.zeros(0, np.int64)

    def __len__(self) -> int:
        return len(self._keys)

    def keys(self, points: np.ndarray) -> np.ndarray:
        """(N,) int64 packed voxel index of each (N, 3) point.

        Raises:
            ValueError: a point is too far from the origin for the packed key.
        """
        index = np.floor(points.astype(np.float64) / self.size).astype(np.int64)
        if index.size and (index.min() < -KEY_RANGE or index.max() >= KEY_RANGE):
            raise ValueError(
                f"a point lies more than {KEY_RANGE * self.size:.0f} m from the origin: too far for "
                f"{self.size} m voxels (use a larger --voxel)"
            )
        index += KEY_RANGE
        return (index[:, 0] << (2 * KEY_BITS)) | (index[:, 1] << KEY_BITS) | index[:, 2]

    def select(self, points: np.ndarray) -> np.ndarray:
        """Indices of the (N, 3) points to write: the first of each voxel not seen before, in input order."""
        keys = self.keys(points)
        unique, first = np.unique(keys, return_index=True)
        if not len(self._keys):
            self._keys = unique
            return np.sort(first)
        pos = np.searchsorted(self._keys, unique)
        seen = (pos < len(self._keys)) & (self._keys[np.minimum(pos, len(self._keys) - 1)] == unique)
        # The new keys are sorted and not held yet: one O(n) insert keeps the array sorted.
        self._keys = np.insert(self._keys, pos[~seen], unique[~seen])
        return np.sort(first[~seen])


class PlyWriter:
    """Streams points to a binary PLY; use as a context manager.

    Args:
        path: the final file.
        voxel: voxel side in metres for down-sampling (None: every point).

    Attributes:
        count: points written so far.
        offered: points passed to :meth:`add` (before down-sampling).
    """

    def __init__(self, path: PathLike, voxel: Optional[float] = None):
        self.path = Path(path)
        self.filter = VoxelFilter(voxel) if voxel is not None else None
        self.count = 0
        self.offered = 0
        self._body_path: Optional[Path] = None
        self._body = None

    def __enter__(self) -> "PlyWriter":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._body_path = temp_path_for(self.path, ".body")
        self._body = open(self._body_path, "wb")
        return self

    def add(self, points: np.ndarray, colours: np.ndarray) -> int:
        """Append (N, 3) float32 points (metres) with (N, 3) uint8 RGB colours; returns the points written."""
        if self._body is None:
            raise RuntimeError("PlyWriter.add outside its with-block")
        points, colours = np.asarray(points), np.asarray(colours)
        if points.ndim != 2 or points.shape[1] != 3 or colours.shape != points.shape:
            raise ValueError(f"need (N, 3) points and (N, 3) colours, got {points.shape} and {colours.shape}")
        if colours.dtype != np.uint8:
            raise ValueError(f"colours must be uint8, got {colours.dtype}")
        self.offered += len(points)
        if self.filter is not None and len(points):
            chosen = self.filter.select(points)
            points, colours = points[chosen], colours[chosen]
        records = np.empty(len(points), VERTEX)
        for axis, name in enumerate("xyz"):
            records[name] = points[:, axis]
        for channel, name in enumerate(("red", "green", "blue")):
            records[name] = colours[:, channel]
        records.tofile(self._body)
        self.count += len(records)
        return len(records)

    def __exit__(self, exc_type, exc, tb) -> None:
        body, self._body = self._body, None
        try:
            body.close()
            if exc_type is None:
                with atomic_path(self.path) as tmp, open(tmp, "wb") as out, open(self._body_path, "rb") as src:
                    out.write(HEADER.format(count=self.count).encode("ascii"))
                    shutil.copyfileobj(src, out, COPY_BLOCK)
        finally:
            with contextlib.suppress(FileNotFoundError):
                self._body_path.unlink()


def read_ply(path: PathLike) -> np.ndarray:
    """The vertices of a PLY this module wrote, as a read-only memory map of dtype :data:`VERTEX`.

    Raises:
        ValueError: the file is not such a PLY (the message names it).
    """
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(len(HEADER) + 32)
    end = head.find(b"end_header\n")
    if not head.startswith(b"ply\n") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    lines = head[:end].decode("ascii", "replace").splitlines()
    count_line = [ln for ln in lines if ln.startswith("element vertex ")]
    if not count_line:
        raise ValueError(f"{path}: no 'element vertex' line")
    count = int(count_line[0].split()[2])
    expected = HEADER.format(count=count).encode("ascii")
    if head[: len(expected)] != expected:
        raise ValueError(f"{path}: not a point cloud of this project's format (x y z float, red green blue uchar)")
    size = path.stat().st_size
    if size != len(expected) + count * VERTEX.itemsize:
        raise ValueError(f"{path}: {size} bytes, expected {len(expected) + count * VERTEX.itemsize} for {count} points")
    if count == 0:
        return np.zeros(0, VERTEX)
    return np.memmap(path, VERTEX, mode="r", offset=len(expected), shape=(count,))
