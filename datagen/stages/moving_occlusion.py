"""``moving.occlusion: static_depth``: temporal frames in which a keyframe point is hidden do not count.

A temporal frame t' does not count for x when the point x at D_t^S(x) is
hidden in t' behind a nearer surface: its depth in t' exceeds the frame's
own static depth D_t'^S at the pixel it lands on by more than
``moving.occlusion_tolerance`` (relative). That removes the false e2 of a
parked car that a passing car covers in t-1 or t+1; and where no temporal
frame sees x unoccluded, D_t is the occluder's depth, so e1 and e3 are not
valid there either (:func:`occlusion_validity`).
"""

from __future__ import annotations

from typing import Mapping, Optional

import numpy as np
import torch
import torch.nn.functional as F

from datagen.stages.moving_errors import Device, depth_tensor
from datagen.stages.types import DepthMaps
from datagen.stages.views import KeyframeViews, matrix
from monorec import backproject, normalize_pixels, project, relative_pose


def occluded_in_frames(
    views: KeyframeViews,
    static: torch.Tensor,
    neighbour_static: list[Optional[DepthMaps]],
    tolerance: float,
) -> torch.Tensor:
    """Keyframe pixels hidden in each temporal frame, by the frames' own static depth.

    Args:
        views: the keyframe and its temporal frames.
        static: (1, 1, H, W) D_t^S in metres, 0 where invalid.
        neighbour_static: per temporal frame its :class:`DepthMaps` (only the
            static depth is used), or None when unknown.
        tolerance: relative depth margin; hidden when the projected depth
            exceeds the frame's depth by more than ``tolerance`` times it.

    Returns:
        (F, H, W) bool, True where x is hidden in t' (False where unknown).
    """
    dev = static.device
    _, _, h, w = static.shape
    k = matrix(views.intrinsics, dev)
    points = backproject(static, k)
    out = torch.zeros(len(views.frames), h, w, dtype=torch.bool, device=dev)
    for i, (frame_pose, other) in enumerate(zip(views.frame_poses, neighbour_static)):
        if other is None:
            continue
        pixels, z = project(points, k, relative_pose(matrix(frame_pose, dev), matrix(views.pose, dev)))
        grid = normalize_pixels(pixels.transpose(1, 2).reshape(1, h, w, 2), h, w)
        their = depth_tensor(other.static, other.static_valid, dev)
        # Nearest neighbour: a bilinear mix of a near edge and the background
        # behind it would be neither surface.
        seen = F.grid_sample(their, grid, mode="nearest", padding_mode="zeros", align_corners=False)[0, 0]
        z = z.reshape(h, w)
        out[i] = (seen > 0) & (static[0, 0] > 0) & (z > seen * (1.0 + tolerance))
    return out


def occlusion_masks(
    views: KeyframeViews,
    depth: DepthMaps,
    neighbour_depths: Optional[Mapping[int, DepthMaps]],
    tolerance: float,
    device: Device,
) -> torch.Tensor:
    """The occlusion test of the keyframe against its temporal frames (frames without a depth are not checked).

    Returns:
        (F, H, W) bool on ``device``, True where x is hidden in t'.
    """
    others = [None if neighbour_depths is None else neighbour_depths.get(i) for i in views.frame_ids]
    static = depth_tensor(depth.static, depth.static_valid, device)
    return occluded_in_frames(views, static, others, tolerance)


def occlusion_validity(
    stereo_valid: np.ndarray, temporal_valid: np.ndarray, ratio_valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where no temporal frame sees x unoccluded, e1 and e3 (built on D_t) are not evidence either.

    D_t came from the temporal frames; where every frame that sees x sees
    something in front of it instead, D_t is that occluder's depth, not x's.

    Args:
        stereo_valid: (H, W) bool validity of e1.
        temporal_valid: (H, W) bool validity of e2 (occluded frames already removed).
        ratio_valid: (H, W) bool validity of e3.

    Returns:
        The validity of e1 and of e3, each limited to ``temporal_valid``.
    """
    return stereo_valid & temporal_valid, ratio_valid & temporal_valid
