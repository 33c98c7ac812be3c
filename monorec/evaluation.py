"""Evaluate and run a trained MonoRecModel on shards (``monorec evaluate`` / ``monorec predict``).

Depth metrics are the paper's table columns (:func:`monorec.metrics.depth_metrics`,
80 m cap), computed per batch and averaged over batches as the official
evaluation does (docs/metrics.md). Mask metrics pool the pixel counts of the
whole set (one precision/recall/IoU, not a mean of per-batch ratios).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Optional

import numpy as np
import torch
from torch.utils.data import DataLoader

from monorec.data import ShardDataset, sequence_ids
from monorec.mask_counts import mask_figures
from monorec.metrics import DEPTH_METRICS, MAX_DEPTH, depth_metrics, pixel_counts
from monorec.model import Mode
from monorec.network_input import to_network
from monorec.shard_loader import ShardLoader, can_read_in_place
from monorec.training.loop import to_device

MASK_THRESHOLD = 0.5  # predicted and auxiliary masks are binarised with > this


@dataclass
class ModelEvaluation:
    """Results over a shard set.

    Attributes:
        samples: samples evaluated.
        depth: the paper's columns, mean over batches (NaN if no pixel had GT).
        mask: precision, recall, IoU, accuracy over all pixels (None without masks).
    """

    samples: int = 0
    depth: dict[str, float] = field(default_factory=dict)
    mask: Optional[dict[str, float]] = None

    def as_dict(self) -> dict:
        """The results as a JSON-ready dict, with the depth cap ``max_depth_m`` (metres)."""
        return {"samples": self.samples, "depth": self.depth, "mask": self.mask, "max_depth_m": MAX_DEPTH}


@dataclass
class Prediction:
    """One sample's outputs: depth (H, W) in metres, mask (H, W) probability or None."""

    sequence: str
    frame_id: int
    depth: np.ndarray
    mask: Optional[np.ndarray]


class MaskCounts:
    """Pixel counts of binarised predicted vs. auxiliary masks, accumulated over batches."""

    def __init__(self) -> None:
        self.tp = self.fp = self.fn = self.tn = 0

    def add(self, prediction: torch.Tensor, target: torch.Tensor) -> None:
        """Count the pixels of one batch.

        Args:
            prediction: (B, 1, H, W) predicted mask probabilities.
            target: (B, 1, H, W) auxiliary masks, same shape.
        """
        tp, fp, fn, tn = pixel_counts(prediction > MASK_THRESHOLD, target > MASK_THRESHOLD)
        self.tp, self.fp, self.fn, self.tn = self.tp + tp, self.fp + fp, self.fn + fn, self.tn + tn

    def metrics(self) -> dict[str, float]:
        """precision, recall, iou, accuracy (:func:`monorec.mask_counts.mask_figures`)."""
        return mask_figures(self.tp, self.fp, self.fn, self.tn)


def has_mask_module(model: torch.nn.Module) -> bool:
    """Whether the model predicts a mask (``Mode.FULL`` or ``Mode.MASK``)."""
    return getattr(model, "mode", None) in (Mode.FULL, Mode.MASK)


def _batches(model: torch.nn.Module, dataset: ShardDataset, batch_size: int, num_workers: int) -> Iterator:
    device = next(model.parameters()).device
    options = dict(batch_size=batch_size, shuffle=False, num_workers=num_workers)
    generator = torch.Generator().manual_seed(0)
    if can_read_in_place(dataset):
        loader = ShardLoader(dataset, generator=generator, **options)
    else:
        loader = DataLoader(dataset, generator=generator, **options)
    with torch.no_grad():
        for sample, target in loader:
            sample, target = to_network(to_device(sample, device)), to_device(target, device)
            yield sample, target, model(sample)


def evaluate_model(
    model: torch.nn.Module, dataset: ShardDataset, batch_size: int = 2, num_workers: int = 0
) -> ModelEvaluation:
    """Depth metrics against the dataset's targets and, where masks exist, mask metrics.

    Args:
        model: a MonoRecModel in eval mode (any mode with a DepthModule).
        dataset: shards opened with the GT target (``target="gt"``) and, to score
            masks, ``return_mvobj_mask=True``.
        batch_size: samples per batch (the official evaluation uses 2).
        num_workers: loader worker processes (ShardLoader; a DataLoader for other datasets).
    """
    result, per_batch, counts = ModelEvaluation(), {k: [] for k in DEPTH_METRICS}, MaskCounts()
    masks = dataset.return_mvobj_mask and has_mask_module(model)
    depth = model.mode != Mode.MASK  # an official mask-only model predicts no depth
    for sample, target, out in _batches(model, dataset, batch_size, num_workers):
        result.samples += target.shape[0]
        for k, v in (depth_metrics(out["result"], target, inverse=True) if depth else {}).items():
            if not math.isnan(v):  # batches without GT are left out (official)
                per_batch[k].append(v)
        if masks:
            counts.add(out["cv_mask"], sample["mvobj_mask"])
    result.depth = {k: (float(np.mean(v)) if v else math.nan) for k, v in per_batch.items()} if depth else {}
    result.mask = counts.metrics() if masks else None
    return result


def predict(
    model: torch.nn.Module, dataset: ShardDataset, batch_size: int = 2, num_workers: int = 0
) -> Iterator[Prediction]:
    """Each sample's predicted depth (metres, ``1 / inverse depth``) and, for full models, mask.

    Raises:
        ValueError: a mask-only model (official ``pretrain_mode`` 2) predicts no depth.
    """
    if model.mode == Mode.MASK:
        raise ValueError("the checkpoint's model is mask-only (pretrain_mode 2): it predicts no depth")
    names = dict(zip(sequence_ids(dataset.sequence_names), dataset.sequence_names))
    masks = has_mask_module(model)
    for sample, _, out in _batches(model, dataset, batch_size, num_workers):
        depth = (1 / out["result"]).squeeze(1).cpu().numpy().astype(np.float32)
        mask = out["cv_mask"].squeeze(1).cpu().numpy().astype(np.float32) if masks else None
        for i in range(depth.shape[0]):
            yield Prediction(
                names[int(sample["sequence"][i, 0])],
                int(sample["image_id"][i, 0]),
                depth[i],
                None if mask is None else mask[i],
            )
