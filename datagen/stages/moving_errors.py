"""The photometric criteria of the moving stage: e1 (stereo) and e2 (temporal), and the texture gate.

* ``e1 = pe_stereo(x, D_t(x))``: the stereo frame warped into t with the
  temporal depth D_t; a moving object's D_t is wrong, so the stereo frame
  does not fit.
* ``e2 = combine_t' pe_t'(x, D_t^S(x))``: each temporal frame warped into t
  with the static depth D_t^S; a moving object is elsewhere in t'.
  ``combine`` is ``moving.temporal_reduction``: ``mean`` (paper) or ``min``
  over the frames valid at x.
* ``moving.min_texture`` (:func:`texture_gate`): e1 and e2 count only on
  textured keyframe pixels; a plain-coloured body gives a low error whatever
  it does.

A criterion is *valid* at x where its warp stays inside the frame with a
valid depth and the perceptual window touches no invalid pixel.
"""

from __future__ import annotations

from typing import Optional, Union

import numpy as np
import torch
import torch.nn.functional as F

from datagen.stages.perceptual import PerceptualBackend
from datagen.stages.types import DepthMaps
from datagen.stages.views import KeyframeViews, matrix, unit_image
from monorec import warp_frame

Device = Union[str, torch.device]
TEXTURE_WINDOW = 3  # the SSIM window of the weight-free error


def depth_tensor(depth: np.ndarray, valid: np.ndarray, device: Device) -> torch.Tensor:
    """(H, W) metres + validity -> (1, 1, H, W) with 0 where invalid (warp_frame's invalid)."""
    d = torch.from_numpy(np.where(valid, depth, 0.0).astype(np.float32)).to(device)
    return d[None, None]


def stereo_error(
    views: KeyframeViews, depth: DepthMaps, perceptual: PerceptualBackend, keyframe: Optional[torch.Tensor] = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """pe_stereo(x, D_t(x)): the stereo frame warped into t with D_t.

    Args:
        views: the keyframe and its stereo frame.
        depth: D_t is used.
        perceptual: the error backend.
        keyframe: ``unit_image(views.keyframe)`` on the perceptual device, or
            None to make it; one tensor passed to both errors lets the
            backend keep its terms of the keyframe between them.

    Returns:
        error (H, W) float32 and valid (H, W) bool, on the perceptual device.
    """
    dev = perceptual.device
    keyframe = unit_image(views.keyframe, dev) if keyframe is None else keyframe
    d = depth_tensor(depth.temporal, depth.temporal_valid, dev)
    k = matrix(views.intrinsics, dev)
    warped, valid = warp_frame(
        unit_image(views.stereo, dev), d, matrix(views.pose, dev), matrix(views.stereo_pose, dev), k
    )
    err, ok = perceptual.error(keyframe, warped, valid)
    return err[0], ok[0]


def temporal_errors(
    views: KeyframeViews, depth: DepthMaps, perceptual: PerceptualBackend, keyframe: Optional[torch.Tensor] = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """pe_t'(x, D_t^S(x)) of every temporal frame, before they are combined (``keyframe``: :func:`stereo_error`).

    Returns:
        error (F, H, W) float32 and valid (F, H, W) bool, on the perceptual device.
    """
    dev = perceptual.device
    keyframe = unit_image(views.keyframe, dev) if keyframe is None else keyframe
    n = len(views.frames)
    d = depth_tensor(depth.static, depth.static_valid, dev).expand(n, -1, -1, -1)
    k = matrix(views.intrinsics, dev).expand(n, -1, -1)
    frames = torch.cat([unit_image(f, dev) for f in views.frames])
    poses = torch.cat([matrix(p, dev) for p in views.frame_poses])
    warped, valid = warp_frame(frames, d, matrix(views.pose, dev).expand(n, -1, -1), poses, k)
    return perceptual.error(keyframe, warped, valid)


def combine_frames(
    err: torch.Tensor, ok: torch.Tensor, reduction: str, occluded: Optional[torch.Tensor] = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Combine per-frame errors (F, H, W) over the frames valid (and not occluded) at each pixel.

    Args:
        err: (F, H, W) float32 errors.
        ok: (F, H, W) bool validity.
        reduction: ``mean`` (paper) or ``min``.
        occluded: (F, H, W) bool, frames to ignore per pixel (occlusion), or None.

    Returns:
        error (H, W) float32 (0 where no frame counts) and valid (H, W) bool.
    """
    if occluded is not None:
        ok = ok & ~occluded.to(ok.device)
    count = ok.sum(dim=0)
    if reduction == "mean":
        combined = torch.where(ok, err, torch.zeros_like(err)).sum(dim=0) / count.clamp_min(1)
    elif reduction == "min":
        combined = torch.where(ok, err, torch.full_like(err, float("inf"))).amin(dim=0)
    else:
        raise ValueError(f"unknown moving.temporal_reduction {reduction!r}")
    any_ok = count > 0
    return torch.where(any_ok, combined, torch.zeros_like(combined)), any_ok


def temporal_error(
    views: KeyframeViews,
    depth: DepthMaps,
    perceptual: PerceptualBackend,
    reduction: str,
    occluded: Optional[torch.Tensor] = None,
    keyframe: Optional[torch.Tensor] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """combine_t' pe_t'(x, D_t^S(x)) over the temporal frames valid at x.

    Args:
        views: keyframe and temporal frames.
        depth: D_t^S is used.
        perceptual: the error backend.
        reduction: ``mean`` (paper) or ``min`` over the frames valid at x.
        occluded: (F, H, W) bool, frames to ignore per pixel (occlusion), or None.
        keyframe: as :func:`stereo_error`'s.

    Returns:
        error (H, W) float32 and valid (H, W) bool (at least one frame valid,
        not occluded).
    """
    err, ok = temporal_errors(views, depth, perceptual, keyframe)
    return combine_frames(err, ok, reduction, occluded)


def texture_mask(image: np.ndarray, min_std: float, window: int = TEXTURE_WINDOW) -> np.ndarray:
    """Pixels whose grey-level standard deviation over a ``window`` x ``window`` patch reaches ``min_std``.

    Photometric errors carry no motion evidence on a uniform surface: a
    plain-coloured body matches itself shifted, so its interior says
    "static" whatever it does. Only textured pixels (and edges) count.

    Args:
        image: (H, W, 3) uint8 RGB.
        min_std: grey standard deviation threshold, in [0, 1] units.
        window: odd patch size (the SSIM window).

    Returns:
        (H, W) bool.
    """
    if min_std <= 0:
        return np.ones(image.shape[:2], bool)
    grey = unit_image(image).mean(dim=1, keepdim=True)
    mean = F.avg_pool2d(grey, window, stride=1, padding=window // 2, count_include_pad=False)
    mean_sq = F.avg_pool2d(grey * grey, window, stride=1, padding=window // 2, count_include_pad=False)
    std = (mean_sq - mean * mean).clamp_min(0).sqrt()
    return (std[0, 0] >= min_std).numpy()


def texture_gate(
    keyframe: np.ndarray, min_std: float, stereo_valid: np.ndarray, temporal_valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``moving.min_texture``: the validity of e1 and e2, (H, W) bool each, limited to textured pixels."""
    textured = texture_mask(keyframe, min_std)
    return stereo_valid & textured, temporal_valid & textured
