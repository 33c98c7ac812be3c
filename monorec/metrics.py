"""Depth and mask metrics with the official MonoRec definitions (docs/metrics.md).

Depth metrics take either depth (metres) or inverse depth (1/m); say which with
``inverse=True/False``: there is no default, because mixing them up gives
plausible-looking wrong numbers.
"""

from __future__ import annotations

import torch

from monorec.mask_counts import mask_figures

MAX_DEPTH = 80.0
DEPTH_METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


def depth_metrics(
    prediction: torch.Tensor, target: torch.Tensor, *, inverse: bool, max_depth: float = MAX_DEPTH
) -> dict[str, float]:
    """KITTI depth metrics over a batch.

    Args:
        prediction: (B, 1, H, W) predicted depth, or inverse depth if ``inverse``.
        target: (B, 1, H, W) ground truth in the same unit; 0 = unknown.
        inverse: True when both tensors hold inverse depth (1/m), False for metres.
        max_depth: Ground truth beyond this is ignored; predictions are clamped
            to at most this depth (and are taken as positive).

    Returns:
        ``abs_rel``, ``sq_rel``, ``a1``, ``a2``, ``a3`` pooled over all valid
        pixels of the batch; ``rmse`` and ``rmse_log`` computed per image, then
        averaged over the images that have valid pixels. NaN when no pixel is valid.
    """
    prediction, target = prediction.detach().double(), target.detach().double()
    if inverse:
        valid = target >= 1 / max_depth
        pred_depth = 1 / prediction.clamp_min(1 / max_depth)
        gt_depth = 1 / target.clamp_min(1 / max_depth)
    else:
        valid = (target > 0) & (target <= max_depth)
        # NOTE: a non-positive predicted depth is treated as "far" (max_depth),
        # as the official code does after relu() on inverse depth.
        pred_depth = torch.where(prediction > 0, prediction, max_depth).clamp_max(max_depth)
        gt_depth = target
    if not bool(valid.any()):
        return {name: float("nan") for name in DEPTH_METRICS}
    p, g = pred_depth[valid], gt_depth[valid]
    ratio = torch.maximum(g / p, p / g)
    out = {
        "abs_rel": float(((p - g).abs() / g).mean()),
        "sq_rel": float(((p - g) ** 2 / g).mean()),
        "a1": float((ratio < 1.25).double().mean()),
        "a2": float((ratio < 1.25**2).double().mean()),
        "a3": float((ratio < 1.25**3).double().mean()),
    }
    count = valid.flatten(1).sum(1)
    has = count > 0
    per_image_mean = lambda e: torch.where(valid, e, 0).flatten(1).sum(1)[has] / count[has]
    out["rmse"] = float(per_image_mean((pred_depth - gt_depth) ** 2).sqrt().mean())
    out["rmse_log"] = float(per_image_mean((pred_depth.log() - gt_depth.log()) ** 2).sqrt().mean())
    return out


def mask_metrics(
    prediction: torch.Tensor, target: torch.Tensor, *, threshold: float = 0.5, valid: torch.Tensor | None = None
) -> dict[str, float]:
    """Binary mask metrics, pooled over all pixels of the batch.

    Args:
        prediction: (B, 1, H, W) mask probability (e.g. ``cv_mask``) or 0/1 mask.
        target: (B, 1, H, W) ground-truth mask (0/1, bool or probability).
        threshold: Both are binarised with ``> threshold``.
        valid: Optional (B, 1, H, W) bool; only these pixels count.

    Returns:
        precision, recall, iou and accuracy as
        :func:`monorec.mask_counts.mask_figures` defines them.
    """
    pred, gt = prediction > threshold, target > threshold
    if valid is not None:
        pred, gt = pred[valid], gt[valid]
    return mask_figures(*pixel_counts(pred, gt))


def pixel_counts(prediction: torch.Tensor, target: torch.Tensor) -> tuple[int, int, int, int]:
    """``(TP, FP, FN, TN)`` of two bool tensors of one shape (any, e.g. (B, 1, H, W))."""
    tp = int((prediction & target).sum())
    fp = int((prediction & ~target).sum())
    fn = int((~prediction & target).sum())
    return tp, fp, fn, prediction.numel() - tp - fp - fn
