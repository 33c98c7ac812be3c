"""Per-pixel perceptual error between a keyframe and frames warped into it.

Two backends behind one interface (:class:`PerceptualBackend`), chosen by
``perceptual.backend``:

* ``vgg16`` (the paper): the per-pixel mean over channels of the squared
  difference of VGG-16 features (torchvision's ``vgg16().features[:layers]``,
  ImageNet weights, ImageNet-normalised input), upsampled bilinearly to full
  resolution. Thresholds ``perceptual.vgg16.*`` (12 and 8) are in these units.
* ``ssim`` (weight-free): ``(1 - SSIM) / 2`` with a 3x3 window
  (:func:`monorec.ssim.ssim_error`, the cost volume's SSIM), averaged over
  R, G, B with equal weights. Thresholds ``perceptual.ssim.*``, in [0, 1].

Validity (the choice made here): an output pixel is valid only when *every*
input pixel that influences it is a valid warp pixel. Invalid pixels of a warp
are zeros from ``grid_sample``; letting them into a feature or an SSIM window
would fake a large error next to every border of the warp. For SSIM that is
the 3x3 window (the validity is eroded by one pixel). For VGG it is the whole
receptive field, followed exactly: the invalid mask is max-pooled through the
same convolution and pooling geometry as the features (so a feature is
invalid when its receptive field touches an invalid pixel) and upsampled with
the same bilinear interpolation; an output pixel is valid only where that
upsampled mask is exactly 0. With ``layers=9`` the receptive field is 14
pixels wide, so about 7-9 pixels next to invalid regions are lost. Image
borders (the networks' zero padding) are not invalid: both images see the
same padding.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Optional, Union

import torch
import torch.nn.functional as F
from torchvision.models import vgg as tv_vgg

from datagen.config import PerceptualConfig
from monorec import (
    VGG16_IMAGENET,
    load_into,
    load_state_dict,
    reference_stats,
    resolve_weights,
    ssim_error_against,
)

# torchvision's ImageNet normalisation (VGG16_Weights.IMAGENET1K_V1.transforms()).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
VGG16_LAYOUT = "D"  # torchvision's name of the VGG-16 layer configuration
FEATURES_PREFIX = "features."
SSIM_WINDOW = 3  # monorec.ssim's window


class PerceptualBackend(abc.ABC):
    """The perceptual error of one backend, with the thresholds in its units.

    Attributes:
        name: the backend (``"vgg16"`` or ``"ssim"``).
        stereo_threshold: t1, pe_stereo above this is evidence.
        temporal_threshold: t2, the combined temporal pe above this is evidence.
        device: where the error is computed; inputs are moved there.
    """

    name: str = ""

    def __init__(self, stereo_threshold: float, temporal_threshold: float, device: Union[str, torch.device]):
        self.stereo_threshold = float(stereo_threshold)
        self.temporal_threshold = float(temporal_threshold)
        self.device = torch.device(device)

    def error(
        self, keyframe: torch.Tensor, warped: torch.Tensor, valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-pixel error of ``warped`` against ``keyframe``.

        Args:
            keyframe: (B, 3, H, W) or (1, 3, H, W) float RGB in [0, 1]; a single
                keyframe is compared against every warped image (and its
                features computed once).
            warped: (B, 3, H, W) float RGB in [0, 1], frames warped into the keyframe.
            valid: (B, 1, H, W) bool (or 0/1), where the warp is valid.

        Returns:
            error: (B, H, W) float32 on :attr:`device`, in the backend's units
                (meaningless where not valid).
            valid: (B, H, W) bool, pixels whose whole neighbourhood is valid.
        """
        keyframe, warped, valid = _check_inputs(keyframe, warped, valid, self.device)
        # no_grad rather than inference_mode: callers may edit the results in place.
        with torch.no_grad():
            err, ok = self._error(keyframe, warped, valid)
            return err.float(), ok & valid[:, 0]

    @abc.abstractmethod
    def _error(
        self, keyframe: torch.Tensor, warped: torch.Tensor, valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Checked inputs on the device -> ((B, H, W) error, (B, H, W) bool validity)."""


class VGGPerceptual(PerceptualBackend):
    """The paper's error: mean squared difference of VGG-16 features.

    Args:
        layers: use ``vgg16().features[:layers]`` (the paper: 9, up to relu2_2).
        weights: the ImageNet VGG-16 file; None resolves it from torch's hub cache.
        device: where the network runs.
        random_weights: randomly initialised weights, no file. For plumbing
            tests and speed benchmarks only (errors are meaningless; the cost
            does not depend on the weights).
        seed: seed of the random initialisation.
        stereo_threshold, temporal_threshold: t1, t2 in these units.

    Raises:
        WeightsError: the weights file is missing or is not VGG-16.
    """

    name = "vgg16"

    def __init__(
        self,
        *,
        layers: int = 9,
        weights: Union[str, Path, None] = None,
        device: Union[str, torch.device] = "cpu",
        random_weights: bool = False,
        seed: int = 0,
        stereo_threshold: float = 12.0,
        temporal_threshold: float = 8.0,
    ):
        super().__init__(stereo_threshold, temporal_threshold, device)
        # make_layers(cfgs["D"]) is exactly vgg16().features, without building
        # (and randomly initialising) the 100M-parameter classifier we drop.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            features = tv_vgg.make_layers(tv_vgg.cfgs[VGG16_LAYOUT], batch_norm=False)
            if random_weights:
                _vgg_init(features)
        if not 1 <= layers <= len(features):
            raise ValueError(f"layers must be in 1..{len(features)}, got {layers}")
        self.weights_path: Optional[Path] = None
        if not random_weights:
            path = resolve_weights(VGG16_IMAGENET, weights)
            state = load_state_dict(path, VGG16_IMAGENET)
            feature_state = {k[len(FEATURES_PREFIX) :]: v for k, v in state.items() if k.startswith(FEATURES_PREFIX)}
            load_into(features, feature_state, VGG16_IMAGENET, path)
            self.weights_path = path
        self.layers = layers
        self.features = features[:layers].eval().to(self.device)
        for p in self.features.parameters():
            p.requires_grad_(False)
        self._mean = torch.tensor(IMAGENET_MEAN, device=self.device).view(1, 3, 1, 1)
        self._std = torch.tensor(IMAGENET_STD, device=self.device).view(1, 3, 1, 1)

    @property
    def receptive_field(self) -> int:
        """Width in input pixels of one feature's receptive field."""
        size, jump = 1, 1
        for layer in self.features:
            if isinstance(layer, (torch.nn.Conv2d, torch.nn.MaxPool2d)):
                k, s, d = _pair(layer.kernel_size), _pair(layer.stride), _pair(layer.dilation)
                size += (d[0] * (k[0] - 1)) * jump
                jump *= s[0]
        return size

    def feature_maps(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] -> (B, C, H', W') features."""
        return self.features((images - self._mean) / self._std)

    def _error(self, keyframe, warped, valid):
        h, w = warped.shape[-2:]
        diff = self.feature_maps(warped) - self.feature_maps(keyframe)  # keyframe features broadcast
        err = diff.square_().mean(dim=1, keepdim=True)
        err = F.interpolate(err, size=(h, w), mode="bilinear", align_corners=False)
        invalid = self._propagate_invalid((~valid).float())
        invalid = F.interpolate(invalid, size=(h, w), mode="bilinear", align_corners=False)
        return err[:, 0], invalid[:, 0] == 0

    def _propagate_invalid(self, invalid: torch.Tensor) -> torch.Tensor:
        """Max-pool the (B, 1, H, W) invalid mask through the features' geometry.

        A feature becomes invalid when any pixel of its receptive field is;
        max_pool2d pads with -inf, so the networks' zero padding counts as valid.
        """
        for layer in self.features:
            if isinstance(layer, (torch.nn.Conv2d, torch.nn.MaxPool2d)):
                invalid = F.max_pool2d(
                    invalid,
                    kernel_size=layer.kernel_size,
                    stride=layer.stride,
                    padding=layer.padding,
                    dilation=layer.dilation,
                    ceil_mode=getattr(layer, "ceil_mode", False),
                )
        return invalid


class SSIMPerceptual(PerceptualBackend):
    """Weight-free error: ``(1 - SSIM) / 2`` (3x3 window), mean over R, G, B.

    Args:
        device: where it is computed.
        stereo_threshold, temporal_threshold: t1, t2 in [0, 1].
    """

    name = "ssim"

    def __init__(
        self,
        *,
        device: Union[str, torch.device] = "cpu",
        stereo_threshold: float = 0.2,
        temporal_threshold: float = 0.2,
    ):
        super().__init__(stereo_threshold, temporal_threshold, device)
        self._kept: Optional[tuple[torch.Tensor, int, tuple]] = None  # keyframe, its version, its terms

    def reference(self, keyframe: torch.Tensor) -> tuple:
        """The keyframe's SSIM terms (``monorec.ssim.ReferenceStats``), kept for the next call with the same keyframe.

        The moving stage compares one keyframe with the stereo frame and then
        with the temporal frames: its terms are computed once (the same tensor, unchanged since: its version).
        A (1, 3, H, W)
        keyframe's terms broadcast against any batch of warped frames.
        """
        kept = self._kept
        if kept is not None and kept[0] is keyframe and kept[1] == keyframe._version:
            return kept[2]
        terms = reference_stats(keyframe)
        self._kept = (keyframe, keyframe._version, terms)
        return terms

    def _error(self, keyframe, warped, valid):
        err = ssim_error_against(warped, self.reference(keyframe)).mean(dim=1)
        # The SSIM window reaches one pixel in every direction (reflection at
        # the image border stays inside the window).
        invalid = F.max_pool2d((~valid).float(), SSIM_WINDOW, stride=1, padding=SSIM_WINDOW // 2)
        return err, invalid[:, 0] == 0


def build_perceptual(
    config: PerceptualConfig,
    device: Union[str, torch.device] = "cpu",
    random_weights: bool = False,
    seed: int = 0,
) -> PerceptualBackend:
    """The backend ``config.backend`` with its thresholds.

    Args:
        config: the ``perceptual`` section.
        device: where it runs.
        random_weights: VGG-16 only: random weights (tests and benchmarks only).
        seed: seed of the random weights.

    Raises:
        WeightsError: VGG-16 weights missing (unless ``random_weights``).
    """
    if config.backend == "vgg16":
        c = config.vgg16
        return VGGPerceptual(
            layers=c.layers,
            weights=c.weights,
            device=device,
            random_weights=random_weights,
            seed=seed,
            stereo_threshold=c.stereo_threshold,
            temporal_threshold=c.temporal_threshold,
        )
    if config.backend == "ssim":
        c = config.ssim
        return SSIMPerceptual(
            device=device, stereo_threshold=c.stereo_threshold, temporal_threshold=c.temporal_threshold
        )
    raise ValueError(f"unknown perceptual.backend {config.backend!r}")


def _vgg_init(features: torch.nn.Module) -> None:
    """The initialisation ``vgg16(weights=None)`` applies, so random features have its scale."""
    for m in features.modules():
        if isinstance(m, torch.nn.Conv2d):
            torch.nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            torch.nn.init.zeros_(m.bias)


def _pair(v) -> tuple[int, int]:
    return (v, v) if isinstance(v, int) else tuple(v)


def _check_inputs(keyframe, warped, valid, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check shapes and types at the API edge; return float / bool tensors on ``device``."""
    for name, t in (("keyframe", keyframe), ("warped", warped), ("valid", valid)):
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(t).__name__}")
    if warped.ndim != 4 or warped.shape[1] != 3:
        raise ValueError(f"warped must be (B, 3, H, W), got {tuple(warped.shape)}")
    b, _, h, w = warped.shape
    if keyframe.ndim != 4 or keyframe.shape[1:] != warped.shape[1:] or keyframe.shape[0] not in (1, b):
        raise ValueError(
            f"keyframe must be (B, 3, H, W) or (1, 3, H, W) with warped {tuple(warped.shape)}, "
            f"got {tuple(keyframe.shape)}"
        )
    if valid.shape != (b, 1, h, w):
        raise ValueError(f"valid must be (B, 1, H, W) = {(b, 1, h, w)}, got {tuple(valid.shape)}")
    if not keyframe.is_floating_point() or not warped.is_floating_point():
        raise TypeError(f"images must be float in [0, 1], got {keyframe.dtype} and {warped.dtype}")
    if h < 2 or w < 2:
        raise ValueError(f"images must be at least 2 x 2, got {h} x {w}")
    return (
        keyframe.to(device, torch.float32),
        warped.to(device, torch.float32),
        valid.to(device).bool(),
    )
