"""Self-supervised photometric loss: warp frames into the keyframe with a predicted depth.

The per-pixel error of a warped frame is ``lambda * (1 - SSIM)/2 + (1 - lambda) * L1``,
both averaged over R, G, B, on images in [0, 1]. Over several frames (the
temporal frames and, optionally, the stereo frame) the per-pixel minimum is
taken. With the official auto-masking a frame does not count at a pixel where
the *unwarped* frame already matches the keyframe better than the warped one
(static scenes, objects moving with the camera).

The error itself is :func:`monorec.losses.image_error.photometric_error`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import torch

from monorec.geometry import FrameWarp
from monorec.losses.image_error import photometric_error_against, ssim_reference
from monorec.ssim import Buffers

IMAGE_SHIFT = 0.5  # network images are in [-0.5, 0.5]; the errors are taken in [0, 1]
INSIDE = 0.5  # a warped border mask above this counts as inside the frame


@dataclass(frozen=True)
class View:
    """A frame that can be warped into the keyframe.

    Attributes:
        image: (B, 3, H, W) in [-0.5, 0.5].
        pose: (B, 4, 4) camera-to-world.
        intrinsics: (B, 4, 4) in pixels of ``image``.
    """

    image: torch.Tensor
    pose: torch.Tensor
    intrinsics: torch.Tensor


def temporal_views(sample: dict) -> list[View]:
    """The temporal frames of a sample dict."""
    return [View(f, p, k) for f, p, k in zip(sample["frames"], sample["poses"], sample["intrinsics"])]


def stereo_view(sample: dict) -> View:
    """The stereo frame of a sample dict."""
    return View(sample["stereoframe"], sample["stereoframe_pose"], sample["stereoframe_intrinsics"])


@dataclass(frozen=True)
class WarpedViews:
    """V views warped into the keyframe with one depth map; (V, B, 1, H, W) each.

    Attributes:
        errors: photometric errors of the warped views.
        in_frame: bool, the warp lands inside the view's frame.
        in_border: bool, it lands inside the frame's border (None without a border).
        not_automasked: bool, the warped error is not above the unwarped one
            (None without auto-masking).
    """

    errors: torch.Tensor
    in_frame: torch.Tensor
    in_border: Optional[torch.Tensor]
    not_automasked: Optional[torch.Tensor]

    def view_errors(self, views: slice = slice(None), *, automask: bool = True, border: bool = True) -> torch.Tensor:
        """(B, V', H, W) errors of ``views``, +inf where a view does not count: outside its frame,
        outside its border (``border``, if the warp has one), auto-masked (``automask``, if computed).
        """
        valid = self.in_frame[views]
        if border and self.in_border is not None:
            valid = valid & self.in_border[views]
        if automask and self.not_automasked is not None:
            valid = valid & self.not_automasked[views]
        errors = torch.where(valid, self.errors[views], torch.full_like(self.errors[views], float("inf")))
        return errors.flatten(1, 2).transpose(0, 1)

    def min_error(
        self, views: slice = slice(None), *, automask: bool = True, border: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-pixel minimum of :meth:`view_errors` over the views: ``(error, valid)``, (B, 1, H, W)
        each; the error is 0 where no view counts, ``valid`` is True where at least one does.
        """
        error = self.view_errors(views, automask=automask, border=border).min(1, keepdim=True).values
        valid = torch.isfinite(error)
        return torch.where(valid, error, torch.zeros_like(error)), valid


class Reprojection:
    """Warps a fixed set of views into the keyframe, for any keyframe depth.

    What does not depend on the depth is computed once: the stacked views
    (with a border channel), the keyframe's pixel rays and each view's
    projection, the keyframe's SSIM statistics and, for auto-masking, the
    errors of the unwarped views. A multi-scale loss builds one and calls it
    per scale; the photometric errors reuse one set of scratch tensors.

    Args:
        sample: the sample dict (``keyframe``, ``keyframe_pose``, ``keyframe_intrinsics``).
        views: V frames to warp.
        ssim_weight: lambda.
        automask: drop a view where its unwarped error is lower (official auto-masking).
        border: pixels at each view's border whose warp does not count.
    """

    def __init__(self, sample: dict, views: Sequence[View], *, ssim_weight: float, automask: bool, border: int = 0):
        keyframe = sample["keyframe"] + IMAGE_SHIFT
        b, _, h, w = keyframe.shape
        self.shape, self.v, self.border, self.ssim_weight = (b, h, w), len(views), border, ssim_weight
        # All views in one warp: stacked along the batch dimension.
        images = torch.cat([view.image for view in views]) + IMAGE_SHIFT
        if border > 0:
            inner = images.new_zeros(1, 1, h, w)
            inner[..., border : h - border, border : w - border] = 1
            images = torch.cat([images, inner.expand(images.shape[0], -1, -1, -1)], 1)
        self.images = images
        self.warp = FrameWarp(
            sample["keyframe_pose"].repeat(self.v, 1, 1),
            torch.cat([view.pose for view in views]),
            sample["keyframe_intrinsics"].repeat(self.v, 1, 1),
            torch.cat([view.intrinsics for view in views]),
            h,
            w,
        )
        self.reference = ssim_reference(keyframe)
        self.buffers = Buffers()
        self.identity = None
        if automask:
            with torch.no_grad():
                unwarped = images[:, :3].reshape(self.v, b, 3, h, w)
                self.identity = photometric_error_against(unwarped, self.reference, ssim_weight, self.buffers)

    def warped(self, inv_depth: torch.Tensor) -> WarpedViews:
        """The views warped with ``inv_depth`` (B, 1, H, W, 1/m) and their errors."""
        b, h, w = self.shape
        warped, valid = self.warp(self.images, (1 / inv_depth).repeat(self.v, 1, 1, 1))
        in_border = warped[:, 3:].reshape(self.v, b, 1, h, w) > INSIDE if self.border > 0 else None
        errors = photometric_error_against(
            warped[:, :3].reshape(self.v, b, 3, h, w), self.reference, self.ssim_weight, self.buffers
        )
        not_automasked = None if self.identity is None else ~(self.identity < errors)
        return WarpedViews(errors, valid.reshape(self.v, b, 1, h, w), in_border, not_automasked)

    def errors(self, inv_depth: torch.Tensor) -> torch.Tensor:
        """(B, V, H, W) errors of the views warped with ``inv_depth`` (B, 1, H, W, 1/m);
        +inf where a view does not count (outside the frame or its border, auto-masked).
        """
        return self.warped(inv_depth).view_errors()

    def min_error(self, inv_depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-pixel minimum over the views: ``(error, valid)``, (B, 1, H, W) each; the
        error is 0 where no view counts, ``valid`` is True where at least one does.
        """
        return self.warped(inv_depth).min_error()


def reprojection_errors(
    inv_depth: torch.Tensor, sample: dict, views: Sequence[View], *, ssim_weight: float, automask: bool, border: int = 0
) -> torch.Tensor:
    """(B, V, H, W) errors of every view warped into the keyframe with ``inv_depth`` (see :class:`Reprojection`)."""
    return Reprojection(sample, views, ssim_weight=ssim_weight, automask=automask, border=border).errors(inv_depth)


def min_reprojection(
    inv_depth: torch.Tensor, sample: dict, views: Sequence[View], *, ssim_weight: float, automask: bool, border: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-pixel minimum of :func:`reprojection_errors` over the views: ``(error, valid)``."""
    return Reprojection(sample, views, ssim_weight=ssim_weight, automask=automask, border=border).min_error(inv_depth)
