"""Point clouds against ground truth: reprojection into a frame (the acceptance figures of docs/pointcloud.md).

Shared by the point-cloud tests and benchmarks/pointcloud.py. The PLY is read
back with ``plyfile`` (an independent reader), the GT depth is the KITTI
annotated encoding (uint16, metres * 256; 0 unknown) at the target size,
the poses and intrinsics come from the dataset's reader.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
from plyfile import PlyData

IN_FRONT = 1.1  # a point is "in front of the GT surface" when z <= 1.1 z_gt
FLOATER = 0.8  # ... and a floater when z < 0.8 z_gt (more than 20% in front)


def read_points(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float64 points and (N, 3) uint8 colours of a PLY, read with plyfile."""
    vertex = PlyData.read(str(path))["vertex"]
    points = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    colours = np.stack([vertex["red"], vertex["green"], vertex["blue"]], axis=1)
    return points, colours


@dataclass
class Reprojection:
    """Points of a cloud seen from one frame.

    Attributes:
        points: points of the cloud.
        visible: of them, in front of the camera and inside the image.
        compared: of those, on a pixel with GT depth.
        in_front: of those, with z <= 1.1 z_gt (not hidden behind the GT surface).
        median_rel: median |z / z_gt - 1| over ``in_front``.
        floaters: share of ``in_front`` with z < 0.8 z_gt.
        on_moving: share of ``visible`` points on GT moving pixels (None without a moving mask).
    """

    points: int
    visible: int
    compared: int
    in_front: int
    median_rel: float
    floaters: float
    on_moving: Optional[float]


def reproject(
    points: np.ndarray,
    pose: np.ndarray,
    intrinsics: np.ndarray,
    gt_depth: np.ndarray,
    moving: Optional[np.ndarray] = None,
) -> Reprojection:
    """Project world ``points`` into a frame and compare with its GT depth.

    Args:
        points: (N, 3) world points, metres.
        pose: (4, 4) camera-to-world of the frame.
        intrinsics: (4, 4) at the GT's size.
        gt_depth: (H, W) metres, 0 unknown.
        moving: (H, W) bool GT moving pixels, or None.
    """
    world_to_cam = np.linalg.inv(pose.astype(np.float64))
    cam = points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    z = cam[:, 2]
    h, w = gt_depth.shape
    ahead = z > 1e-3
    u = np.full(len(z), -1, np.int64)
    v = np.full(len(z), -1, np.int64)
    u[ahead] = np.rint(intrinsics[0, 0] * cam[ahead, 0] / z[ahead] + intrinsics[0, 2]).astype(np.int64)
    v[ahead] = np.rint(intrinsics[1, 1] * cam[ahead, 1] / z[ahead] + intrinsics[1, 2]).astype(np.int64)
    visible = ahead & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    zv, uv, vv = z[visible], u[visible], v[visible]
    gt = gt_depth[vv, uv]
    has_gt = gt > 0
    ratio = zv[has_gt] / gt[has_gt]
    front = ratio <= IN_FRONT
    rel = np.abs(ratio[front] - 1)
    on_moving = None if moving is None else float(moving[vv, uv].mean()) if len(vv) else 0.0
    return Reprojection(
        points=len(points),
        visible=int(visible.sum()),
        compared=int(has_gt.sum()),
        in_front=int(front.sum()),
        median_rel=float(np.median(rel)) if len(rel) else float("nan"),
        floaters=float((ratio[front] < FLOATER).mean()) if front.any() else float("nan"),
        on_moving=on_moving,
    )


def gt_depth_of(dataset: Path, sequence: str, frame_id: int, reader) -> np.ndarray:
    """(H, W) GT depth in metres at the reader's target size (0 unknown), from the annotated-depth PNG."""
    frame = reader.read_frame(frame_id)
    inv = frame.gt_inv_depth
    if inv is None:
        raise FileNotFoundError(f"{dataset}: no GT depth for sequence {sequence}, frame {frame_id}")
    return np.where(inv > 0, 1.0 / np.maximum(inv, 1e-12), 0.0)


def gt_moving_of(dataset: Path, sequence: str, frame_id: int) -> np.ndarray:
    """(H, W) bool GT moving pixels of a ``datagen synth`` scene."""
    return np.load(Path(dataset) / "gt" / sequence / "moving" / f"{frame_id:06d}.npy")
