"""The photometric error of the official loss: ``lambda (1 - SSIM)/2 + (1 - lambda) L1``.

Both terms are averaged over R, G, B, on images in [0, 1].

NOTE: the loss SSIM is the official loss's, not the cost volume's
(:mod:`monorec.ssim`): a 3x3 Gaussian window with zero padding, and the error
``clamp(1 - SSIM, 0, 1) / 2`` (at most 0.5).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import torch
import torch.nn.functional as F

from monorec.ssim import C1, C2, Buffers

# The official loss SSIM's 3x3 window (a normalised Gaussian, sigma 1.5).
GAUSSIAN_3X3 = ((0.0947, 0.1183, 0.0947), (0.1183, 0.1478, 0.1183), (0.0947, 0.1183, 0.0947))
CENTRE, EDGE, CORNER = GAUSSIAN_3X3[1][1], GAUSSIAN_3X3[0][1], GAUSSIAN_3X3[0][0]


class SsimReference(NamedTuple):
    """Window statistics of the reference image y that the loss SSIM needs, (..., C, H, W) each."""

    y: torch.Tensor
    mu: torch.Tensor  # window mean of y
    sigma: torch.Tensor  # window variance of y


def window_mean(t: torch.Tensor, buffers: Optional[Buffers] = None, name: str = "window") -> torch.Tensor:
    """The official loss SSIM's 3x3 weighted mean over the last two dimensions, zero padding.

    Written as sums of shifted slices (the window is symmetric: one centre,
    four edge and four corner weights), which on the CPU is several times
    faster than a depthwise convolution and works for any leading dimensions.
    The sums run in place, in the order of ``C m + E (h + u + d) + K (h' + h'')``.

    The window is symmetric and zero-padded, so this linear map is its own
    adjoint: the gradient of ``window_mean(t)`` is ``window_mean`` of the
    output's gradient.

    Args:
        t: (..., H, W) tensor.
        buffers: Scratch space (no autograd then): the padded copy, the sums
            and the result live in its tensors named ``name_*``, and the result
            is overwritten by the next call with the same name.
        name: prefix of the buffers.
    """
    if buffers is None:
        p = F.pad(t, (1, 1, 1, 1))
        horizontal = p[..., :, :-2] + p[..., :, 2:]  # left + right neighbours, (..., H + 2, W)
        out = CENTRE * p[..., 1:-1, 1:-1]
        part = horizontal[..., 1:-1, :] + p[..., :-2, 1:-1]
    else:
        p = _zero_padded(t, buffers, f"{name}_pad")
        horizontal = torch.add(p[..., :, :-2], p[..., :, 2:], out=buffers.get(f"{name}_h", t, p[..., :, 1:-1].shape))
        out = torch.mul(p[..., 1:-1, 1:-1], CENTRE, out=buffers.get(f"{name}_out", t))
        part = torch.add(horizontal[..., 1:-1, :], p[..., :-2, 1:-1], out=buffers.get(f"{name}_part", t))
    part += p[..., 2:, 1:-1]
    part *= EDGE
    out += part
    if buffers is None:
        part = horizontal[..., :-2, :] + horizontal[..., 2:, :]
    else:
        torch.add(horizontal[..., :-2, :], horizontal[..., 2:, :], out=part)
    part *= CORNER
    out += part
    return out


def _zero_padded(t: torch.Tensor, buffers: Buffers, name: str) -> torch.Tensor:
    """``F.pad(t, (1, 1, 1, 1))`` in the buffer ``name``."""
    p = buffers.get(name, t, (*t.shape[:-2], t.shape[-2] + 2, t.shape[-1] + 2))
    p[..., 1:-1, 1:-1].copy_(t)
    for edge in (p[..., 0, :], p[..., -1, :], p[..., :, 0], p[..., :, -1]):
        edge.zero_()
    return p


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


class PhotometricErrorFunction(torch.autograd.Function):
    """``photometric_error_against(x, ref, w)`` as one autograd node with the gradient for ``x`` by hand.

    The forward pass is :func:`ssim_error_against` and the L1 term operation
    for operation (the same values, bit for bit), in place where it can be.
    Autograd through that formula keeps about twenty full-size tensors per
    call and runs a zero-filled slice backward for every shifted sum of the
    windows; by hand the backward pass is one window mean of three maps.

    With the window moments mu_x = W x, W x^2, W xy and SSIM = A B / (C D)
    (A = 2 mu_x mu_y + C1, B = 2 sigma_xy + C2, C = mu_x^2 + mu_y^2 + C1,
    D = sigma_x + sigma_y + C2):

        dS/dmu_x = 2 mu_y (B - A) / (C D) + 2 mu_x S (1/D - 1/C)
        dS/dW x^2 = -S / D,  dS/dW xy = 2 A / (C D)

    and, W being its own adjoint (:func:`window_mean`),
    ``dx = W g_mu + 2 x W g_xx + y W g_xy`` plus the L1 term's ``sign(x - y)``.
    ``ref`` gets no gradient.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, ref: SsimReference, ssim_weight: float, buffers: Optional[Buffers] = None):
        """(..., 1, H, W) error of x (..., C, H, W) in [0, 1]; see :func:`photometric_error`.

        ``buffers`` hold the temporaries (of this call and of its backward pass).
        """
        buffers = Buffers() if buffers is None else buffers
        shape = torch.broadcast_shapes(x.shape, ref.y.shape)
        x_full = x.expand(shape)
        moments = buffers.get("moments", x, (3, *shape))  # x, x^2, x y, stacked: one window mean for the three
        moments[0].copy_(x_full)
        torch.mul(x_full, x_full, out=moments[1])
        torch.mul(x_full, ref.y, out=moments[2])
        mu_x, sigma_x, sigma_xy = window_mean(moments, buffers).unbind(0)  # the last two become (co)variances
        mu_x2 = torch.mul(mu_x, mu_x, out=buffers.get("mu_x2", mu_x))
        sigma_x -= mu_x2
        sigma_xy -= torch.mul(mu_x, ref.mu, out=buffers.get("a", mu_x))
        a = torch.mul(mu_x, 2, out=buffers.get("a", mu_x)).mul_(ref.mu).add_(C1)
        b = sigma_xy.mul_(2).add_(C2)
        c = mu_x2.add_(ref.mu * ref.mu).add_(C1)
        d = sigma_x.add_(ref.sigma).add_(C2)
        den = torch.mul(c, d, out=buffers.get("den", c))
        ssim = torch.mul(a, b, out=buffers.get("ssim", a)).div_(den)
        error = torch.neg(ssim, out=buffers.get("error", ssim)).add_(1)  # 1 - ssim, the same rounding
        if ctx.needs_input_grad[0]:
            coef = _ssim_coefficients(mu_x, ref.mu, a, b, c, d, den, ssim, buffers)
            coef *= (error >= 0) & (error <= 1)  # where the clamp below passes the gradient
            coef *= -ssim_weight / (2 * x.shape[-3])  # d pe / d SSIM
        error = error.clamp_(0, 1).div_(2).mean(-3, keepdim=True)
        diff = torch.sub(x_full, ref.y, out=buffers.get("diff", mu_x))
        if ctx.needs_input_grad[0]:
            ctx.buffers = buffers
            ctx.save_for_backward(x, ref.y, coef, diff.sign().mul_((1 - ssim_weight) / x.shape[-3]))
        return error.mul_(ssim_weight).add_(diff.abs_().mean(-3, keepdim=True).mul_(1 - ssim_weight))

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        """The gradient for ``x`` only."""
        x, y, coef, l1_coef = ctx.saved_tensors
        moments = window_mean(torch.mul(coef, grad, out=ctx.buffers.get("grad", coef)), ctx.buffers)  # W^T = W
        dx = torch.addcmul(moments[0], x, moments[1], value=2)
        dx.addcmul_(y, moments[2]).addcmul_(grad, l1_coef)
        return dx.sum_to_size(x.shape), None, None, None


def _ssim_coefficients(mu_x, mu_y, a, b, c, d, den, ssim, buffers: Buffers) -> torch.Tensor:
    """(3, ...) derivatives of SSIM = a b / den (den = c d) by the moments W x, W x^2, W xy (a new tensor)."""
    coef = ssim.new_empty((3, *ssim.shape))
    d_mu = torch.sub(b, a, out=coef[0]).div_(den).mul_(mu_y)
    inverse = torch.reciprocal(d, out=buffers.get("inverse", d)).sub_(torch.reciprocal(c, out=buffers.get("diff", c)))
    d_mu += inverse.mul_(ssim).mul_(mu_x)
    d_mu *= 2
    torch.div(ssim, d, out=coef[1]).neg_()
    torch.div(a, den, out=coef[2]).mul_(2)
    return coef


def loss_ssim_error(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Per-channel SSIM error of the official loss, ``clamp(1 - SSIM, 0, 1) / 2``.

    Args:
        x: (B, C, H, W) image in [0, 1].
        y: (B, C, H, W) image in [0, 1].

    Returns:
        (B, C, H, W) error in [0, 0.5].
    """
    return ssim_error_against(x, ssim_reference(y))


def photometric_error_against(
    x: torch.Tensor, ref: SsimReference, ssim_weight: float, buffers: Optional[Buffers] = None
) -> torch.Tensor:
    """:func:`photometric_error` against a precomputed reference; (..., 1, H, W).

    Computed by :class:`PhotometricErrorFunction` (the values of :func:`ssim_error_against`
    and the L1 term, bit for bit, and an analytic gradient for ``x``; its
    temporaries in ``buffers`` if given) unless the reference itself needs a
    gradient.
    """
    if torch.is_grad_enabled() and any(t.requires_grad for t in ref):
        ssim = ssim_error_against(x, ref).mean(-3, keepdim=True)
        l1 = (x - ref.y).abs().mean(-3, keepdim=True)
        return ssim_weight * ssim + (1 - ssim_weight) * l1
    return PhotometricErrorFunction.apply(x, ref, ssim_weight, buffers)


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
