"""Moving stage: the paper's 2-of-3 rule on per-pixel evidence (supplement A), and options.

Three criteria per keyframe pixel x (D_t temporal depth, D_t^S static depth):

1. ``e1 = pe_stereo(x, D_t(x)) > t1``: the stereo frame warped into t with D_t;
   a moving object's D_t is wrong, so the stereo frame does not fit.
2. ``e2 = combine_t' pe_t'(x, D_t^S(x)) > t2``: each temporal frame warped into
   t with D_t^S; a moving object is elsewhere in t'. ``combine`` is
   ``moving.temporal_reduction``: ``mean`` (paper) or ``min`` over the frames.
3. ``e3 = max(D_t/D_t^S, D_t^S/D_t) > t3``.

x is *moving* when at least ``moving.min_votes`` (2) criteria hold. A
criterion whose inputs are invalid at x (no valid depth, a warp leaving the
frame, a perceptual window touching invalid pixels) is *not valid* there and
never counts as a vote. ``evidence`` marks the pixels where a decision is
possible: at least ``moving.min_valid_criteria`` criteria are valid (the
paper: 2, so that 2 votes are reachable). With fewer valid criteria than
``min_votes`` the votes needed are the valid criteria (all of them), so
``min_valid_criteria: 1`` lets a pixel with one valid criterion decide on it.

Options beyond the paper (off by default):

* ``moving.occlusion: static_depth``: a temporal frame t' does not count for x when the point
  x at D_t^S(x) is hidden in t' behind a nearer surface: its depth in t'
  exceeds the neighbour's own static depth D_t'^S at the pixel it lands on by
  more than ``moving.occlusion_tolerance`` (relative). That removes the
  false e2 of a parked car that a passing car covers in t-1 or t+1; and
  where no temporal frame sees x unoccluded, D_t is the occluder's depth, so
  e1 and e3 are not valid there either.

* ``moving.min_texture``: e1 and e2 count only on textured keyframe pixels
  (:func:`texture_mask`): a plain-coloured body gives a low error whatever
  it does.
* ``moving.depth_test: inverse_difference``: criterion 3 compares inverse
  depths, ``|1/D_t - 1/D_t^S| > moving.inverse_depth_threshold``. The cost
  volume's steps and noise are uniform in inverse depth, so a ratio test
  fires on far static objects (one step at 75 m is a ratio of 5) and misses
  near movers; an inverse-depth test does neither.
* ``moving.pooling: instance``: the rule is applied to each instance's
  statistics (mean errors, median log depth ratio over its valid pixels,
  :func:`instance_votes`) instead of pixel by pixel; every pixel of an
  instance then gets the instance's decision. Pixels outside instances keep
  the per-pixel rule (they never enter a mask, only the previews).
* ``moving.silhouette`` (with instance pooling): a fourth criterion, the
  share of the instance's pixels that the camera motion alone moves off its
  outline in a temporal frame (:mod:`datagen.stages.silhouette`); it needs
  no texture and uses the temporal frames' instances. It votes like the
  others (``min_votes`` of the valid criteria).

The stage is a pure function of images, poses, depths and a perceptual error
(:class:`~datagen.stages.perceptual.PerceptualError`).
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F

from datagen.config import MovingConfig
from datagen.stages.perceptual import PerceptualError
from datagen.stages.silhouette import silhouette_leave
from datagen.stages.types import DepthMaps, Instances, MovingEvidence
from datagen.stages.views import KeyframeViews, matrix, unit_image
from monorec.geometry import backproject, normalize_pixels, project, relative_pose, warp_frame

Device = Union[str, torch.device]
TEXTURE_WINDOW = 3  # the SSIM window of the weight-free error


def _depth_tensor(depth: np.ndarray, valid: np.ndarray, device: Device) -> torch.Tensor:
    """(H, W) metres + validity -> (1, 1, H, W) with 0 where invalid (warp_frame's invalid)."""
    d = torch.from_numpy(np.where(valid, depth, 0.0).astype(np.float32)).to(device)
    return d[None, None]


def stereo_error(
    views: KeyframeViews, depth: DepthMaps, perceptual: PerceptualError
) -> tuple[torch.Tensor, torch.Tensor]:
    """pe_stereo(x, D_t(x)): the stereo frame warped into t with D_t.

    Returns:
        error (H, W) float32 and valid (H, W) bool, on the perceptual device.
    """
    dev = perceptual.device
    d = _depth_tensor(depth.temporal, depth.temporal_valid, dev)
    k = matrix(views.intrinsics, dev)
    warped, valid = warp_frame(
        unit_image(views.stereo, dev), d, matrix(views.pose, dev), matrix(views.stereo_pose, dev), k
    )
    err, ok = perceptual.error(unit_image(views.keyframe, dev), warped, valid)
    return err[0], ok[0]


def occluded_in_frames(
    views: KeyframeViews,
    static: torch.Tensor,
    neighbour_static: list[Optional[DepthMaps]],
    tolerance: float,
) -> torch.Tensor:
    """Keyframe pixels hidden in each temporal frame, by the frames' own static depth.

    Args:
        views: the keyframe and its temporal frames.
        static: (1, 1, H, W) D_t^S in metres, 0 where invalid.
        neighbour_static: per temporal frame its :class:`DepthMaps` (only the
            static depth is used), or None when unknown.
        tolerance: relative depth margin; hidden when the projected depth
            exceeds the frame's depth by more than ``tolerance`` times it.

    Returns:
        (F, H, W) bool, True where x is hidden in t' (False where unknown).
    """
    dev = static.device
    _, _, h, w = static.shape
    k = matrix(views.intrinsics, dev)
    points = backproject(static, k)
    out = torch.zeros(len(views.frames), h, w, dtype=torch.bool, device=dev)
    for i, (frame_pose, other) in enumerate(zip(views.frame_poses, neighbour_static)):
        if other is None:
            continue
        pixels, z = project(points, k, relative_pose(matrix(frame_pose, dev), matrix(views.pose, dev)))
        grid = normalize_pixels(pixels.transpose(1, 2).reshape(1, h, w, 2), h, w)
        their = _depth_tensor(other.static, other.static_valid, dev)
        # Nearest neighbour: a bilinear mix of a near edge and the background
        # behind it would be neither surface.
        seen = F.grid_sample(their, grid, mode="nearest", padding_mode="zeros", align_corners=False)[0, 0]
        z = z.reshape(h, w)
        out[i] = (seen > 0) & (static[0, 0] > 0) & (z > seen * (1.0 + tolerance))
    return out


def temporal_error(
    views: KeyframeViews,
    depth: DepthMaps,
    perceptual: PerceptualError,
    reduction: str,
    occluded: Optional[torch.Tensor] = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """combine_t' pe_t'(x, D_t^S(x)) over the temporal frames valid at x.

    Args:
        views: keyframe and temporal frames.
        depth: D_t^S is used.
        perceptual: the error backend.
        reduction: ``mean`` (paper) or ``min`` over the frames valid at x.
        occluded: (F, H, W) bool, frames to ignore per pixel (occlusion), or None.

    Returns:
        error (H, W) float32 and valid (H, W) bool (at least one frame valid,
        not occluded).
    """
    dev = perceptual.device
    n = len(views.frames)
    d = _depth_tensor(depth.static, depth.static_valid, dev).expand(n, -1, -1, -1)
    k = matrix(views.intrinsics, dev).expand(n, -1, -1)
    frames = torch.cat([unit_image(f, dev) for f in views.frames])
    poses = torch.cat([matrix(p, dev) for p in views.frame_poses])
    warped, valid = warp_frame(frames, d, matrix(views.pose, dev).expand(n, -1, -1), poses, k)
    err, ok = perceptual.error(unit_image(views.keyframe, dev), warped, valid)  # (F, H, W)
    if occluded is not None:
        ok = ok & ~occluded.to(dev)
    count = ok.sum(dim=0)
    if reduction == "mean":
        combined = torch.where(ok, err, torch.zeros_like(err)).sum(dim=0) / count.clamp_min(1)
    elif reduction == "min":
        combined = torch.where(ok, err, torch.full_like(err, float("inf"))).amin(dim=0)
    else:
        raise ValueError(f"unknown moving.temporal_reduction {reduction!r}")
    any_ok = count > 0
    return torch.where(any_ok, combined, torch.zeros_like(combined)), any_ok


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


def inverse_depth_difference(depth: DepthMaps) -> tuple[np.ndarray, np.ndarray]:
    """|1/D_t - 1/D_t^S| in 1/m (0 where invalid) and its (H, W) validity."""
    valid = depth.temporal_valid & depth.static_valid & (depth.temporal > 0) & (depth.static > 0)
    a = np.where(valid, depth.temporal, 1.0)
    b = np.where(valid, depth.static, 1.0)
    return np.where(valid, np.abs(1.0 / a - 1.0 / b), 0.0).astype(np.float32), valid


def depth_ratio(depth: DepthMaps) -> tuple[np.ndarray, np.ndarray]:
    """max(D_t/D_t^S, D_t^S/D_t): (H, W) float32 (1 where invalid) and (H, W) bool validity."""
    valid = depth.temporal_valid & depth.static_valid & (depth.temporal > 0) & (depth.static > 0)
    a = np.where(valid, depth.temporal, 1.0)
    b = np.where(valid, depth.static, 1.0)
    return np.maximum(a / b, b / a).astype(np.float32), valid


def combine_votes(
    criteria: tuple[np.ndarray, ...], valid: tuple[np.ndarray, ...], *, min_votes: int, min_valid: int
) -> tuple[np.ndarray, np.ndarray]:
    """Moving pixels and evidence from per-criterion decisions.

    Args:
        criteria: per criterion, (H, W) bool: the criterion holds (only
            meaningful where valid).
        valid: per criterion, (H, W) bool validity.
        min_votes: votes needed (fewer where fewer criteria are valid, see the
            module docstring).
        min_valid: valid criteria a pixel needs for a decision.

    Returns:
        moving: (H, W) bool; evidence: (H, W) bool.
    """
    n_valid = np.sum(valid, axis=0)
    votes = np.sum([c & v for c, v in zip(criteria, valid)], axis=0)
    evidence = n_valid >= min_valid
    needed = np.minimum(min_votes, n_valid)
    moving = evidence & (votes >= needed) & (votes > 0)
    return moving, evidence


def instance_votes(
    errors: tuple[np.ndarray, np.ndarray],
    depth_value: np.ndarray,
    valid: tuple[np.ndarray, np.ndarray, np.ndarray],
    masks: np.ndarray,
    *,
    thresholds: tuple[float, float, float],
    min_pixels: int,
    min_votes: int,
    min_valid: int,
    instance_criteria: Sequence[tuple[np.ndarray, float]] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 2-of-3 rule on instance statistics instead of single pixels (``moving.pooling: instance``).

    Per instance, each criterion is evaluated once on the instance's valid
    pixels: the mean stereo error > t1, the mean temporal error > t2, and
    ``|median depth value| > t3`` where the depth value is ``log(D_t/D_t^S)``
    (threshold ``log t3``) or ``|1/D_t - 1/D_t^S|`` (``moving.depth_test``). A criterion with fewer than
    ``min_pixels`` valid pixels in the instance is not valid for it. Per-pixel
    errors are noisy (a 3x3 SSIM window, a cost volume that is only
    sub-pixel accurate far away), the instance statistics much less so.

    Args:
        errors: (H, W) stereo and temporal errors.
        depth_value: (H, W) log(D_t / D_t^S) or |1/D_t - 1/D_t^S| (1/m).
        valid: (H, W) bool validity of the three criteria.
        masks: (N, H, W) bool instance masks (later instances win where they overlap).
        thresholds: t1, t2 (perceptual units) and the depth value's threshold.
        min_pixels: valid pixels a criterion needs within an instance.
        min_votes: as in :func:`combine_votes`, per instance.
        min_valid: as in :func:`combine_votes`, per instance.
        instance_criteria: further criteria given per instance: ``(values,
            threshold)`` with values (N,) float (NaN: not valid for that
            instance); each holds where the value exceeds its threshold.

    Returns:
        moving: (H, W) bool, pixels of instances voted moving;
        evidence: (H, W) bool, pixels of instances with enough valid criteria;
        covered: (H, W) bool, pixels of any instance (outside them the caller
        keeps its per-pixel decision).
    """
    hw = depth_value.shape
    moving = np.zeros(hw, bool)
    evidence = np.zeros(hw, bool)
    covered = masks.any(axis=0) if len(masks) else np.zeros(hw, bool)
    t1, t2, t3 = thresholds
    values = (errors[0], errors[1], depth_value)
    # One pass per instance (not per pixel): N is small, and a median needs the instance's pixels.
    for i, mask in enumerate(masks):
        votes = n_valid = 0
        for k, (v, ok) in enumerate(zip(values, valid)):
            pixels = v[mask & ok]
            if pixels.size < min_pixels:
                continue
            n_valid += 1
            if k < 2:
                votes += bool(pixels.mean() > (t1, t2)[k])
            else:
                votes += bool(abs(float(np.median(pixels))) > t3)
        for per_instance, threshold in instance_criteria:
            if np.isfinite(per_instance[i]):
                n_valid += 1
                votes += bool(per_instance[i] > threshold)
        decided = n_valid >= min_valid
        evidence[mask] = decided
        moving[mask] = decided and votes >= min(min_votes, n_valid) and votes > 0
    return moving, evidence, covered


def moving_evidence(
    views: KeyframeViews,
    depth: DepthMaps,
    perceptual: PerceptualError,
    moving: MovingConfig,
    neighbour_depths: Optional[Mapping[int, DepthMaps]] = None,
    instances: Optional[Instances] = None,
    neighbour_instances: Optional[Mapping[int, Instances]] = None,
) -> MovingEvidence:
    """The moving stage of one keyframe.

    Args:
        views: keyframe, temporal frames (at least one) and stereo frame.
        depth: D_t and D_t^S of the keyframe.
        perceptual: the perceptual error with its thresholds t1, t2.
        moving: the ``moving`` section (t3, votes, reduction, options).
        neighbour_depths: frame id -> :class:`DepthMaps` of temporal frames,
            for ``moving.occlusion: static_depth`` (frames missing from it are
            not checked).
        instances: the keyframe's instances, for ``moving.pooling: instance``.
        neighbour_instances: frame id -> :class:`Instances` of temporal
            frames, for ``moving.silhouette`` (frames missing from it are not used).

    Returns:
        :class:`MovingEvidence` with the three error maps, their validity,
        the moving-pixel map and the evidence map, all (H, W) numpy.
    """
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: the moving stage needs at least one temporal frame")
    with torch.no_grad():
        e1, ok1 = stereo_error(views, depth, perceptual)
        occluded = None
        if moving.occlusion == "static_depth":
            others = [None if neighbour_depths is None else neighbour_depths.get(i) for i in views.frame_ids]
            static = _depth_tensor(depth.static, depth.static_valid, perceptual.device)
            occluded = occluded_in_frames(views, static, others, moving.occlusion_tolerance)
        e2, ok2 = temporal_error(views, depth, perceptual, moving.temporal_reduction, occluded)
    e1, ok1, e2, ok2 = (t.cpu().numpy() for t in (e1, ok1, e2, ok2))
    if occluded is not None:
        # D_t came from the temporal frames; where every frame that sees x
        # sees something in front of it instead, D_t is that occluder's depth,
        # not x's, and the criteria built on D_t (e1, e3) are not evidence.
        ok1 = ok1 & ok2
    textured = texture_mask(views.keyframe, moving.min_texture)
    ok1, ok2 = ok1 & textured, ok2 & textured
    ratio, ok3 = depth_ratio(depth)
    if occluded is not None:
        ok3 = ok3 & ok2
    if moving.depth_test == "ratio":
        depth_holds = ratio > moving.depth_ratio_threshold
    else:
        difference, _ = inverse_depth_difference(depth)
        depth_holds = difference > moving.inverse_depth_threshold
    criteria = (e1 > perceptual.stereo_threshold, e2 > perceptual.temporal_threshold, depth_holds)
    is_moving, evidence = combine_votes(
        criteria, (ok1, ok2, ok3), min_votes=moving.min_votes, min_valid=moving.min_valid_criteria
    )
    if moving.pooling == "instance":
        if instances is None:
            raise ValueError("moving.pooling is 'instance' but no instances were given")
        if moving.depth_test == "ratio":
            with np.errstate(divide="ignore", invalid="ignore"):
                depth_value = np.log(np.where(ok3, depth.temporal, 1.0) / np.where(ok3, depth.static, 1.0))
            depth_threshold = float(np.log(moving.depth_ratio_threshold))
        else:
            depth_value, depth_threshold = difference, moving.inverse_depth_threshold
        extra = []
        if moving.silhouette:
            others = [None if neighbour_instances is None else neighbour_instances.get(i) for i in views.frame_ids]
            leave = silhouette_leave(
                views,
                depth,
                instances,
                others,
                None if occluded is None else occluded.cpu().numpy(),
                erosion=moving.silhouette_erosion,
                disparity_tolerance=moving.silhouette_disparity_tolerance,
                min_pixels=moving.silhouette_min_pixels,
            )
            extra.append((leave, moving.silhouette_threshold))
        pooled, pooled_evidence, covered = instance_votes(
            (e1, e2),
            depth_value,
            (ok1, ok2, ok3),
            instances.masks,
            thresholds=(perceptual.stereo_threshold, perceptual.temporal_threshold, depth_threshold),
            min_pixels=moving.pool_min_pixels,
            min_votes=moving.min_votes,
            min_valid=moving.min_valid_criteria,
            instance_criteria=extra,
        )
        is_moving = np.where(covered, pooled, is_moving)
        evidence = np.where(covered, pooled_evidence, evidence)
    return MovingEvidence(
        stereo_error=e1.astype(np.float32),
        stereo_valid=ok1,
        temporal_error=e2.astype(np.float32),
        temporal_valid=ok2,
        depth_ratio=ratio,
        ratio_valid=ok3,
        moving=is_moving,
        evidence=evidence,
    )
