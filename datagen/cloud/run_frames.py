"""A ``build-masks`` run's keyframes as point-cloud frames: the frame source of ``datagen pointcloud`` (Figure 1).

For each keyframe of the run (the frames with a mask in OUT): D_t^S
(:mod:`datagen.cloud.static_depth`), valid where the stage says, the pixels
of accepted moving instances (the aux mask ``OUT/sequences/<seq>/mvobj_mask/<frame>.npy``)
to remove, coloured by the keyframe, with the frame's intrinsics and
camera-to-world pose. The fusion itself is the model library's
(:func:`monorec.cloud_fusion.fuse_cloud`): one frame is held at a time, and
the points go straight to the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Collection, Iterator, Optional

import numpy as np
import torch

from datagen.cloud.static_depth import StaticDepth
from datagen.out import mask_files, names
from monorec import CloudFrame, every_nth


class CloudError(ValueError):
    """No frame to fuse, or a mask that does not fit its depth map (exit code 2)."""


def cloud_frames(
    out: Path,
    sequence: str,
    frame_range: Optional[tuple[int, int]] = None,
    every: int = 1,
    only: Optional[Collection[int]] = None,
) -> tuple[int, ...]:
    """The keyframes of the run in ``out`` to fuse: those with a mask, in ``frame_range``, every ``every``-th.

    Args:
        out: the ``build-masks`` output folder.
        sequence: the sequence.
        frame_range: first and last frame id (None: all).
        every: keep every ``every``-th frame.
        only: the frames whose masks OUT's record vouches for
            (:func:`datagen.out.mask_files.recorded_masks`); other mask files
            are strays and left out. None: every mask file.

    Raises:
        CloudError: none is left, or ``every`` < 1.
    """
    found = list(mask_files.list_masks(out, sequence))
    if not found:
        folder = names.mask_dir(out, sequence)
        raise CloudError(f"{folder}: no masks of sequence {sequence} (run build-masks into {out} first)")
    if only is not None:
        keep = set(only)
        found = [f for f in found if f in keep]
        if not found:
            raise CloudError(
                f"{names.mask_dir(out, sequence)}: no mask of sequence {sequence} is in {names.record_path(out)} "
                "as written by the run's config (rerun build-masks into it)"
            )
    if frame_range is not None:
        found = [f for f in found if frame_range[0] <= f <= frame_range[1]]
        if not found:
            raise CloudError(f"no keyframe of the run in {out} lies in {frame_range[0]}:{frame_range[1]}")
    try:
        return every_nth(found, every)
    except ValueError as exc:
        raise CloudError(str(exc)) from None


def run_frame(
    frame_id: int,
    static: np.ndarray,
    static_valid: np.ndarray,
    moving: Optional[np.ndarray],
    image: np.ndarray,
    intrinsics: np.ndarray,
    pose: np.ndarray,
) -> CloudFrame:
    """One keyframe's arrays as a :class:`monorec.CloudFrame` (on the CPU).

    Args:
        frame_id: the keyframe.
        static: (H, W) float32 D_t^S, metres.
        static_valid: (H, W) bool, where D_t^S is defined.
        moving: (H, W) bool aux mask (None: remove nothing).
        image: (H, W, 3) uint8 RGB keyframe.
        intrinsics: (4, 4) in pixels of the target size.
        pose: (4, 4) camera-to-world.
    """
    return CloudFrame(
        frame_id,
        depth=torch.from_numpy(np.ascontiguousarray(static, np.float32))[None, None],
        image=torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None],
        intrinsics=torch.from_numpy(np.asarray(intrinsics, np.float32))[None],
        pose=torch.from_numpy(np.asarray(pose, np.float32))[None],
        valid=torch.from_numpy(np.ascontiguousarray(static_valid, bool))[None, None],
        moving=None if moving is None else torch.from_numpy(np.ascontiguousarray(moving, bool))[None, None],
    )


class RunFrames:
    """The frame source of ``datagen pointcloud``: ``frames`` of ``reader``'s sequence from the run in ``out``.

    Args:
        reader: the sequence's reader (images, intrinsics, poses at the target size).
        frames: keyframes of the run in ``out`` (:func:`cloud_frames`).
        depth: their D_t^S (iterate inside ``depth.session()``).
        out: the ``build-masks`` output folder (the aux masks).
        keep_moving: keep the moving pixels (the masks are not read).

    Iterating raises:
        CloudError: a mask's shape differs from its depth map's.
        StaticDepthError: a frame's D_t^S could not be computed.
    """

    def __init__(self, reader: Any, frames: tuple[int, ...], depth: StaticDepth, out: Path, keep_moving: bool):
        self.reader, self.frames, self.depth, self.out, self.keep_moving = reader, frames, depth, out, keep_moving
        self.sequence: str = reader.name

    def describe(self) -> str:
        """``"; D_t^S <n> cached, <m> computed"`` (the end of the printed ``frames`` line)."""
        return f"; D_t^S {self.depth.counts.cached} cached, {self.depth.counts.computed} computed"

    def __iter__(self) -> Iterator[CloudFrame]:
        for frame_id in self.frames:
            maps = self.depth(frame_id)
            moving = None if self.keep_moving else mask_files.read_mask(self.out, self.sequence, frame_id)
            if moving is not None and moving.shape != maps.static.shape:
                raise CloudError(
                    f"{names.mask_path(self.out, self.sequence, frame_id)}: mask is {moving.shape}, "
                    f"D_t^S is {maps.static.shape} (masks of another target size?)"
                )
            image = self.reader.read_image(frame_id)
            pose = self.reader.pose(frame_id)
            yield run_frame(frame_id, maps.static, maps.static_valid, moving, image, self.reader.intrinsics, pose)
