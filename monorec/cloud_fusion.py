"""The point cloud of a trained MonoRec model on shards, as the official ``create_pointcloud.py`` makes it.

Each keyframe's depth is the model's prediction (``1 / result``); its
moving pixels are the official rule on the predicted mask
(:func:`monorec.pointcloud.moving_from_probability`: probability >= 0.1,
dilated by a 33 x 33 box), and a pixel is kept only when it is static in
every frame of a window of 5 consecutive keyframes (:class:`StaticWindow`).
A model without a mask module removes nothing. The points go straight to a
:class:`monorec.ply.PlyWriter`; at most a window of frames is held.

The keyframes are one sequence's samples in frame order; ``frames`` limits
those that become points, and their window neighbours outside it are still
predicted (where the shards have them), so ``--frames k:k`` gives frame k.
As in the official tool, a keyframe without a full window (the first and
last two of a sequence) gives no points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from monorec.data import ShardDataset
from monorec.model import Mode
from monorec.ply import PlyWriter
from monorec.pointcloud import (
    OFFICIAL_MASK_BOX,
    OFFICIAL_MASK_THRESHOLD,
    OFFICIAL_MASK_WINDOW,
    CloudOptions,
    StaticWindow,
    drop_points,
    keep_pixels,
    moving_from_probability,
    world_points,
)
from monorec.training.loop import to_device

PIXEL_LEVELS = 255  # keyframes are uint8 / 255 - 0.5 (docs/design.md)


@dataclass(frozen=True)
class MaskRule:
    """How moving pixels are found in a predicted mask (the official values by default).

    Attributes:
        threshold: probability from which a pixel is moving.
        box: odd side of the box the moving pixels are dilated by, pixels.
        window: odd number of consecutive keyframes a pixel must be static in.
    """

    threshold: float = OFFICIAL_MASK_THRESHOLD
    box: int = OFFICIAL_MASK_BOX
    window: int = OFFICIAL_MASK_WINDOW


@dataclass
class ModelCloud:
    """What :func:`fuse_model` wrote.

    Attributes:
        sequence: the sequence.
        frames: keyframes that gave points.
        predicted: keyframes the model ran on (window neighbours included).
        points, offered: points written, and kept before voxel down-sampling.
        masked: whether a predicted mask removed moving pixels.
        seconds: wall time.
        poses: camera-to-world pose of each frame in ``frames``.
    """

    sequence: str
    frames: list[int] = field(default_factory=list)
    predicted: int = 0
    points: int = 0
    offered: int = 0
    masked: bool = False
    seconds: float = 0.0
    poses: list[np.ndarray] = field(default_factory=list)


def sequence_samples(
    dataset: ShardDataset, sequence: Optional[str], frames: Optional[tuple[int, int]], margin: int
) -> tuple[str, list[int], list[int]]:
    """The sequence, its dataset indices to predict (in frame order) and their frame ids.

    Args:
        dataset: the shards.
        sequence: the sequence name (None: the only one).
        frames: (first, last) keyframes wanted, both included (None: all).
        margin: frames predicted beyond each end for the window.

    Raises:
        ValueError: an unknown or ambiguous sequence, or no sample in range.
    """
    names = sorted({str(s["sequence"]) for s in dataset.samples})
    if sequence is None:
        if len(names) != 1:
            raise ValueError(f"the shards hold sequences {', '.join(names)}: pick one with --sequence")
        sequence = names[0]
    if sequence not in names:
        raise ValueError(f"the shards hold no sequence {sequence!r} (they hold {', '.join(names)})")
    mine = sorted((int(s["frame_id"]), i) for i, s in enumerate(dataset.samples) if str(s["sequence"]) == sequence)
    ids = [f for f, _ in mine]
    if frames is not None:
        inside = [k for k, f in enumerate(ids) if frames[0] <= f <= frames[1]]
        if not inside:
            raise ValueError(f"sequence {sequence} has no sample in {frames[0]}:{frames[1]}")
        mine = mine[max(inside[0] - margin, 0) : inside[-1] + margin + 1]
    return sequence, [i for _, i in mine], [f for f, _ in mine]


def fuse_model(
    model: torch.nn.Module,
    dataset: ShardDataset,
    writer: PlyWriter,
    options: CloudOptions,
    rule: MaskRule = MaskRule(),
    sequence: Optional[str] = None,
    frames: Optional[tuple[int, int]] = None,
    every: int = 1,
    batch_size: int = 2,
    progress: Optional[Callable[[int, int], None]] = None,
) -> ModelCloud:
    """Predict depth (and masks) for one sequence and write its static points.

    Args:
        model: a MonoRecModel in eval mode with a DepthModule.
        dataset: the shards (any options; only keyframes, poses and frames are used).
        writer: an open :class:`PlyWriter`.
        options: depth range, ROI, mask dilation, keep_moving, drop, seed.
        rule: threshold, box and window of the moving pixels.
        sequence: the sequence (None: the only one in the shards).
        frames: (first, last) keyframes, both included.
        every: keep every ``every``-th keyframe that has a full window.
        batch_size: samples per forward pass.
        progress: called with (keyframes predicted, total) after each batch.

    Raises:
        ValueError: a mask-only model, a bad sequence or frame range, a bad rule.
    """
    if model.mode == Mode.MASK:
        raise ValueError("the model is mask-only (pretrain_mode 2): it predicts no depth")
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    start = time.monotonic()
    masked = model.mode == Mode.FULL and not options.keep_moving
    window = StaticWindow(rule.window if masked else 1)
    name, indices, ids = sequence_samples(dataset, sequence, frames, window.length // 2)
    result = ModelCloud(name, masked=masked)
    generator = torch.Generator().manual_seed(options.seed)
    device = next(model.parameters()).device
    loader = DataLoader(Subset(dataset, indices), batch_size=batch_size, shuffle=False)
    emitted = 0
    with torch.no_grad():
        for sample, _ in loader:
            sample = to_device(sample, device)
            out = model(sample)
            depth = 1 / out["result"]
            moving = moving_from_probability(out["cv_mask"], rule.threshold, rule.box) if masked else None
            image = ((sample["keyframe"] + 0.5) * PIXEL_LEVELS).round().clamp(0, PIXEL_LEVELS).to(torch.uint8)
            for b in range(depth.shape[0]):
                static = torch.ones_like(depth[b : b + 1], dtype=torch.bool) if moving is None else ~moving[b : b + 1]
                item = (ids[result.predicted], depth[b : b + 1], sample["keyframe_intrinsics"][b : b + 1])
                item += (sample["keyframe_pose"][b : b + 1], image[b : b + 1])
                result.predicted += 1
                for (frame_id, d, k, pose, rgb), still in window.push(item, static):
                    if frames is not None and not frames[0] <= frame_id <= frames[1]:
                        continue
                    emitted += 1
                    if (emitted - 1) % every:
                        continue
                    keep = keep_pixels(d, options, moving=None if moving is None else ~still)
                    keep = drop_points(keep, options.drop, generator)
                    writer.add(*world_points(d, keep, k, pose, rgb))
                    result.frames.append(frame_id)
                    result.poses.append(pose[0].cpu().numpy())
            if progress is not None:
                progress(result.predicted, len(indices))
    result.points, result.offered = writer.count, writer.offered
    result.seconds = time.monotonic() - start
    return result
