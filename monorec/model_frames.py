"""A trained MonoRec model's depth on shards as point-cloud frames, as the official ``create_pointcloud.py`` makes them.

Each keyframe's depth is the model's prediction (``1 / result``); its
moving pixels are the official rule on the predicted mask
(:func:`monorec.pointcloud.moving_from_probability`: probability >= 0.1,
dilated by a 33 x 33 box), and a pixel is kept only when it is static in
every frame of a window of 5 consecutive keyframes (:class:`StaticWindow`).
A model without a mask module removes nothing. At most a window of frames
is held; :func:`monorec.cloud_fusion.fuse_cloud` writes the points.

The keyframes are one sequence's samples in frame order; ``frames`` limits
those that become points, and their window neighbours outside it are still
predicted (where the shards have them), so ``--frames k:k`` gives frame k.
As in the official tool, a keyframe without a full window (the first and
last two of a sequence) gives no points.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Iterator, Optional

import torch
from torch.utils.data import DataLoader, Subset

from monorec.cloud_fusion import CloudFrame, every_nth
from monorec.data import ShardDataset
from monorec.model import Mode
from monorec.pointcloud import (
    OFFICIAL_MASK_BOX,
    OFFICIAL_MASK_THRESHOLD,
    OFFICIAL_MASK_WINDOW,
    CloudOptions,
    StaticWindow,
    moving_from_probability,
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


class ModelFrames:
    """The frame source of ``monorec pointcloud``: one sequence's keyframes as the model predicts them.

    Args:
        model: a MonoRecModel in eval mode with a DepthModule.
        dataset: the shards (any options; only keyframes, poses and frames are used).
        options: ``keep_moving`` turns the mask rule off.
        rule: threshold, box and window of the moving pixels.
        sequence: the sequence (None: the only one in the shards).
        frames: (first, last) keyframes, both included.
        every: keep every ``every``-th keyframe that has a full window.
        batch_size: samples per forward pass.
        progress: called with (keyframes predicted, total) after each batch.

    Attributes:
        sequence: the sequence.
        keyframes: the keyframes that give points, in order.
        masked: whether the predicted masks remove moving pixels.
        predicted: keyframes the model has run on so far (window neighbours included).

    Raises:
        ValueError: a mask-only model, a bad sequence or frame range, a bad rule, ``every`` < 1.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        dataset: ShardDataset,
        options: CloudOptions,
        rule: MaskRule = MaskRule(),
        sequence: Optional[str] = None,
        frames: Optional[tuple[int, int]] = None,
        every: int = 1,
        batch_size: int = 2,
        progress: Optional[Callable[[int, int], None]] = None,
    ):
        if model.mode == Mode.MASK:
            raise ValueError("the model is mask-only (pretrain_mode 2): it predicts no depth")
        self.model, self.dataset, self.rule = model, dataset, rule
        self.batch_size, self.progress = batch_size, progress
        self.masked = model.mode == Mode.FULL and not options.keep_moving
        self.window = rule.window if self.masked else 1
        StaticWindow(self.window)  # refuses a bad window before anything runs
        half = self.window // 2
        self.sequence, self.indices, self.ids = sequence_samples(dataset, sequence, frames, half)
        # The window gives out the middle of every run of `window` consecutive samples.
        whole = self.ids[half : len(self.ids) - half]
        self.keyframes = every_nth([f for f in whole if frames is None or frames[0] <= f <= frames[1]], every)
        self.predicted = 0

    def describe(self) -> str:
        """``", <n> predicted; <what the masks did>"`` (the end of the printed ``frames`` line)."""
        mask = "predicted masks removed" if self.masked else "nothing removed (keep-moving, or no mask module)"
        return f", {self.predicted} predicted; {mask}"

    def __iter__(self) -> Iterator[CloudFrame]:
        """Predict the samples in order; yield each chosen keyframe once its window is complete."""
        chosen = set(self.keyframes)
        window = StaticWindow(self.window)
        self.predicted = 0
        device = next(self.model.parameters()).device
        loader = DataLoader(Subset(self.dataset, self.indices), batch_size=self.batch_size, shuffle=False)
        for sample, _ in loader:
            for frame, static in self._predict(to_device(sample, device)):
                for ready, still in window.push(frame, static):
                    if ready.frame_id in chosen:
                        yield dataclasses.replace(ready, moving=~still) if self.masked else ready
            if self.progress is not None:
                self.progress(self.predicted, len(self.indices))

    @torch.no_grad()
    def _predict(self, sample: dict) -> list[tuple[CloudFrame, torch.Tensor]]:
        """Each keyframe of a batch with its (1, 1, H, W) static pixels."""
        out = self.model(sample)
        depth = 1 / out["result"]
        moving = moving_from_probability(out["cv_mask"], self.rule.threshold, self.rule.box) if self.masked else None
        image = ((sample["keyframe"] + 0.5) * PIXEL_LEVELS).round().clamp(0, PIXEL_LEVELS).to(torch.uint8)
        frames = []
        for b in range(depth.shape[0]):
            one = slice(b, b + 1)
            static = torch.ones_like(depth[one], dtype=torch.bool) if moving is None else ~moving[one]
            intrinsics, pose = sample["keyframe_intrinsics"][one], sample["keyframe_pose"][one]
            frames.append((CloudFrame(self.ids[self.predicted], depth[one], image[one], intrinsics, pose), static))
            self.predicted += 1
        return frames
