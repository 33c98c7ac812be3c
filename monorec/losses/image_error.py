"""The photometric error of the official loss: ``lambda (1 - SSIM)/2 + (1 - lambda) L1``.

Both terms are averaged over R, G, B, on images in [0, 1].

NOTE: the loss SSIM is the official loss's, not the cost volume's
(:mod:`monorec.ssim`): a 3x3 Gaussian window with zero padding, and the error
``clamp(1 - SSIM, 0, 1) / 2`` (at most 0.5).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

from monorec.ssim import C1, C2

# The official loss SSIM's 3x3 window (a normalised Gaussian, sigma 1.5).
GAUSSIAN_3X3 = ((0.0947, 0.1183, 0.0947), (0.1183, 0.1478, 0.1183), (0.0947, 0.1183, 0.0947))
CENTRE, EDGE, CORNER = GAUSSIAN_3X3[1][1], GAUSSIAN_3X3[0][1], GAUSSIAN_3X3[0][0]


class SsimReference(NamedTuple):
    """Window statistics of the reference image y that the loss SSIM needs, (..., C, H, W) each."""

    y: torch.Tensor
    mu: torch.Tensor  # window mean of y
    sigma: torch.Tensor  # window variance of y


def window_mean(t: torch.Tensor) -> torch.Tensor:
    """The official loss SSIM's 3x3 weighted mean over the last two dimensions, zero padding.

    Written as sums of shifted slices (the window is symmetric: one centre,
    four edge and four corner weights), which on the CPU is several times
    faster than a depthwise convolution and works for any leading dimensions.
    """
    p = F.pad(t, (1, 1, 1, 1))
    horizontal = p[..., :, :-2] + p[..., :, 2:]  # left + right neighbours, (..., H + 2, W)
    middle = p[..., :, 1:-1]
    return (
        CENTRE * middle[..., 1:-1, :]
        + EDGE * (horizontal[..., 1:-1, :] + middle[..., :-2, :] + middle[..., 2:, :])
        + CORNER * (horizontal[..., :-2, :] + horizontal[..., 2:, :])
    )


def ssim_reference(y: torch.Tensor) -> SsimReference:
    """:class:`SsimReference` of ``y`` (..., C, H, W) in [0, 1]."""
    mu = window_mean(y)
    return SsimReference(y, mu, window_mean(y * y) - mu * mu)


def ssim_error_against(x: torch.Tensor, ref: SsimReference) -> torch.Tensor:
    """Per-channel ``clamp(1 - SSIM(x, y), 0, 1) / 2`` against a precomputed reference.

    Args:
        x: (..., C, H, W) images in [0, 1], broadcastable against the reference.
        ref: :func:`ssim_reference` of y.

    Returns:
        Error in [0, 0.5], x's shape.
    """
    mu_x, xx, xy = window_mean(torch.stack(torch.broadcast_tensors(x, x * x, x * ref.y))).unbind(0)
    sigma_x = xx - mu_x * mu_x
    sigma_xy = xy - mu_x * ref.mu
    ssim = ((2 * mu_x * ref.mu + C1) * (2 * sigma_xy + C2)) / (
        (mu_x * mu_x + ref.mu * ref.mu + C1) * (sigma_x + ref.sigma + C2)
    )
    return (1 - ssim).clamp(0, 1) / 2


def loss_ssim_error(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Per-channel SSIM error of the official loss, ``clamp(1 - SSIM, 0, 1) / 2``.

    Args:
        x: (B, C, H, W) image in [0, 1].
        y: (B, C, H, W) image in [0, 1].

    Returns:
        (B, C, H, W) error in [0, 0.5].
    """
    return ssim_error_against(x, ssim_reference(y))


def photometric_error_against(x: torch.Tensor, ref: SsimReference, ssim_weight: float) -> torch.Tensor:
    """:func:`photometric_error` against a precomputed reference; (..., 1, H, W)."""
    ssim = ssim_error_against(x, ref).mean(-3, keepdim=True)
    l1 = (x - ref.y).abs().mean(-3, keepdim=True)
    return ssim_weight * ssim + (1 - ssim_weight) * l1


def photometric_error(x: torch.Tensor, y: torch.Tensor, ssim_weight: float) -> torch.Tensor:
    """``ssim_weight * (1 - SSIM)/2 + (1 - ssim_weight) * |x - y|``, mean over channels.

    Args:
        x: (B, 3, H, W) image in [0, 1].
        y: (B, 3, H, W) image in [0, 1].
        ssim_weight: lambda in [0, 1].

    Returns:
        (B, 1, H, W) error.
    """
    return photometric_error_against(x, ssim_reference(y), ssim_weight)
