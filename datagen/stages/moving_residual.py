"""The static residual (``moving.residual_max_pixels``): small instances decided by how well a static scene fits them.

Below a few hundred pixels the pooled 2-of-3 vote of
:mod:`datagen.stages.moving_votes` is noise-driven: the cost volume's 9 x 9
aggregation and SGBM mix a small object with the background behind it, so the
stereo error e1 (at D_t) fires on most small parked cars and pedestrians
(median 0.18 against t1 = 0.1 on the issue-26 tuning seeds, 100-1,000 px) and
the vote rests on the depth test alone. This step gives those instances a
second, independent test on the instance as a whole, with the far evidence's
sweeps (:mod:`datagen.stages.moving_far`):

* the instance's *stereo* inverse depth q_s (the far evidence's stereo sweep,
  one depth for all its pixels);
* its temporal sweep over every frame t-k .. t+k the sequence has
  (``moving.far_frames: k``): the mean cost c(q) of each inverse-depth
  hypothesis, with the camera motion of the poses;
* the *static residual* ``r = c(q_s) / min_q c(q)``: how much worse the
  static hypothesis (the object where stereo puts it) explains the frames
  than the best depth does. A static object has its temporal minimum at q_s
  (r about 1); a mover along the line of sight has it elsewhere (r 1.3-5); a
  crossing one fits no depth well and q_s only somewhat worse (1.05-1.2 for a
  textured box in an exact scene, tests/datagen/stages/test_moving_residual.py;
  1.1-2.5 for most frames of the crossing pedestrians of the tuning seeds).

An instance smaller than ``moving.residual_max_pixels`` that far evidence does
not decide is *moving* when its depth test holds (the median of the depth
value over its valid pixels above the threshold, as the pooled vote takes it)
**and** ``r > moving.residual_threshold``; static when either fails; undecided
(no evidence) when r or the depth test is not available (no clear stereo
minimum, too few pixels). Two tests that fail for different reasons must both
hold, so a small parked object rarely passes both (per frame, 100-1,000 px:
4% of parked instance-frames against 17% for the pooled vote); the track
(``match.track_frames``) pools what is left.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from datagen.stages.moving_far import (
    FarEvidence,
    FarViews,
    high_pass,
    instance_pixels,
    relative,
    sampled_frames,
    sweep_costs,
)
from datagen.stages.types import Instances
from datagen.stages.views import KeyframeViews
from datagen.threads import fixed_threads

SWEEP_THREADS = 1  # as the far evidence's sweeps (many small tensor operations)


def static_residuals(
    views: KeyframeViews,
    far: FarViews,
    instances: Instances,
    stereo: np.ndarray,
    which: np.ndarray,
    *,
    inverse_depth_range: tuple[float, float],
    steps: int,
    min_pixels: int,
    max_pixels: int,
    min_width: float,
) -> np.ndarray:
    """The static residual ``c(q_s) / min_q c(q)`` of the instances ``which`` (module docstring).

    Args:
        views: keyframe, temporal frames t-1, t+1.
        far: the frames beyond them (t-2 .. t-k, t+2 .. t+k that exist).
        instances: the keyframe's N instances.
        stereo: (N,) stereo inverse depths q_s (1/m; NaN: none), :attr:`FarEvidence.stereo`.
        which: (N,) bool, the instances to compute it for.
        inverse_depth_range: (far, near) hypotheses range, 1/m (the cost volume's).
        steps: hypotheses of the temporal sweep (``moving.far_steps``), uniform in inverse depth.
        min_pixels: eroded pixels a sweep needs (:func:`~datagen.stages.moving_far.instance_pixels`).
        max_pixels: pixels a sweep uses at most.
        min_width: median row width (pixels, eroded mask) an instance needs.

    Returns:
        (N,) float64, NaN where not computed or not available (no stereo
        depth, too few pixels, no frame sees the pixels).
    """
    n = len(instances)
    out = np.full(n, np.nan)
    candidates = np.flatnonzero(np.asarray(which, bool) & np.isfinite(stereo) & (np.nan_to_num(stereo) > 0))
    if not len(candidates):
        return out
    pixels = instance_pixels(instances.masks[candidates], min_pixels, max_pixels, min_width)
    if not pixels:
        return out
    chosen = [int(candidates[j]) for j in pixels]
    xs = np.concatenate([pixels[j][0] for j in pixels])
    ys = np.concatenate([pixels[j][1] for j in pixels])
    owner = np.repeat(np.arange(len(pixels)), [len(pixels[j][0]) for j in pixels])
    with fixed_threads(SWEEP_THREADS):
        key = high_pass(views.keyframe)
        frames = sampled_frames([*views.frames, *far.frames])
        transforms = np.stack([relative(p, views.pose) for p in (*views.frame_poses, *far.poses)])
        lo, hi = sorted(inverse_depth_range)
        curve = sweep_costs(key, frames, transforms, xs, ys, np.linspace(lo, hi, steps), views.intrinsics, owner)
        at_stereo = sweep_costs(key, frames, transforms, xs, ys, stereo[chosen][:, None], views.intrinsics, owner)
    with np.errstate(invalid="ignore", divide="ignore"):
        best = np.where(
            np.isfinite(curve).any(axis=1), np.nanmin(np.where(np.isfinite(curve), curve, np.inf), axis=1), np.nan
        )
        ratio = at_stereo[:, 0] / best
    out[chosen] = np.where(np.isfinite(ratio) & (best > 0), ratio, np.nan)
    return out


def depth_test(
    value: np.ndarray, valid: np.ndarray, mask: np.ndarray, threshold: float, min_pixels: int
) -> Optional[bool]:
    """The pooled depth test of one instance: ``|median value| > threshold`` over its valid pixels.

    Returns:
        Whether it holds; None with fewer than ``min_pixels`` valid pixels.
    """
    pixels = value[mask & valid]
    if pixels.size < min_pixels:
        return None
    return bool(abs(float(np.median(pixels))) > threshold)


def residual_decisions(
    moving: np.ndarray,
    evidence: np.ndarray,
    instances: Instances,
    small: np.ndarray,
    residuals: np.ndarray,
    depth_value: np.ndarray,
    depth_valid: np.ndarray,
    *,
    depth_threshold: float,
    residual_threshold: float,
    min_pixels: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The small instances' pixels get the depth-and-residual decision (module docstring).

    Args:
        moving: (H, W) bool moving map after pooling and far evidence.
        evidence: (H, W) bool evidence map.
        instances: the keyframe's instances (later ones win where masks overlap).
        small: (N,) bool, the instances this step decides.
        residuals: (N,) :func:`static_residuals`.
        depth_value: (H, W) the depth test's value.
        depth_valid: (H, W) bool, its validity.
        depth_threshold: its threshold.
        residual_threshold: ``moving.residual_threshold``.
        min_pixels: valid pixels the depth test needs (``moving.pool_min_pixels``).

    Returns:
        moving, evidence: (H, W) bool.
    """
    moving, evidence = moving.copy(), evidence.copy()
    for i in np.flatnonzero(small):
        mask = instances.masks[i]
        holds = depth_test(depth_value, depth_valid, mask, depth_threshold, min_pixels)
        decided = holds is not None and bool(np.isfinite(residuals[i]))
        moving[mask] = decided and holds and residuals[i] > residual_threshold
        evidence[mask] = decided
    return moving, evidence


def small_instances(instances: Instances, far: FarEvidence, max_pixels: int) -> np.ndarray:
    """(N,) bool: instances below ``max_pixels`` pixels that far evidence does not decide (it selected none of them)."""
    sizes = instances.masks.reshape(len(instances), -1).sum(axis=1)
    return (sizes < max_pixels) & ~far.selected
