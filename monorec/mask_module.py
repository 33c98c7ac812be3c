"""MaskModule: moving-object mask from the single-frame cost volumes."""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from monorec.layers import ConvReLU, Upconv, channels_last_on_cpu


def _enc_block(in_channels: int, out_channels: int, pool: bool) -> nn.Sequential:
    layers = [nn.MaxPool2d(kernel_size=2)] if pool else []
    return nn.Sequential(*layers, ConvReLU(in_channels, out_channels, 3), ConvReLU(out_channels, out_channels, 3))


def _max_over_frames(x: torch.Tensor, n_frames: int) -> torch.Tensor:
    """(F * B, C, H, W), frame-major, -> (B, C, H, W) maximum over the F frames.

    Two frames (the usual case) take an elementwise maximum, much faster than
    ``amax`` on a channels-last tensor; it has the same values and, at ties,
    the same gradient (half to each frame).
    """
    if n_frames == 2:
        first, second = x.chunk(2)
        return torch.maximum(first, second)
    return x.unflatten(0, (n_frames, x.shape[0] // n_frames)).amax(dim=0)


class MaskModule(nn.Module):
    """Moving-object probability per keyframe pixel.

    One encoder with shared weights runs on every single-frame volume C_t';
    the encodings are max-pooled across frames at each scale, then decoded
    together with the ResNet features of the keyframe into a sigmoid mask.

    Args:
        depth_steps: D, channels of each single-frame volume.
        feature_channels: Channels of the five ResNet feature maps.
        use_cv: False zeroes the volumes (official ablation).
        use_features: False zeroes the ResNet features (official ablation).
    """

    def __init__(
        self,
        depth_steps: int = 32,
        feature_channels: Sequence[int] = (64, 64, 128, 256, 512),
        use_cv: bool = True,
        use_features: bool = True,
    ) -> None:
        super().__init__()
        enc = (depth_steps, 48, 64, 96, 96)
        dec = (96, 96, 64, 48)
        feats = feature_channels
        self.use_cv, self.use_features = use_cv, use_features
        self.enc = nn.ModuleList(_enc_block(enc[max(i - 1, 0)], enc[i], pool=i > 0) for i in range(5))
        self.dec = nn.ModuleList(
            [
                nn.Sequential(
                    Upconv(enc[4] + feats[3], dec[0]),
                    ConvReLU(dec[0] + enc[3] + feats[2], dec[0], 3),
                    ConvReLU(dec[0], dec[0], 3),
                ),
                nn.Sequential(
                    Upconv(dec[0], dec[0]), ConvReLU(dec[0] + enc[2] + feats[1], dec[1], 3), ConvReLU(dec[1], dec[1], 3)
                ),
                nn.Sequential(
                    Upconv(dec[1], dec[1]), ConvReLU(dec[1] + enc[1] + feats[0], dec[2], 3), ConvReLU(dec[2], dec[2], 3)
                ),
                nn.Sequential(
                    Upconv(dec[2], dec[2]), ConvReLU(dec[2] + enc[0], dec[3], 3), ConvReLU(dec[3], dec[3], 3)
                ),
            ]
        )
        self.classifier = nn.Sequential(nn.Conv2d(dec[3], 1, kernel_size=1), nn.Sigmoid())

    def forward(
        self,
        single_frame_cvs: Sequence[torch.Tensor] | torch.Tensor,
        image_features: Sequence[torch.Tensor],
        channels_last: bool = False,
    ) -> torch.Tensor:
        """Predict the mask.

        Args:
            single_frame_cvs: F tensors (B, D, H, W), or one (F, B, D, H, W).
            image_features: The five ResNet maps of the keyframe.
            channels_last: Run the convolutions channels-last on the CPU
                (:func:`~monorec.layers.channels_last_on_cpu`): faster, the
                outputs differ by float rounding.

        Returns:
            (B, 1, H, W) mask in [0, 1]; 1 = moving (the cost volume is ignored there).
        """
        cvs = single_frame_cvs if isinstance(single_frame_cvs, torch.Tensor) else torch.stack(list(single_frame_cvs))
        n_frames = cvs.shape[0]
        if not self.use_cv:
            cvs = torch.zeros_like(cvs)
        if not self.use_features:
            image_features = [torch.zeros_like(f) for f in image_features]
        # All frames go through the shared encoder as one batch.
        x = cvs.flatten(0, 1)
        layout = channels_last_on_cpu if channels_last else lambda t: t
        x, image_features = layout(x), [layout(f) for f in image_features]
        skips = []
        for block in self.enc:
            x = block(x)
            pooled = _max_over_frames(x, n_frames)
            # Dropout draws its mask in memory order: drawn on the default layout, a seed gives the same mask.
            skips.append(layout(F.dropout(pooled.contiguous(), training=True)) if self.training else pooled)
        # NOTE: the official decoder starts from the dropped-out deepest skip and
        # concatenates (skip, ResNet feature, upsampled) in this order.
        x = self.dec[0][0](torch.cat([skips[4], image_features[3]], dim=1))
        x = self.dec[0][1:](torch.cat([skips[3], image_features[2], x], dim=1))
        for i in (1, 2, 3):
            x = self.dec[i][0](x)
            parts = [skips[3 - i], image_features[2 - i], x] if i < 3 else [skips[0], x]
            x = self.dec[i][1:](torch.cat(parts, dim=1))
        return self.classifier(x)
