"""Criterion 3 of the moving stage, the depth test (``moving.depth_test``).

* ``ratio`` (paper): ``max(D_t/D_t^S, D_t^S/D_t) > moving.depth_ratio_threshold``.
* ``inverse_difference``: ``|1/D_t - 1/D_t^S| > moving.inverse_depth_threshold``
  (1/m). The cost volume's steps and noise are uniform in inverse depth, so
  a ratio test fires on far static objects (one step at 75 m is a ratio of
  5) and misses near movers; an inverse-depth test does neither.

Valid where both depths are valid and positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.config import MovingConfig
from datagen.stages.types import DepthMaps


@dataclass(frozen=True)
class DepthCriterion:
    """The depth test of one keyframe.

    Attributes:
        holds: (H, W) bool, the per-pixel test (meaningful where valid).
        value: (H, W) float, the signed quantity that instance pooling takes
            the median of: ``log(D_t / D_t^S)`` (ratio test) or
            ``|1/D_t - 1/D_t^S|`` in 1/m.
        threshold: the threshold of ``|median value|``: ``log t3`` or the
            inverse-depth threshold.
    """

    holds: np.ndarray
    value: np.ndarray
    threshold: float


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


def depth_criterion(depth: DepthMaps, ratio: np.ndarray, valid: np.ndarray, moving: MovingConfig) -> DepthCriterion:
    """The depth test chosen by ``moving.depth_test``.

    Args:
        depth: D_t and D_t^S.
        ratio: (H, W) :func:`depth_ratio` of ``depth``.
        valid: (H, W) bool validity of the criterion (after any occlusion test).
        moving: the ``moving`` section.
    """
    if moving.depth_test == "ratio":
        with np.errstate(divide="ignore", invalid="ignore"):
            value = np.log(np.where(valid, depth.temporal, 1.0) / np.where(valid, depth.static, 1.0))
        return DepthCriterion(ratio > moving.depth_ratio_threshold, value, float(np.log(moving.depth_ratio_threshold)))
    if moving.depth_test == "inverse_difference":
        difference, _ = inverse_depth_difference(depth)
        return DepthCriterion(difference > moving.inverse_depth_threshold, difference, moving.inverse_depth_threshold)
    raise ValueError(f"unknown moving.depth_test {moving.depth_test!r}")
