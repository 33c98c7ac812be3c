"""The vote of the moving stage: per pixel (the paper) or per instance (``moving.pooling: instance``).

x is *moving* when at least ``moving.min_votes`` (2) criteria hold. A
criterion whose inputs are invalid at x never counts as a vote.
*Evidence* marks the pixels where a decision is possible: at least
``moving.min_valid_criteria`` criteria are valid (the paper: 2, so that 2
votes are reachable). With fewer valid criteria than ``min_votes`` the votes
needed are the valid criteria (all of them), so ``min_valid_criteria: 1``
lets a pixel with one valid criterion decide on it.

With instance pooling the same rule is applied to each instance's
statistics (mean errors, median depth value over its valid pixels,
:func:`instance_votes`) instead of pixel by pixel, and every pixel of an
instance gets the instance's decision (:func:`pool_instances`); pixels
outside instances keep the per-pixel rule (they never enter a mask, only the
previews).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from datagen.config import MovingConfig
from datagen.stages.types import Instances

# A further criterion given per instance: (values (N,) float, NaN where not valid; threshold).
InstanceCriterion = tuple[np.ndarray, float]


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
    instance_criteria: Sequence[InstanceCriterion] = (),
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


def pool_instances(
    moving: np.ndarray,
    evidence: np.ndarray,
    values: tuple[np.ndarray, np.ndarray, np.ndarray],
    valid: tuple[np.ndarray, np.ndarray, np.ndarray],
    instances: Instances,
    thresholds: tuple[float, float, float],
    config: MovingConfig,
    instance_criteria: Sequence[InstanceCriterion] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """``moving.pooling: instance``: the per-pixel decision replaced by each instance's decision on its pixels.

    Args:
        moving: (H, W) bool, the per-pixel moving map (kept outside instances).
        evidence: (H, W) bool, the per-pixel evidence (kept outside instances).
        values: (H, W) e1, e2 and the depth value (see :func:`instance_votes`).
        valid: (H, W) bool validity of the three criteria.
        instances: the keyframe's instances.
        thresholds: t1, t2 and the depth value's threshold.
        config: the ``moving`` section (``pool_min_pixels``, ``pool_min_instance_pixels``,
            ``min_votes``, ``min_valid_criteria``).
        instance_criteria: further per-instance criteria (e.g. the silhouette).

    Returns:
        moving, evidence: (H, W) bool.
    """
    pooled, pooled_evidence, covered = instance_votes(
        values[:2],
        values[2],
        valid,
        instances.masks,
        thresholds=thresholds,
        min_pixels=config.pool_min_pixels,
        min_votes=config.min_votes,
        min_valid=config.min_valid_criteria,
        instance_criteria=instance_criteria,
    )
    if config.pool_min_instance_pixels > 1:
        small = instances.masks.sum(axis=(1, 2)) < config.pool_min_instance_pixels
        if small.any():
            # Too small for the vote: no decision (far evidence, the matches or nothing decides them).
            for mask in instances.masks[small]:
                pooled[mask] = False
                pooled_evidence[mask] = False
    return np.where(covered, pooled, moving), np.where(covered, pooled_evidence, evidence)
