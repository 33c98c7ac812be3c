"""ResNet-18 image encoder of MonoRec (torchvision backbone, five feature maps; ImageNet weights on request)."""

from __future__ import annotations

import os
from pathlib import Path

import torch
from torch import nn

from monorec.weights import RESNET18_IMAGENET, hub_checkpoint_dir, load_into, load_state_dict, resolve_weights

# torchvision's name of the ImageNet weights (ResNet18_Weights.IMAGENET1K_V1), as torch's hub cache holds them.
IMAGENET_RESNET18_FILE = "resnet18-f37072fd.pth"
# ImageNet normalisation as the official encoder applies it (one mean/std for all channels).
INPUT_MEAN, INPUT_STD = 0.45, 0.225


def imagenet_resnet18_path() -> Path:
    """Where torch's hub cache keeps the ImageNet ResNet-18 weights (the file may not exist yet)."""
    return hub_checkpoint_dir() / IMAGENET_RESNET18_FILE


class ResnetEncoder(nn.Module):
    """ResNet-18 features at 1/2, 1/4, 1/8, 1/16 and 1/32 resolution.

    The torchvision model is kept whole as ``self.encoder`` (its ``fc`` layer
    too, unused), so parameter names are ``encoder.*`` as in official checkpoints.

    Args:
        pretrained: False (default): random initialisation, as a checkpoint
            supplies the weights; nothing is read or fetched. True: torchvision's
            ImageNet weights from torch's hub cache, downloaded there when missing
            (``MONOREC_OFFLINE=1``: never; :mod:`monorec.weights`). A path: ImageNet
            weights from that file.

    Raises:
        WeightsError: the weights are missing (offline), cannot be fetched, or do not fit.
    """

    num_ch_enc = (64, 64, 128, 256, 512)

    def __init__(self, pretrained: bool | str | os.PathLike = False) -> None:
        super().__init__()
        from torchvision.models import resnet18  # deferred: torchvision import is slow

        self.encoder = resnet18(weights=None)
        if pretrained is not False:
            path = resolve_weights(RESNET18_IMAGENET, None if pretrained is True else pretrained)
            load_into(self.encoder, load_state_dict(path, RESNET18_IMAGENET), RESNET18_IMAGENET, path)

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        """Encode images.

        Args:
            image: (B, 3, H, W) RGB in [0, 1] (the network's keyframe + 0.5).

        Returns:
            Five maps: (B, 64, H/2, W/2), (B, 64, H/4, W/4), (B, 128, H/8, W/8),
            (B, 256, H/16, W/16), (B, 512, H/32, W/32).
        """
        net = self.encoder
        x = net.relu(net.bn1(net.conv1((image - INPUT_MEAN) / INPUT_STD)))
        features = [x]
        for layer in (net.layer1, net.layer2, net.layer3, net.layer4):
            x = layer(net.maxpool(x) if layer is net.layer1 else x)
            features.append(x)
        return features
