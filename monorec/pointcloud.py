"""Dense point clouds from depth maps: which pixels to keep, and their world-frame points and colours.

The conventions follow the official ``create_pointcloud.py`` and its configs
(``configs/test/pointcloud_monorec.json``), read for conventions only:

* depth between :data:`OFFICIAL_MIN_DEPTH` and :data:`OFFICIAL_MAX_DEPTH`
  metres, inside the region of interest :data:`OFFICIAL_ROI` (rows 40-256,
  columns 48-464 at 256 x 512; :func:`scaled_roi` scales it to other sizes;
  the official tool clears only column 48 itself, an off-by-slice we do not
  keep: here every column left of 48 is outside);
* moving pixels of a trained model: mask probability >= :data:`OFFICIAL_MASK_THRESHOLD`,
  dilated by a :data:`OFFICIAL_MASK_BOX` x :data:`OFFICIAL_MASK_BOX` box, and a
  pixel kept only when it is static in every frame of a window of
  :data:`OFFICIAL_MASK_WINDOW` consecutive frames centred on the keyframe
  (:class:`StaticWindow`);
* an optional random drop of :data:`OFFICIAL_DROP` of the points.

Points are ``pose @ (d * K^-1 [x, y, 1])``: the pixel centre's ray at depth
``d`` (docs/design.md), moved into the world frame by the camera-to-world
pose. Everything is batched and device-agnostic; the points come back as
numpy arrays for the writer (:mod:`monorec.ply`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Iterator, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from monorec.geometry import backproject

OFFICIAL_MIN_DEPTH = 3.0  # metres (create_pointcloud.py's default min_d)
OFFICIAL_MAX_DEPTH = 20.0  # metres (max_d of the official KITTI point-cloud config)
OFFICIAL_ROI = (40, 256, 48, 464)  # top, bottom, left, right (pixels, bottom/right excluded) at OFFICIAL_ROI_SIZE
OFFICIAL_ROI_SIZE = (256, 512)  # (H, W) the official ROI is given for
OFFICIAL_MASK_THRESHOLD = 0.1  # predicted mask probability from which a pixel is moving
OFFICIAL_MASK_BOX = 33  # side of the box a moving pixel is dilated by (pixels)
OFFICIAL_MASK_WINDOW = 5  # consecutive frames a pixel must be static in
OFFICIAL_DROP = 0.75  # share of points the official tool drops at random

Roi = tuple[int, int, int, int]


@dataclass(frozen=True)
class CloudOptions:
    """Which pixels of a depth map become points.

    Attributes:
        min_depth, max_depth: kept depth range, metres (both ends included).
        roi: (top, bottom, left, right) pixels of the target size, bottom and
            right excluded; None = the official ROI scaled to the size.
        mask_dilate: grow the moving-pixel mask by this many pixels (a
            (2P+1) x (2P+1) box) before removing it.
        keep_moving: keep moving pixels (no mask removal).
        voxel: voxel side in metres for down-sampling (None: every point).
        drop: share of the kept points dropped at random (0: none; the
            official tool drops :data:`OFFICIAL_DROP`).
        seed: seed of the random drop.
    """

    min_depth: float = OFFICIAL_MIN_DEPTH
    max_depth: float = OFFICIAL_MAX_DEPTH
    roi: Optional[Roi] = None
    mask_dilate: int = 0
    keep_moving: bool = False
    voxel: Optional[float] = None
    drop: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("min_depth", "max_depth", "voxel", "drop"):  # inf or nan would reach the strict JSON records
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value}")
        if not 0 <= self.min_depth <= self.max_depth:
            raise ValueError(f"need 0 <= min_depth <= max_depth, got {self.min_depth} and {self.max_depth}")
        if self.mask_dilate < 0:
            raise ValueError(f"mask_dilate must be >= 0 pixels, got {self.mask_dilate}")
        if self.voxel is not None and not self.voxel > 0:
            raise ValueError(f"voxel must be > 0 metres, got {self.voxel}")
        if not 0 <= self.drop < 1:
            raise ValueError(f"drop must be in [0, 1), got {self.drop}")
        if self.roi is not None:
            top, bottom, left, right = self.roi
            if not (0 <= top < bottom and 0 <= left < right):
                raise ValueError(
                    f"roi must be TOP BOTTOM LEFT RIGHT with TOP < BOTTOM and LEFT < RIGHT, got {self.roi}"
                )


def scaled_roi(hw: Sequence[int], roi: Roi = OFFICIAL_ROI, at: Sequence[int] = OFFICIAL_ROI_SIZE) -> Roi:
    """``roi`` given at size ``at`` (H, W) scaled to size ``hw``, rounded to whole pixels."""
    sy, sx = hw[0] / at[0], hw[1] / at[1]
    top, bottom, left, right = roi
    return (round(top * sy), round(bottom * sy), round(left * sx), round(right * sx))


def roi_mask(hw: Sequence[int], roi: Optional[Roi], device: Any = "cpu") -> torch.Tensor:
    """(1, 1, H, W) bool: inside ``roi`` (None: the official ROI scaled to ``hw``)."""
    top, bottom, left, right = scaled_roi(hw) if roi is None else roi
    inside = torch.zeros(1, 1, int(hw[0]), int(hw[1]), dtype=torch.bool, device=device)
    inside[..., top:bottom, left:right] = True
    return inside


def dilate(mask: torch.Tensor, radius: int) -> torch.Tensor:
    """(B, 1, H, W) bool grown by a (2 radius + 1)-pixel square box (zero padding)."""
    if radius <= 0:
        return mask
    grown = F.max_pool2d(mask.float(), kernel_size=2 * radius + 1, stride=1, padding=radius)
    return grown > 0


def moving_from_probability(
    probability: torch.Tensor, threshold: float = OFFICIAL_MASK_THRESHOLD, box: int = OFFICIAL_MASK_BOX
) -> torch.Tensor:
    """The official moving pixels of a predicted mask: ``p >= threshold``, dilated by a ``box`` x ``box`` box.

    Args:
        probability: (B, 1, H, W) predicted moving-object probability.
        threshold: probability from which a pixel is moving.
        box: odd side of the dilation box in pixels (1: no dilation).

    Returns:
        (B, 1, H, W) bool, True where moving.
    """
    if box < 1 or box % 2 == 0:
        raise ValueError(f"the mask box must be an odd number of pixels >= 1, got {box}")
    return dilate(probability >= threshold, box // 2)


def keep_pixels(
    depth: torch.Tensor,
    options: CloudOptions,
    valid: Optional[torch.Tensor] = None,
    moving: Optional[torch.Tensor] = None,
) -> torch.Tensor:
    """(B, 1, H, W) bool: the pixels that become points.

    Args:
        depth: (B, 1, H, W) depth in metres.
        options: depth range, ROI, mask dilation, keep_moving, drop.
        valid: (B, 1, H, W) bool where the depth is defined (None: everywhere finite).
        moving: (B, 1, H, W) bool moving pixels to remove (None: none).
    """
    keep = torch.isfinite(depth) & (depth >= options.min_depth) & (depth <= options.max_depth)
    keep &= roi_mask(depth.shape[-2:], options.roi, depth.device)
    if valid is not None:
        keep &= valid.bool()
    if moving is not None and not options.keep_moving:
        keep &= ~dilate(moving.bool(), options.mask_dilate)
    return keep


def drop_points(keep: torch.Tensor, drop: float, generator: torch.Generator) -> torch.Tensor:
    """``keep`` with a random share ``drop`` of its pixels cleared (draws on the CPU ``generator``)."""
    if drop <= 0:
        return keep
    draw = torch.rand(keep.shape, generator=generator)
    return keep & (draw >= drop).to(keep.device)


def world_points(
    depth: torch.Tensor, keep: torch.Tensor, intrinsics: torch.Tensor, pose: torch.Tensor, image: torch.Tensor
) -> tuple[np.ndarray, np.ndarray]:
    """The kept pixels as world-frame points with their colours.

    Args:
        depth: (B, 1, H, W) depth in metres.
        keep: (B, 1, H, W) bool, the pixels to turn into points.
        intrinsics: (B, 4, 4) in pixels of the depth map.
        pose: (B, 4, 4) camera-to-world.
        image: (B, 3, H, W) uint8 RGB.

    Returns:
        points (N, 3) float32 metres and colours (N, 3) uint8, frames in batch
        order, pixels in row-major order.
    """
    b, _, h, w = depth.shape
    depth = torch.where(keep, depth, torch.zeros_like(depth)).float()
    camera = backproject(depth, intrinsics.float())  # (B, 3, H*W)
    pose = pose.float()
    world = pose[:, :3, :3] @ camera + pose[:, :3, 3:]
    flat = keep.reshape(b, h * w)
    points = world.permute(0, 2, 1)[flat]
    colours = image.reshape(b, 3, h * w).permute(0, 2, 1)[flat]
    return points.cpu().numpy().astype(np.float32, copy=False), colours.cpu().numpy().astype(np.uint8, copy=False)


@dataclass
class WindowFrame:
    """One frame waiting in a :class:`StaticWindow`: anything the caller needs, and its static pixels."""

    item: Any
    static: torch.Tensor


class StaticWindow:
    """The official rule for predicted masks: a keyframe's pixel is static only if static in the whole window.

    Frames are pushed in sequence order; once ``length`` frames are held, the
    middle one comes out with the AND of the static maps of all of them. The
    first and last ``length // 2`` frames of a run of frames never come out
    (as in the official tool); :meth:`reset` starts a new run (a new sequence).

    Args:
        length: frames in the window (odd, >= 1).
    """

    def __init__(self, length: int = OFFICIAL_MASK_WINDOW):
        if length < 1 or length % 2 == 0:
            raise ValueError(f"the mask window must be an odd number of frames >= 1, got {length}")
        self.length = length
        self._frames: deque[WindowFrame] = deque()

    def reset(self) -> None:
        """Forget the frames held (the next frame starts a new run)."""
        self._frames.clear()

    def push(self, item: Any, static: torch.Tensor) -> Iterator[tuple[Any, torch.Tensor]]:
        """Add a frame; yields ``(item, static in every frame of the window)`` of the middle frame when full.

        Args:
            item: what the caller wants back for this frame (depth, pose, ...).
            static: (1, 1, H, W) bool, pixels static in this frame.
        """
        self._frames.append(WindowFrame(item, static))
        if len(self._frames) < self.length:
            return
        combined = self._frames[0].static
        for frame in list(self._frames)[1:]:
            combined = combined & frame.static
        yield self._frames[self.length // 2].item, combined
        self._frames.popleft()
