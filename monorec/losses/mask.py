"""Mask loss: binary cross-entropy against the auxiliary masks, weighted by class frequency.

With an ignore mask (``loss.ignore_undecided``: the pixels of instances
``datagen build-masks`` left undecided) those pixels are left out: the
official loss would teach the MaskModule that they are static.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F

MOVING = 0.5  # an auxiliary-mask value above this is a moving pixel


def mask_class_weights(moving_pixel_ratio: float) -> tuple[float, float]:
    """BCE weights ``(moving, static) = (1/r, 1/(1 - r))`` for a moving-pixel ratio ``r``.

    Each class then contributes equally on average, whatever its frequency.

    Args:
        moving_pixel_ratio: fraction of mask pixels set in the training set, in (0, 1)
            (``ShardDataset.moving_pixel_ratio``, from the shards' manifest).

    Raises:
        ValueError: the ratio is not strictly between 0 and 1.
    """
    r = float(moving_pixel_ratio)
    if not 0 < r < 1:
        raise ValueError(f"the moving-pixel ratio must be strictly between 0 and 1, got {r}")
    return 1 / r, 1 / (1 - r)


def mask_loss(
    mask: torch.Tensor, target: torch.Tensor, moving_pixel_ratio: float, ignore: Optional[torch.Tensor] = None
) -> torch.Tensor:
    """Class-weighted binary cross-entropy, mean over the pixels that count.

    Args:
        mask: (B, 1, H, W) predicted moving-object probability in [0, 1].
        target: (B, 1, H, W) auxiliary mask (0/1 or probability).
        moving_pixel_ratio: see :func:`mask_class_weights`.
        ignore: optional (B, 1, H, W) ignore mask (> 0.5: the pixel of an
            undecided instance); those pixels contribute nothing, neither to
            the sum nor to the pixel count of the mean. None = the official
            loss (mean over all pixels).

    Returns:
        A scalar tensor (always float32: BCE is not autocast-safe); 0 when
        every pixel is ignored.
    """
    w_moving, w_static = mask_class_weights(moving_pixel_ratio)
    target = target.float()
    weight = torch.where(target > MOVING, w_moving, w_static)
    with torch.autocast(mask.device.type, enabled=False):
        if ignore is None:
            return F.binary_cross_entropy(mask.float(), target, weight=weight)
        keep = (ignore <= MOVING).float()
        total = F.binary_cross_entropy(mask.float(), target, weight=weight * keep, reduction="sum")
        return total / keep.sum().clamp(min=1)
