"""Edge-aware smoothness of the mean-normalised inverse depth (official definition)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def smoothness_map(inv_depth: torch.Tensor, keyframe: torch.Tensor) -> torch.Tensor:
    """Per-pixel edge-aware smoothness ``|dx d| exp(-|dx I|) + |dy d| exp(-|dy I|)``.

    ``d`` is the inverse depth divided by its per-image mean (scale-free);
    image gradients are averaged over R, G, B. The forward differences of the
    last column and row are 0.

    Args:
        inv_depth: (B, 1, H, W) inverse depth (1/m).
        keyframe: (B, 3, H, W) image (any offset; only differences count).

    Returns:
        (B, 1, H, W) smoothness terms.
    """
    dx, dy = _weighted_gradients(inv_depth, keyframe)
    return F.pad(dx, (0, 1)) + F.pad(dy, (0, 0, 0, 1))


def edge_aware_smoothness(inv_depth: torch.Tensor, keyframe: torch.Tensor) -> torch.Tensor:
    """Scalar smoothness: mean of the x terms plus mean of the y terms (official reduction).

    Args:
        inv_depth: (B, 1, H, W) inverse depth (1/m).
        keyframe: (B, 3, H, W) image.
    """
    dx, dy = _weighted_gradients(inv_depth, keyframe)
    return dx.mean() + dy.mean()


def _weighted_gradients(inv_depth: torch.Tensor, keyframe: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    d = inv_depth / inv_depth.mean(dim=(2, 3), keepdim=True)
    d_dx = (d[..., :, :-1] - d[..., :, 1:]).abs()
    d_dy = (d[..., :-1, :] - d[..., 1:, :]).abs()
    i_dx = (keyframe[..., :, :-1] - keyframe[..., :, 1:]).abs().mean(1, keepdim=True)
    i_dy = (keyframe[..., :-1, :] - keyframe[..., 1:, :]).abs().mean(1, keepdim=True)
    return d_dx * torch.exp(-i_dx), d_dy * torch.exp(-i_dy)


class Smoothness:
    """:func:`edge_aware_smoothness` and :func:`smoothness_map` of several inverse depths against one keyframe.

    A multi-scale loss measures every scale's (upsampled) inverse depth
    against the same keyframe: its image weights ``exp(-|dI|)`` are computed
    once here. The values are those of the two functions, bit for bit (the
    same operations); :meth:`mean` takes its gradient by hand. The keyframe
    gets no gradient (it is an input).

    Args:
        keyframe: (B, 3, H, W) image (any offset; only differences count).
    """

    def __init__(self, keyframe: torch.Tensor):
        with torch.no_grad():
            i_dx = (keyframe[..., :, :-1] - keyframe[..., :, 1:]).abs().mean(1, keepdim=True)
            i_dy = (keyframe[..., :-1, :] - keyframe[..., 1:, :]).abs().mean(1, keepdim=True)
            self.weight_x, self.weight_y = torch.exp(-i_dx), torch.exp(-i_dy)  # (B, 1, H, W - 1), (B, 1, H - 1, W)

    def mean(self, inv_depth: torch.Tensor) -> torch.Tensor:
        """:func:`edge_aware_smoothness` of a (B, 1, H, W) inverse depth (1/m): a scalar."""
        return _WeightedDifferenceMean.apply(_normalised(inv_depth), self.weight_x, self.weight_y)

    def map(self, inv_depth: torch.Tensor) -> torch.Tensor:
        """:func:`smoothness_map` of a (B, 1, H, W) inverse depth (1/m): (B, 1, H, W)."""
        d = _normalised(inv_depth)
        dx = (d[..., :, :-1] - d[..., :, 1:]).abs() * self.weight_x
        dy = (d[..., :-1, :] - d[..., 1:, :]).abs() * self.weight_y
        return F.pad(dx, (0, 1)) + F.pad(dy, (0, 0, 0, 1))


def _normalised(inv_depth: torch.Tensor) -> torch.Tensor:
    return inv_depth / inv_depth.mean(dim=(2, 3), keepdim=True)


class _WeightedDifferenceMean(torch.autograd.Function):
    """``mean(|dx d| w_x) + mean(|dy d| w_y)`` of a (B, 1, H, W) map ``d``, the gradient for ``d`` by hand.

    Autograd through the shifted slices fills a zero map and copies into it
    for each of the four slices; by hand the four slices are added into one
    map. The weights get no gradient.
    """

    @staticmethod
    def forward(ctx, d: torch.Tensor, weight_x: torch.Tensor, weight_y: torch.Tensor) -> torch.Tensor:
        """The scalar, with the operations of :func:`edge_aware_smoothness` (the same rounding)."""
        diff_x = d[..., :, :-1] - d[..., :, 1:]
        diff_y = d[..., :-1, :] - d[..., 1:, :]
        if ctx.needs_input_grad[0]:
            ctx.save_for_backward(diff_x.sign(), diff_y.sign(), weight_x, weight_y)
            ctx.shape = d.shape
        return diff_x.abs_().mul_(weight_x).mean() + diff_y.abs_().mul_(weight_y).mean()

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        """``d``'s gradient: ``±sign(diff) w grad / n`` into both pixels of every difference."""
        sign_x, sign_y, weight_x, weight_y = ctx.saved_tensors
        g_x = sign_x.mul_(weight_x).mul_(grad / sign_x.numel())
        g_y = sign_y.mul_(weight_y).mul_(grad / sign_y.numel())
        grad_d = grad.new_zeros(ctx.shape)
        grad_d[..., :, :-1] += g_x
        grad_d[..., :, 1:] -= g_x
        grad_d[..., :-1, :] += g_y
        grad_d[..., 1:, :] -= g_y
        return grad_d, None, None
