"""Moving stage: the paper's 2-of-3 rule on per-pixel evidence (supplement A), and options.

Three criteria per keyframe pixel x (D_t temporal depth, D_t^S static depth):

1. ``e1 = pe_stereo(x, D_t(x)) > t1``;
2. ``e2 = combine_t' pe_t'(x, D_t^S(x)) > t2`` (:mod:`datagen.stages.moving_errors`);
3. the depth test, ``max(D_t/D_t^S, D_t^S/D_t) > t3`` (:mod:`datagen.stages.moving_depth_criterion`).

x is *moving* when at least ``moving.min_votes`` (2) valid criteria hold;
*evidence* marks the pixels with enough valid criteria to decide
(:mod:`datagen.stages.moving_votes`).

:func:`moving_evidence` composes the steps; each option beyond the paper is
one step (off by default), in this order:

1. errors e1, e2 (``moving.temporal_reduction``), with temporal frames dropped
   where the keyframe point is hidden in them (``moving.occlusion``,
   :mod:`datagen.stages.moving_occlusion`);
2. ``moving.min_texture``: e1, e2 valid only on textured pixels
   (:func:`~datagen.stages.moving_errors.texture_gate`);
3. ``moving.occlusion``: where no temporal frame sees x, e1 and e3 are not
   valid either (:func:`~datagen.stages.moving_occlusion.occlusion_validity`;
   it takes e2's validity after the texture gate);
4. ``moving.depth_test`` (``ratio`` or ``inverse_difference``);
5. the per-pixel vote;
6. ``moving.pooling: instance``: the vote on each instance's statistics
   replaces it on the instance's pixels
   (:func:`~datagen.stages.moving_votes.pool_instances`), with the
   ``moving.silhouette`` criterion as a fourth vote
   (:mod:`datagen.stages.silhouette`);
7. ``moving.far_frames``: instances whose motion to t-1 / t+1 is too small
   for all this are decided by per-instance depth sweeps over t-k .. t+k
   instead (:mod:`datagen.stages.moving_far`);
8. ``moving.residual_max_pixels``: smaller instances that far evidence does
   not decide are moving when their depth test holds and the static scene
   explains their pixels in t-k .. t+k worse than the best depth does
   (:mod:`datagen.stages.moving_residual`).

The stage is a pure function of images, poses, depths and a perceptual error
(:class:`~datagen.stages.perceptual.PerceptualBackend`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np
import torch

from datagen.config import MovingConfig
from datagen.stages.moving_depth_criterion import DepthCriterion, depth_criterion, depth_ratio
from datagen.stages.moving_errors import stereo_error, temporal_error, texture_gate
from datagen.stages.moving_far import FarViews, far_decisions, far_evidence
from datagen.stages.moving_occlusion import occlusion_masks, occlusion_validity
from datagen.stages.moving_residual import residual_decisions, small_instances, static_residuals
from datagen.stages.moving_votes import combine_votes, pool_instances
from datagen.stages.perceptual import PerceptualBackend
from datagen.stages.silhouette import silhouette_criterion
from datagen.stages.types import DepthMaps, Instances, MovingEvidence
from datagen.stages.views import KeyframeViews, unit_image


def moving_evidence(
    views: KeyframeViews,
    depth: DepthMaps,
    perceptual: PerceptualBackend,
    moving: MovingConfig,
    neighbour_depths: Optional[Mapping[int, DepthMaps]] = None,
    instances: Optional[Instances] = None,
    neighbour_instances: Optional[Mapping[int, Instances]] = None,
    far: Optional[FarViews] = None,
    inverse_depth_range: Optional[tuple[float, float]] = None,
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
        far: the frames beyond t-1 / t+1 for ``moving.far_frames`` (None: none).
        inverse_depth_range: (far, near) inverse depths (1/m) of the far
            evidence's sweeps (the cost volume's), needed with ``moving.far_frames``.

    Returns:
        :class:`MovingEvidence` with the three error maps, their validity,
        the moving-pixel map and the evidence map, all (H, W) numpy.
    """
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: the moving stage needs at least one temporal frame")
    if (moving.pooling == "instance" or moving.far_frames) and instances is None:
        raise ValueError("moving.pooling is 'instance' (or moving.far_frames is on) but no instances were given")
    c = _pixel_criteria(views, depth, perceptual, moving, neighbour_depths)
    criteria = (c.e1 > perceptual.stereo_threshold, c.e2 > perceptual.temporal_threshold, c.test.holds)
    is_moving, evidence = combine_votes(
        criteria, (c.ok1, c.ok2, c.ok3), min_votes=moving.min_votes, min_valid=moving.min_valid_criteria
    )
    if moving.pooling == "instance":
        extra = []
        if moving.silhouette:
            hidden = None if c.occluded is None else c.occluded.cpu().numpy()
            extra.append(silhouette_criterion(views, depth, instances, neighbour_instances, hidden, moving))
        thresholds = (perceptual.stereo_threshold, perceptual.temporal_threshold, c.test.threshold)
        is_moving, evidence = pool_instances(
            is_moving, evidence, (c.e1, c.e2, c.test.value), (c.ok1, c.ok2, c.ok3), instances, thresholds, moving, extra
        )
    if moving.far_frames:
        decided = _far_decided(views, far, instances, moving, inverse_depth_range)
        is_moving, evidence = far_decisions(is_moving, evidence, instances, decided)
        if moving.residual_max_pixels:
            small = small_instances(instances, decided, moving.residual_max_pixels)
            residuals = _residuals(views, far, instances, decided, small, moving, inverse_depth_range)
            is_moving, evidence = residual_decisions(
                is_moving,
                evidence,
                instances,
                small,
                residuals,
                c.test.value,
                c.ok3,
                depth_threshold=c.test.threshold,
                residual_threshold=moving.residual_threshold,
                min_pixels=moving.pool_min_pixels,
            )
    return MovingEvidence(
        stereo_error=c.e1.astype(np.float32),
        stereo_valid=c.ok1,
        temporal_error=c.e2.astype(np.float32),
        temporal_valid=c.ok2,
        depth_ratio=c.ratio,
        ratio_valid=c.ok3,
        moving=is_moving,
        evidence=evidence,
    )


@dataclass
class _Criteria:
    """The three per-pixel criteria of a keyframe before voting: errors, their validity, the depth test."""

    e1: np.ndarray
    ok1: np.ndarray
    e2: np.ndarray
    ok2: np.ndarray
    ratio: np.ndarray
    ok3: np.ndarray
    test: DepthCriterion
    occluded: Optional[torch.Tensor]


def _pixel_criteria(
    views: KeyframeViews,
    depth: DepthMaps,
    perceptual: PerceptualBackend,
    moving: MovingConfig,
    neighbour_depths: Optional[Mapping[int, DepthMaps]],
) -> _Criteria:
    """Stereo and temporal perceptual errors, the depth ratio and test, with the occlusion and texture gates."""
    occlude = moving.occlusion == "static_depth"
    with torch.no_grad():
        occluded = (
            occlusion_masks(views, depth, neighbour_depths, moving.occlusion_tolerance, perceptual.device)
            if occlude
            else None
        )
        keyframe = unit_image(views.keyframe, perceptual.device)  # one tensor: the backend's keyframe terms are kept
        e1, ok1 = stereo_error(views, depth, perceptual, keyframe)
        e2, ok2 = temporal_error(views, depth, perceptual, moving.temporal_reduction, occluded, keyframe)
    e1, ok1, e2, ok2 = (t.cpu().numpy() for t in (e1, ok1, e2, ok2))
    ok1, ok2 = texture_gate(views.keyframe, moving.min_texture, ok1, ok2)
    ratio, ok3 = depth_ratio(depth)
    if occlude:
        ok1, ok3 = occlusion_validity(ok1, ok2, ok3)
    test = depth_criterion(depth, ratio, ok3, moving)
    return _Criteria(e1, ok1, e2, ok2, ratio, ok3, test, occluded)


def _far_decided(
    views: KeyframeViews,
    far: Optional[FarViews],
    instances: Optional[Instances],
    moving: MovingConfig,
    inverse_depth_range: Optional[tuple[float, float]],
):
    """The far-frame evidence's per-instance decisions (``moving.far_frames``)."""
    if inverse_depth_range is None:
        raise ValueError("moving.far_frames needs the inverse-depth range of the sweeps")
    return far_evidence(
        views,
        far if far is not None else FarViews(),
        instances,
        inverse_depth_range=inverse_depth_range,
        steps=moving.far_steps,
        min_flow=moving.far_min_flow,
        min_margin=moving.far_min_margin,
        min_pixels=moving.far_min_pixels,
        max_pixels=moving.far_max_pixels,
        min_width=moving.far_min_width,
        threshold=moving.far_ratio_threshold,
    )


def _residuals(views, far, instances, decided, small, moving: MovingConfig, inverse_depth_range):
    """The static residuals of the ``small`` instances (``moving.residual_max_pixels``), with far evidence's sweeps."""
    return static_residuals(
        views,
        far if far is not None else FarViews(),
        instances,
        decided.stereo,
        small,
        inverse_depth_range=inverse_depth_range,
        steps=moving.far_steps,
        min_pixels=moving.far_min_pixels,
        max_pixels=moving.far_max_pixels,
        min_width=moving.far_min_width,
    )
