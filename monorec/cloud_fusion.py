"""The one point-cloud fusion: frames from a frame source, their kept pixels written as world points.

A *frame source* is an iterable of :class:`CloudFrame` (one keyframe's
depth, colours, intrinsics and pose, and which pixels are valid and moving)
with the name of its ``sequence``. Two exist:

* a trained model's predictions on shards (:class:`monorec.model_frames.ModelFrames`,
  the official 5-frame rule on its masks: ``monorec pointcloud``);
* a ``build-masks`` run's D_t^S from its stage cache, minus its aux masks
  (``datagen.cloud.run_frames.RunFrames``: ``datagen pointcloud``).

:func:`fuse_cloud` takes each frame's pixels that :func:`monorec.pointcloud.keep_pixels`
keeps (depth range, ROI, valid, not moving), drops a random share
(``options.drop``), back-projects them into the world frame
(:func:`monorec.pointcloud.world_points`) and streams them to a
:class:`monorec.ply.PlyWriter`: one frame is held at a time, and the PLY
appears atomically at the end. Both sources pick their keyframes with
:func:`every_nth` (``--every``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional, Protocol, Sequence, TypeVar

import numpy as np
import torch

from monorec.ply import PlyWriter
from monorec.pointcloud import CloudOptions, drop_points, keep_pixels, world_points

T = TypeVar("T")


@dataclass(frozen=True)
class CloudFrame:
    """One keyframe's inputs to the fusion, each a batch of one on one device.

    Attributes:
        frame_id: the keyframe.
        depth: (1, 1, H, W) depth, metres.
        image: (1, 3, H, W) uint8 RGB colours.
        intrinsics: (1, 4, 4) in pixels of the depth map.
        pose: (1, 4, 4) camera-to-world.
        valid: (1, 1, H, W) bool where the depth is defined (None: wherever it is finite).
        moving: (1, 1, H, W) bool pixels to remove (None: none).
    """

    frame_id: int
    depth: torch.Tensor
    image: torch.Tensor
    intrinsics: torch.Tensor
    pose: torch.Tensor
    valid: Optional[torch.Tensor] = None
    moving: Optional[torch.Tensor] = None


class FrameSource(Protocol):
    """What :func:`fuse_cloud` fuses: the frames of one sequence, in order."""

    sequence: str

    def __iter__(self) -> Iterator[CloudFrame]: ...

    def describe(self) -> str:
        """The end of the printed ``frames`` line: how the frames were made (e.g. ``", 12 predicted; ..."``)."""
        ...


@dataclass
class CloudResult:
    """What a fusion wrote.

    Attributes:
        sequence: the sequence.
        frames: the keyframes that gave points, in order.
        points: points written; offered: points kept before voxel down-sampling.
        seconds: wall time of the fusion (the source's work included).
        poses: (4, 4) camera-to-world pose of each frame in ``frames`` (the camera path).
    """

    sequence: str
    frames: Sequence[int] = field(default_factory=list)
    points: int = 0
    offered: int = 0
    seconds: float = 0.0
    poses: list[np.ndarray] = field(default_factory=list)


def every_nth(frames: Sequence[T], every: int) -> tuple[T, ...]:
    """``frames[0]``, ``frames[every]``, ...: the keyframes ``--every`` keeps.

    Raises:
        ValueError: ``every`` < 1.
    """
    if every < 1:
        raise ValueError(f"--every must be >= 1, got {every}")
    return tuple(frames[::every])


def frame_points(
    frame: CloudFrame, options: CloudOptions, generator: Optional[torch.Generator] = None
) -> tuple[np.ndarray, np.ndarray]:
    """The points of one keyframe.

    Args:
        frame: its depth, colours, camera and masks.
        options: depth range, ROI, dilation, keep_moving, drop.
        generator: CPU generator of the random drop (a fresh one seeded with
            ``options.seed`` when None and ``options.drop`` > 0).

    Returns:
        (N, 3) float32 world points (metres) and (N, 3) uint8 colours, pixels in row-major order.
    """
    keep = keep_pixels(frame.depth, options, frame.valid, frame.moving)
    if options.drop > 0:
        keep = drop_points(keep, options.drop, generator or torch.Generator().manual_seed(options.seed))
    return world_points(frame.depth, keep, frame.intrinsics, frame.pose, frame.image)


def fuse_cloud(
    source: FrameSource,
    ply: Path,
    options: CloudOptions,
    progress: Optional[Callable[[int], None]] = None,
) -> CloudResult:
    """Fuse every frame of ``source`` into the PLY ``ply`` (written atomically at the end).

    Args:
        source: the frames (:class:`FrameSource`).
        ply: the cloud file.
        options: which pixels become points (``voxel``: one point per voxel).
        progress: called after each frame with the frames fused so far.

    Raises:
        whatever the source raises (the PLY is then not written).
    """
    start = time.monotonic()
    result = CloudResult(source.sequence, [])
    generator = torch.Generator().manual_seed(options.seed)
    with PlyWriter(ply, options.voxel) as writer:
        for frame in source:
            writer.add(*frame_points(frame, options, generator))
            result.frames.append(frame.frame_id)
            result.poses.append(frame.pose[0].cpu().numpy())
            if progress is not None:
                progress(len(result.frames))
    result.points, result.offered = writer.count, writer.offered
    result.seconds = time.monotonic() - start
    return result
