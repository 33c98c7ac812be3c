"""Small convolution blocks shared by the DepthModule and the MaskModule.

Attribute names (``conv``, ``conv_y``, ``conv_x``, ``conv2d_t``) are those of the
official MonoRec layers, so official state dicts load unchanged.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

LEAKY_SLOPE = 0.1
# The activations run in place on their convolution's fresh output (one full-size tensor less per layer to
# page in); the gradient is then taken from the output, whose sign is the input's (slope > 0): the same values.


def channels_last_on_cpu(x: torch.Tensor) -> torch.Tensor:
    """``x`` (B, C, H, W) channels-last if it is on the CPU, else ``x`` itself.

    Channels-last is oneDNN's own layout: there the DepthModule's forward and
    backward passes take about 20% less time than on the default layout, which
    oneDNN reorders at every convolution. The values of ``x`` are unchanged;
    convolution outputs differ by float rounding (another summation order),
    so the modules use it only when asked (MonoRecModel: in training mode).
    """
    return x.contiguous(memory_format=torch.channels_last) if x.device.type == "cpu" else x


class SameConv2d(nn.Conv2d):
    """``nn.Conv2d`` with TensorFlow "same" padding: output size ceil(input / stride).

    Zero padding; an odd total padding puts the extra pixel at the bottom/right.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, ceil(H / stride), ceil(W / stride))."""
        (top, bottom), (left, right) = (
            _same_padding(size, k, s) for size, k, s in zip(x.shape[-2:], self.kernel_size, self.stride)
        )
        if top == bottom and left == right:
            return F.conv2d(x, self.weight, self.bias, self.stride, (top, left))
        return F.conv2d(F.pad(x, [left, right, top, bottom]), self.weight, self.bias, self.stride)


def _same_padding(size: int, kernel: int, stride: int) -> tuple[int, int]:
    total = max(stride * (math.ceil(size / stride) - 1) + kernel - size, 0)
    return total // 2, total - total // 2


class ConvReLU(nn.Module):
    """Same-padded k x k convolution and LeakyReLU(0.1)."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> None:
        super().__init__()
        self.conv = SameConv2d(in_channels, out_channels, kernel_size, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, ceil(H / stride), ceil(W / stride))."""
        return F.leaky_relu(self.conv(x), LEAKY_SLOPE, inplace=True)


class ConvReLU2(nn.Module):
    """Separable block: k x 1 convolution, LeakyReLU, 1 x k convolution, LeakyReLU.

    ``stride`` applies to y in the first and to x in the second convolution.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> None:
        super().__init__()
        self.conv_y = SameConv2d(in_channels, out_channels, (kernel_size, 1), (stride, 1))
        self.conv_x = SameConv2d(out_channels, out_channels, (1, kernel_size), (1, stride))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, ceil(H / stride), ceil(W / stride))."""
        return F.leaky_relu(
            self.conv_x(F.leaky_relu(self.conv_y(x), LEAKY_SLOPE, inplace=True)), LEAKY_SLOPE, inplace=True
        )


class Upconv(nn.Module):
    """Nearest 2x upsampling, then a same-padded 2 x 2 convolution (no activation)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = SameConv2d(in_channels, out_channels, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, 2H, 2W)."""
        return self.conv(F.interpolate(x, scale_factor=2, mode="nearest"))


class Refine(nn.Module):
    """4 x 4 transposed convolution with stride 2, LeakyReLU, cropped to 2x the input.

    The transposed convolution yields 2n + 2 pixels per axis; one is dropped on
    each side (the official "same" crop).
    """

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv2d_t = nn.ConvTranspose2d(in_channels, out_channels, kernel_size=4, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, C_out, 2H, 2W)."""
        return F.leaky_relu(self.conv2d_t(x), LEAKY_SLOPE, inplace=True)[..., 1:-1, 1:-1]


def padded_conv3x3(in_channels: int, out_channels: int) -> nn.Sequential:
    """Zero pad 1, then a 3 x 3 convolution: the official (pad, conv) pair whose
    parameters are named ``<i>.1.weight``.
    """
    return nn.Sequential(nn.ZeroPad2d(1), nn.Conv2d(in_channels, out_channels, 3))
