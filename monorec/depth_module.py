"""DepthModule: U-Net from the (masked) cost volume and keyframe to inverse depth."""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from monorec.layers import LEAKY_SLOPE, ConvReLU2, Refine, channels_last_on_cpu, padded_conv3x3


class DepthModule(nn.Module):
    """Predicts depth at four scales from ``cat(cost volume, keyframe)``.

    Encoder: five separable blocks (the first keeps the resolution, the others
    halve it). Decoder: transposed-convolution refinements that take the encoder
    skip and the ResNet feature of the same scale, as the official model.

    Args:
        depth_steps: Cost-volume depth steps D (input channels D + 3).
        feature_channels: Channels of the five ResNet feature maps.
        large_model: The official wider variant.
    """

    def __init__(
        self,
        depth_steps: int = 32,
        feature_channels: Sequence[int] = (64, 64, 128, 256, 512),
        large_model: bool = False,
    ) -> None:
        super().__init__()
        enc = (48, 64, 128, 256, 512) if large_model else (48, 64, 128, 192, 256)
        dec = (512, 256, 128, 64, 32, 24) if large_model else (256, 128, 64, 48, 32, 24)
        feats = feature_channels
        self.depth_steps = depth_steps
        self.enc = nn.ModuleList(
            [
                nn.Sequential(ConvReLU2(depth_steps + 3, enc[0], 7), ConvReLU2(enc[0], enc[0], 3)),
                nn.Sequential(ConvReLU2(enc[0], enc[1], 7, stride=2), ConvReLU2(enc[1], enc[1], 3)),
                nn.Sequential(ConvReLU2(enc[1], enc[2], 5, stride=2), ConvReLU2(enc[2], enc[2], 3)),
                nn.Sequential(ConvReLU2(enc[2], enc[3], 5, stride=2), ConvReLU2(enc[3], enc[3], 3)),
                nn.Sequential(ConvReLU2(enc[3], enc[4], 3, stride=2), ConvReLU2(enc[4], enc[4], 3)),
            ]
        )
        self.dec = nn.ModuleList(
            [
                Refine(enc[4], dec[0]),
                nn.Sequential(Refine(enc[3] + feats[2] + dec[0], dec[1]), ConvReLU2(dec[1], dec[1], 3)),
                nn.Sequential(Refine(enc[2] + feats[1] + dec[1], dec[2]), ConvReLU2(dec[2], dec[2], 3)),
                Refine(enc[1] + feats[0] + dec[2], dec[3]),
                nn.Sequential(
                    ConvReLU2(enc[0] + dec[3], dec[4], 3),
                    nn.ZeroPad2d(1),
                    nn.Conv2d(dec[4], dec[5], 3),
                    nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
                ),
            ]
        )
        # One predictor after decoder stages 0, 1, 2 and 4 (stage 3 only upsamples).
        self.predictors = nn.ModuleList(padded_conv3x3(ch, 1) for ch in (dec[0], dec[1], dec[2], dec[5]))

    def forward(
        self,
        cost_volume: torch.Tensor,
        keyframe: torch.Tensor,
        image_features: Sequence[torch.Tensor],
        channels_last: bool = False,
    ) -> list[torch.Tensor]:
        """Predict the depth code p at four scales.

        Args:
            cost_volume: (B, D, H, W), already multiplied by (1 - cv_mask).
            keyframe: (B, 3, H, W) in [-0.5, 0.5].
            image_features: The five ResNet maps of the keyframe.
            channels_last: Run the convolutions channels-last on the CPU
                (:func:`~monorec.layers.channels_last_on_cpu`): faster, the
                outputs differ by float rounding.

        Returns:
            Four (B, 1, H/s, W/s) maps ``p = |tanh(.)|`` in [0, 1] for s = 1, 2,
            4, 8 (finest first); inverse depth is ``(1 - p) * min + p * max``
            (:func:`to_inverse_depth`).
        """
        x = torch.cat([cost_volume, keyframe], dim=1)
        if channels_last:  # the features too: each concatenation then keeps one layout
            x, image_features = channels_last_on_cpu(x), [channels_last_on_cpu(f) for f in image_features]
        skips = []
        for block in self.enc:
            x = block(x)
            skips.append(x)
        p = []
        x = self.dec[0](skips[4])
        p.append(self._predict(0, x))
        for i in (1, 2, 3):
            # Concatenation order (encoder skip, ResNet feature, decoder) is the official one.
            x = self.dec[i](torch.cat([skips[4 - i], image_features[3 - i], x], dim=1))
            if i < 3:
                p.append(self._predict(i, x))
        x = self.dec[4](torch.cat([skips[0], x], dim=1))
        p.append(self._predict(3, x))
        return p[::-1]

    def _predict(self, scale: int, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.predictors[scale](x)).abs()


def to_inverse_depth(p: torch.Tensor, inv_depth_min_max: Sequence[float] = (0.33, 0.0025)) -> torch.Tensor:
    """Map the depth code p in [0, 1] to inverse depth (1/m):
    ``(1 - p) * inv_depth_min_max[1] + p * inv_depth_min_max[0]``.
    """
    return (1 - p) * inv_depth_min_max[1] + p * inv_depth_min_max[0]
