"""The static point cloud of one sequence of a ``build-masks`` run (the paper's Figure 1).

For each keyframe of the run (the frames with a mask in OUT): D_t^S
(:mod:`datagen.cloud.static_depth`), minus the pixels of accepted moving
instances (the aux mask ``mvobj_mask/<frame>.npy``, optionally dilated),
within the depth range and ROI, back-projected with the frame's intrinsics
and moved into the world frame of the poses (camera-to-world), coloured by
the keyframe. The geometry and the writer are the model library's
(:mod:`monorec.pointcloud`, :mod:`monorec.ply`): one frame is held at a
time, and the points go straight to the file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np
import torch

from datagen.cloud.static_depth import DepthCounts, StaticDepth
from datagen.masks import outputs
from monorec import CloudOptions, PlyWriter, drop_points, keep_pixels, world_points

Progress = Callable[[int, int], None]  # (frames done, points written)


class CloudError(ValueError):
    """No frame to fuse, or a mask that does not fit its depth map (exit code 2)."""


@dataclass
class CloudResult:
    """What a fusion wrote.

    Attributes:
        sequence: the sequence.
        frames: the keyframes fused, in order.
        points: points written; offered: points kept before voxel down-sampling.
        depth: how many frames' D_t^S came from the cache and how many were computed.
        seconds: wall time of the fusion.
        poses: (4, 4) camera-to-world pose of each fused frame (the camera path).
    """

    sequence: str
    frames: tuple[int, ...]
    points: int = 0
    offered: int = 0
    depth: DepthCounts = field(default_factory=DepthCounts)
    seconds: float = 0.0
    poses: list[np.ndarray] = field(default_factory=list)


def cloud_frames(
    out: Path, sequence: str, frame_range: Optional[tuple[int, int]] = None, every: int = 1
) -> tuple[int, ...]:
    """The keyframes of the run in ``out`` to fuse: those with a mask, in ``frame_range``, every ``every``-th.

    Raises:
        CloudError: none is left.
    """
    if every < 1:
        raise CloudError(f"--every must be >= 1, got {every}")
    found = list(outputs.list_masks(out, sequence))
    if not found:
        folder = outputs.sequence_dir(out, sequence) / outputs.MASK_DIR
        raise CloudError(f"{folder}: no masks of sequence {sequence} (run build-masks into {out} first)")
    if frame_range is not None:
        found = [f for f in found if frame_range[0] <= f <= frame_range[1]]
        if not found:
            raise CloudError(f"no keyframe of the run in {out} lies in {frame_range[0]}:{frame_range[1]}")
    return tuple(found[::every])


def frame_cloud(
    static: np.ndarray,
    static_valid: np.ndarray,
    moving: Optional[np.ndarray],
    image: np.ndarray,
    intrinsics: np.ndarray,
    pose: np.ndarray,
    options: CloudOptions,
    generator: Optional[torch.Generator] = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The points of one keyframe.

    Args:
        static: (H, W) float32 D_t^S, metres.
        static_valid: (H, W) bool, where D_t^S is defined.
        moving: (H, W) bool aux mask (None: remove nothing).
        image: (H, W, 3) uint8 RGB keyframe.
        intrinsics: (4, 4) in pixels of the target size.
        pose: (4, 4) camera-to-world.
        options: depth range, ROI, dilation, keep_moving, drop.
        generator: CPU generator of the random drop (needed when ``options.drop`` > 0).

    Returns:
        (N, 3) float32 world points (metres) and (N, 3) uint8 colours.
    """
    depth = torch.from_numpy(np.ascontiguousarray(static, np.float32))[None, None]
    valid = torch.from_numpy(np.ascontiguousarray(static_valid, bool))[None, None]
    mask = None if moving is None else torch.from_numpy(np.ascontiguousarray(moving, bool))[None, None]
    keep = keep_pixels(depth, options, valid, mask)
    if options.drop > 0:
        keep = drop_points(keep, options.drop, generator or torch.Generator().manual_seed(options.seed))
    rgb = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None]
    k = torch.from_numpy(np.asarray(intrinsics, np.float32))[None]
    p = torch.from_numpy(np.asarray(pose, np.float32))[None]
    return world_points(depth, keep, k, p, rgb)


def fuse_sequence(
    reader: Any,
    frames: Sequence[int],
    depth: StaticDepth,
    out: Path,
    options: CloudOptions,
    ply_path: Path,
    progress: Optional[Progress] = None,
) -> CloudResult:
    """Fuse ``frames`` of ``reader``'s sequence into the PLY ``ply_path`` (written atomically at the end).

    Args:
        reader: the sequence's reader (images, intrinsics, poses at the target size).
        frames: keyframes of the run in ``out`` (:func:`cloud_frames`).
        depth: their D_t^S.
        out: the ``build-masks`` output folder (the aux masks).
        options: which pixels become points.
        ply_path: the cloud file.
        progress: called after each frame with (frames done, points written).

    Raises:
        CloudError: a mask's shape differs from its depth map's.
        StaticDepthError: a frame's D_t^S could not be computed.
    """
    start = time.monotonic()
    result = CloudResult(reader.name, tuple(frames))
    generator = torch.Generator().manual_seed(options.seed)
    with depth.session(), PlyWriter(ply_path, options.voxel) as writer:
        for done, frame_id in enumerate(frames, 1):
            maps = depth(frame_id)
            moving = None if options.keep_moving else outputs.read_mask(out, reader.name, frame_id)
            if moving is not None and moving.shape != maps.static.shape:
                raise CloudError(
                    f"{outputs.mask_path(out, reader.name, frame_id)}: mask is {moving.shape}, "
                    f"D_t^S is {maps.static.shape} (masks of another target size?)"
                )
            pose = reader.pose(frame_id)
            points, colours = frame_cloud(
                maps.static,
                maps.static_valid,
                moving,
                reader.read_image(frame_id),
                reader.intrinsics,
                pose,
                options,
                generator,
            )
            writer.add(points, colours)
            result.poses.append(pose)
            if progress is not None:
                progress(done, writer.count)
    result.points, result.offered = writer.count, writer.offered
    result.depth = depth.counts
    result.seconds = time.monotonic() - start
    return result
