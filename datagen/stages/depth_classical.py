"""Depth stage, ``classical`` backend (no weights): D_t from the cost volume, D_t^S from stereo.

* **D_t** (temporal): the SSIM plane-sweep cost volume of the keyframe against
  its temporal frames (:func:`monorec.cost_volume.compute_cost_volume`, the
  network's own volume). Its best depth step per pixel, refined below the
  step by a parabola through the best step and its two neighbours (the steps
  are uniform in inverse depth, so the parabola lives in inverse depth). Two
  ways to combine the frames (``depth.classical.temporal_cost``):
  ``weighted`` is the paper's multi-frame volume C (eq. 4); ``min`` takes, per
  depth step, the smallest error over the frames (robust to a pixel being
  occluded in one of them, as a passing car does to a parked one).
* **D_t^S** (static): OpenCV's semi-global matcher on the rectified pair
  (``depth.classical.stereo: sgbm``) or the best step of the stereo cost
  volume (``cost_volume``).

Invalid pixels are flagged, never silently zero: D_t is invalid where no
temporal frame sees the pixel (the volume's validity) or where the volume is
flat (the best step beats the volume's mean by no more than
``depth.classical.min_cost_margin``: textureless surfaces, sky); D_t^S from
SGBM is invalid where the matcher or its left-right check gives no disparity
and where the match would fall outside the right image.

NOTE: both depths are clamped to the cost volume's depth range (3.03 m to
400 m by default). D_t cannot leave it, and a static surface nearer than the
range would otherwise show a depth ratio D_t^S / D_t < 1 that is only the
range's edge.
"""

from __future__ import annotations

import math
from typing import Union

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from datagen.config import ClassicalDepthConfig, SGBMConfig
from datagen.stages.types import DepthMaps
from datagen.stages.views import KeyframeViews, matrix, network_image, unit_image
from monorec.config import CostVolumeConfig
from monorec.cost_volume import compute_cost_volume, cost_volume_depths

SGBM_DISPARITY_SCALE = 16.0  # OpenCV returns fixed-point disparities * 16
DISPARITY_MULTIPLE = 16  # numDisparities must be a multiple of this
SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}
Device = Union[str, torch.device]


# ------------------------------------------------------------ cost volumes


def best_step_depth(
    cost: torch.Tensor,
    valid: torch.Tensor,
    inv_depth_min_max: tuple[float, float],
    *,
    subpixel: bool,
    min_margin: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Depth of the best step of a cost volume, with sub-step refinement.

    Args:
        cost: (B, D, H, W) matching score, higher is better (the cost volume
            C = 1 - 2 pe), step 0 the farthest depth.
        valid: (B, H, W) bool, pixels where at least one frame contributes.
        inv_depth_min_max: (nearest, farthest) inverse depth of the steps (1/m),
            uniform in between.
        subpixel: fit a parabola through the best step and its neighbours and
            take its vertex (at most half a step away); the end steps are not
            refined.
        min_margin: the best score must exceed the mean score over the steps
            by more than this; a flat volume (textureless surface) is invalid.

    Returns:
        depth: (B, H, W) float32 metres (meaningless where invalid).
        valid: (B, H, W) bool.
    """
    steps = cost.shape[1]
    best = cost.argmax(dim=1, keepdim=True)
    c0 = cost.gather(1, best)
    offset = torch.zeros_like(c0)
    if subpixel and steps >= 3:
        prev = cost.gather(1, (best - 1).clamp_min(0))
        nxt = cost.gather(1, (best + 1).clamp_max(steps - 1))
        curvature = prev - 2 * c0 + nxt
        interior = (best > 0) & (best < steps - 1) & (curvature < 0)
        # Vertex of the parabola through (-1, prev), (0, c0), (1, nxt).
        vertex = 0.5 * (prev - nxt) / torch.where(interior, curvature, torch.ones_like(curvature))
        offset = torch.where(interior, vertex.clamp(-0.5, 0.5), offset)
    near, far = inv_depth_min_max
    inv = far + (best.float() + offset) * (near - far) / (steps - 1)
    margin = c0 - cost.mean(dim=1, keepdim=True)
    ok = valid & (margin[:, 0] > min_margin)
    return (1.0 / inv[:, 0]).float(), ok


def aggregate_cost(cost: torch.Tensor, valid: torch.Tensor, window: int) -> torch.Tensor:
    """Box-filter a score volume over ``window`` x ``window`` valid pixels (classical cost aggregation).

    A 3x3 SSIM score is noisy per pixel; averaging it over a window before
    the argmax is what block matching does, at the price of blurring depth
    edges by about half the window.

    Args:
        cost: (B, D, H, W) scores.
        valid: (B, H, W) bool; invalid pixels do not enter the averages.
        window: odd window size in pixels (1 = no aggregation).

    Returns:
        (B, D, H, W) averaged scores (the input where no valid pixel is near).
    """
    if window <= 1:
        return cost
    weight = valid[:, None].to(cost.dtype)
    pad = window // 2
    num = F.avg_pool2d(cost * weight, window, stride=1, padding=pad, count_include_pad=True)
    den = F.avg_pool2d(weight, window, stride=1, padding=pad, count_include_pad=True)
    return torch.where(den > 0, num / den.clamp_min(torch.finfo(cost.dtype).tiny), cost)


def _box(x: torch.Tensor, window: int) -> torch.Tensor:
    """Mean over a ``window`` x ``window`` box, (B, C, H, W), borders averaged over what exists."""
    return F.avg_pool2d(x, window, stride=1, padding=window // 2, count_include_pad=False)


def guided_aggregate(cost: torch.Tensor, guide: torch.Tensor, window: int, eps: float) -> torch.Tensor:
    """Edge-aware aggregation: a guided filter of every score slice (fast cost-volume filtering).

    Each depth slice is replaced by a locally linear function of the guide
    image (He et al., guided filter; Hosni et al. used it on cost volumes), so
    scores are averaged within surfaces of similar colour and not across an
    object's silhouette, unlike a box filter.

    Args:
        cost: (B, D, H, W) scores.
        guide: (B, 1, H, W) grey keyframe in [0, 1].
        window: odd window size in pixels.
        eps: regularisation (squared grey levels in [0, 1] units): larger
            behaves more like a box filter.

    Returns:
        (B, D, H, W) filtered scores.
    """
    mean_i = _box(guide, window)
    var_i = _box(guide * guide, window) - mean_i * mean_i
    mean_p = _box(cost, window)
    cov_ip = _box(cost * guide, window) - mean_i * mean_p
    a = cov_ip / (var_i + eps)
    b = mean_p - a * mean_i
    return _box(a, window) * guide + _box(b, window)


def temporal_cost(
    keyframe: torch.Tensor,
    pose: torch.Tensor,
    intrinsics: torch.Tensor,
    frames: list[torch.Tensor],
    poses: list[torch.Tensor],
    cost_volume: CostVolumeConfig,
    combine: str,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Score volume and pixel validity of a keyframe against ``frames``.

    Args:
        keyframe: (1, 3, H, W) in [-0.5, 0.5].
        pose: (1, 4, 4) camera-to-world pose of the keyframe.
        intrinsics: (1, 4, 4), shared by all frames (pixels).
        frames: F images (1, 3, H, W) in [-0.5, 0.5].
        poses: their F camera-to-world poses (1, 4, 4).
        cost_volume: the ``cost_volume`` section (steps, range, alpha).
        combine: ``weighted`` (paper's C) or ``min`` (best frame per step).

    Returns:
        cost: (1, D, H, W), higher is better; valid: (1, H, W) bool.
    """
    depths = cost_volume_depths(cost_volume.inv_depth_min_max, cost_volume.depth_steps, device=keyframe.device)
    cv = compute_cost_volume(
        keyframe,
        pose,
        intrinsics,
        frames,
        poses,
        [intrinsics] * len(frames),
        depths,
        alpha=cost_volume.alpha,
        patch_size=cost_volume.patch_size,
    )
    if combine == "weighted":
        # C is 0 where the eq. 4 weights sum to 0: every frame flat or invalid.
        return cv.cost_volume, cv.weights.sum(dim=1)[:, 0] > 0
    if combine == "min":
        frame_valid = cv.valid[:, :, 0]  # (B, F, H, W)
        errors = cv.errors.masked_fill(~frame_valid[:, :, None], math.inf)
        best = errors.amin(dim=1)
        any_valid = frame_valid.any(dim=1)
        return torch.where(any_valid[:, None], 1 - 2 * best, torch.zeros_like(best)), any_valid
    raise ValueError(f"unknown temporal cost combination {combine!r}")


def temporal_depth(
    views: KeyframeViews, cost_volume: CostVolumeConfig, classical: ClassicalDepthConfig, device: Device = "cpu"
) -> tuple[np.ndarray, np.ndarray]:
    """D_t: (H, W) float32 metres and (H, W) bool validity, from the temporal frames."""
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: D_t needs at least one temporal frame")
    cost, valid = temporal_cost(
        network_image(views.keyframe, device),
        matrix(views.pose, device),
        matrix(views.intrinsics, device),
        [network_image(f, device) for f in views.frames],
        [matrix(p, device) for p in views.frame_poses],
        cost_volume,
        classical.temporal_cost,
    )
    cost = _aggregate(cost, valid, views, classical, device)
    depth, ok = best_step_depth(
        cost, valid, cost_volume.inv_depth_min_max, subpixel=classical.subpixel, min_margin=classical.min_cost_margin
    )
    return _clamped(depth[0], ok[0], cost_volume)


def _aggregate(cost, valid, views: KeyframeViews, classical: ClassicalDepthConfig, device: Device) -> torch.Tensor:
    """The configured cost aggregation (``depth.classical.aggregation``)."""
    if classical.aggregation == "box":
        return aggregate_cost(cost, valid, classical.aggregation_window)
    if classical.aggregation == "guided":
        guide = unit_image(views.keyframe, device).mean(dim=1, keepdim=True)
        return guided_aggregate(cost, guide, classical.aggregation_window, classical.guided_eps)
    raise ValueError(f"unknown depth.classical.aggregation {classical.aggregation!r}")


def stereo_cost_volume_depth(
    views: KeyframeViews, cost_volume: CostVolumeConfig, classical: ClassicalDepthConfig, device: Device = "cpu"
) -> tuple[np.ndarray, np.ndarray]:
    """D_t^S from the stereo cost volume C^S (single frame, so ``weighted`` = plain)."""
    cost, valid = temporal_cost(
        network_image(views.keyframe, device),
        matrix(views.pose, device),
        matrix(views.intrinsics, device),
        [network_image(views.stereo, device)],
        [matrix(views.stereo_pose, device)],
        cost_volume,
        "weighted",
    )
    cost = _aggregate(cost, valid, views, classical, device)
    depth, ok = best_step_depth(
        cost, valid, cost_volume.inv_depth_min_max, subpixel=classical.subpixel, min_margin=classical.min_cost_margin
    )
    return _clamped(depth[0], ok[0], cost_volume)


def _clamped(depth: torch.Tensor, valid: torch.Tensor, cost_volume: CostVolumeConfig) -> tuple[np.ndarray, np.ndarray]:
    near, far = cost_volume.inv_depth_min_max
    d = depth.clamp(1.0 / near, 1.0 / far).cpu().numpy().astype(np.float32)
    return d, valid.cpu().numpy()


# ------------------------------------------------------------------- SGBM


def sgbm_disparity_range(sgbm: SGBMConfig, fx: float, baseline: float, inv_depth_near: float) -> int:
    """NumDisparities to use: the config's, raised to cover the nearest depth when asked.

    Args:
        sgbm: the ``depth.classical.sgbm`` section.
        fx: focal length in pixels of the target size.
        baseline: metres.
        inv_depth_near: nearest inverse depth of the cost volume (1/m).

    Returns:
        A multiple of 16 pixels.
    """
    needed = fx * baseline * inv_depth_near
    count = sgbm.num_disparities
    if sgbm.cover_depth_range and needed >= count:
        # The largest disparity searched is count - 1.
        count = int(math.ceil((needed + 1) / DISPARITY_MULTIPLE) * DISPARITY_MULTIPLE)
    return count


def sgbm_disparity(left: np.ndarray, right: np.ndarray, sgbm: SGBMConfig, num_disparities: int) -> np.ndarray:
    """Left-image disparity of a rectified pair with OpenCV's StereoSGBM.

    Args:
        left: (H, W, 3) uint8 RGB left image.
        right: (H, W, 3) uint8 RGB right image.
        sgbm: matcher settings.
        num_disparities: search range (multiple of 16), pixels.

    Returns:
        (H, W) float32 disparity in pixels; negative where OpenCV found none
        (including its left-right consistency check, ``disp12_max_diff``).
    """
    channels = left.shape[2]
    area = sgbm.block_size * sgbm.block_size
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num_disparities,
        blockSize=sgbm.block_size,
        P1=sgbm.p1 * channels * area,
        P2=sgbm.p2 * channels * area,
        disp12MaxDiff=sgbm.disp12_max_diff,
        uniquenessRatio=sgbm.uniqueness_ratio,
        speckleWindowSize=sgbm.speckle_window_size,
        speckleRange=sgbm.speckle_range,
        mode=SGBM_MODES[sgbm.mode],
    )
    pad = num_disparities if sgbm.pad_left else 0
    # OpenCV leaves the leftmost numDisparities columns without a disparity;
    # padding both images moves that band off the image.
    lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = matcher.compute(np.ascontiguousarray(lp[..., ::-1]), np.ascontiguousarray(rp[..., ::-1]))
    return raw[:, pad:].astype(np.float32) / SGBM_DISPARITY_SCALE


def sgbm_depth(views: KeyframeViews, cost_volume: CostVolumeConfig, sgbm: SGBMConfig) -> tuple[np.ndarray, np.ndarray]:
    """D_t^S from SGBM: (H, W) float32 metres and (H, W) bool validity."""
    near, far = cost_volume.inv_depth_min_max
    count = sgbm_disparity_range(sgbm, views.fx, views.baseline, near)
    disparity = sgbm_disparity(views.keyframe, views.stereo, sgbm, count)
    columns = np.arange(disparity.shape[1], dtype=np.float32)[None, :]
    # A match left of the right image's first column is not a match (the
    # padded band), whatever OpenCV says.
    valid = (disparity > 0) & (columns - disparity >= 0)
    depth = np.where(valid, views.fx * views.baseline / np.where(valid, disparity, 1.0), 0.0)
    depth = np.clip(depth, 1.0 / near, 1.0 / far).astype(np.float32)
    return depth, valid


# ------------------------------------------------------------------ stage


def classical_depth(
    views: KeyframeViews, cost_volume: CostVolumeConfig, classical: ClassicalDepthConfig, device: Device = "cpu"
) -> DepthMaps:
    """The depth stage, classical backend: D_t and D_t^S of one keyframe.

    Args:
        views: keyframe, temporal frames (at least one) and stereo frame.
        cost_volume: the ``cost_volume`` section.
        classical: the ``depth.classical`` section.
        device: where the cost volumes are computed (SGBM runs on the CPU).

    Returns:
        :class:`DepthMaps` in metres with validity maps.
    """
    temporal, temporal_valid = temporal_depth(views, cost_volume, classical, device)
    if classical.stereo == "sgbm":
        static, static_valid = sgbm_depth(views, cost_volume, classical.sgbm)
    elif classical.stereo == "cost_volume":
        static, static_valid = stereo_cost_volume_depth(views, cost_volume, classical, device)
    else:
        raise ValueError(f"unknown depth.classical.stereo {classical.stereo!r}")
    return DepthMaps(temporal, temporal_valid, static, static_valid)
