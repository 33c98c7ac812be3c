"""From plane-sweep scores to a depth map: combine the frames, aggregate, take the best step.

The classical depth backend's volume logic on numpy/OpenCV, one depth slice
at a time (a slice of 256 x 512 float32 stays in the CPU cache):

1. :func:`aggregated_volume`: the frames' scores q = 1 - 2 pe combined into
   one volume C, ``weighted`` by the paper's eq. 4 weights (the network's
   multi-frame volume), or ``min``: per step the best frame that sees the
   pixel; then aggregated over a window before the best step: a ``box``
   average over valid pixels, or the edge-aware ``guided`` filter on the grey
   keyframe.
2. :func:`best_step`: the best step per pixel with a parabola through it and
   its neighbours (the steps are uniform in inverse depth), invalid where the
   volume is flat (the best beats the mean over the steps by no more than a
   margin).

A volume here is a :class:`Volume`: the aggregated scores, possibly times a
positive per-pixel factor (the box aggregation leaves its sums undivided: the
argmax and the parabola's vertex do not change, and the margin test is scaled
instead), so no pass over the volume divides.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datagen.stages.plane_sweep import SweepScores


@dataclass(frozen=True)
class Volume:
    """Aggregated scores of D depth steps, higher is better, step 0 the farthest.

    Attributes:
        scores: (D, H, W) float32, the scores times ``scale``.
        scale: (H, W) float32 positive factor of each pixel's scores, or None (1).
        valid: (H, W) bool, pixels that have a score.
    """

    scores: np.ndarray
    scale: np.ndarray | None
    valid: np.ndarray


def aggregated_volume(
    sweep: SweepScores,
    combine: str,
    alpha: float,
    aggregation: str = "box",
    window: int = 1,
    guide: np.ndarray | None = None,
    eps: float = 1e-3,
) -> Volume:
    """The frames' sweeps combined into one volume and aggregated, one depth slice at a time.

    Args:
        sweep: F frames' scores q = 1 - 2 pe (F, D, H, W) and validity (F, H, W).
        combine: ``weighted``: ``C = sum_f q_f w_f / sum_f w_f`` with the eq. 4
            weights ``w_f = (1 - (sum_d exp(-alpha (pe - min_d pe)^2) - 1) / (D - 1)) * valid_f``
            (= ``1 - 2 sum pe w / sum w``, the paper's C), valid where the
            weights sum above 0; ``min``: per step the best score of the
            frames that see the pixel (the smallest error), valid where one
            does. C is 0 where invalid.
        alpha: sharpness of the weights.
        aggregation: ``box``: each slice averaged over the valid pixels of a
            ``window`` x ``window`` box (block matching; the sums are left
            undivided, the volume's ``scale`` is the count of valid pixels per
            box); ``guided``: the guided filter of each slice on ``guide``
            (:func:`guided_filter`).
        window: odd window in pixels (1 = no aggregation).
        guide: (H, W) float32 grey keyframe in [0, 1] (``guided`` only).
        eps: guided filter regularisation (squared grey levels in [0, 1]).

    Returns:
        :class:`Volume` (D, H, W).
    """
    scores, frame_valid = sweep.scores, sweep.valid
    n_frames, n_depths = scores.shape[:2]
    if combine == "weighted":
        weights = np.stack([frame_weights(scores[f], alpha) for f in range(n_frames)]) * frame_valid
        total = weights.sum(axis=0)
        valid = total > 0
        share = np.divide(weights, total, out=np.zeros_like(weights), where=valid)
    elif combine == "min":
        valid = frame_valid.any(axis=0)
        hidden = np.where(frame_valid, 0, -np.inf).astype(np.float32)  # -inf where a frame does not see
    else:
        raise ValueError(f"unknown temporal cost combination {combine!r}")
    if aggregation not in ("box", "guided"):
        raise ValueError(f"unknown depth.classical.aggregation {aggregation!r}")
    out = np.empty(scores.shape[1:], np.float32)
    cost = np.empty(scores.shape[2:], np.float32)
    box = aggregation == "box" and window > 1
    filtered = _GuidedFilter(guide, window, eps) if aggregation == "guided" else None
    for d in range(n_depths):
        target = cost if box or filtered else out[d]
        if combine == "weighted":
            cv2.multiply(scores[0, d], share[0], dst=target)
            for f in range(1, n_frames):
                cv2.accumulateProduct(scores[f, d], share[f], target)
        else:
            np.max(scores[:, d] + hidden, axis=0, out=target)
            target[~valid] = 0
        if box:
            _box_sum(target, window, out[d])
        elif filtered:
            filtered(target, out[d])
    scale = _box_sum(valid.astype(np.float32), window) if box else None
    return Volume(out, scale, valid)


def frame_weights(scores: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. 4 weight of one frame before its validity: ``1 - (sum_d exp(-alpha (pe - min pe)^2) - 1) / (D - 1)``.

    Args:
        scores: (D, H, W) float32 q = 1 - 2 pe.
        alpha: sharpness.

    Returns:
        (H, W) float32 in [0, 1]: 0 where every step matches alike.
    """
    n_depths = scores.shape[0]
    best = scores.max(axis=0)
    agreement = np.zeros_like(best)
    term = np.empty_like(best)
    # (pe - min pe)^2 = (q_max - q)^2 / 4
    for d in range(n_depths):
        cv2.subtract(scores[d], best, dst=term)
        cv2.multiply(term, term, dst=term, scale=-alpha / 4)
        cv2.exp(term, dst=term)
        cv2.add(agreement, term, dst=agreement)
    return 1 - (agreement - 1) / (n_depths - 1)


def _box_sum(x: np.ndarray, window: int, out: np.ndarray | None = None) -> np.ndarray:
    """Sum over every ``window`` x ``window`` box of (H, W) float32, zero outside (separable, OpenCV)."""
    ones = np.ones(window, np.float32)
    return cv2.sepFilter2D(x, -1, ones, ones, dst=out, borderType=cv2.BORDER_CONSTANT)


class _GuidedFilter:
    """Edge-aware aggregation: the guided filter of a score slice (fast cost-volume filtering).

    Each depth slice is replaced by a locally linear function of the guide
    image (He et al., guided filter; Hosni et al. used it on cost volumes), so
    scores are averaged within surfaces of similar colour and not across an
    object's silhouette, unlike a box filter. Box means at the border average
    over the pixels inside the image. ``eps`` (squared grey levels in [0, 1]):
    larger behaves more like a box filter.
    """

    def __init__(self, guide: np.ndarray, window: int, eps: float) -> None:
        if guide is None:
            raise ValueError("the guided aggregation needs a guide image")
        self.guide, self.window = guide.astype(np.float32), window
        self.count = _box_sum(np.ones_like(self.guide), window)
        self.mean_i = self._mean(self.guide)
        self.var_eps = self._mean(self.guide * self.guide) - self.mean_i * self.mean_i + np.float32(eps)

    def _mean(self, x: np.ndarray) -> np.ndarray:
        return _box_sum(x, self.window) / self.count

    def __call__(self, p: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Filter (H, W) ``p`` into ``out``."""
        mean_p = self._mean(p)
        a = (self._mean(p * self.guide) - self.mean_i * mean_p) / self.var_eps
        b = mean_p - a * self.mean_i
        np.add(self._mean(a) * self.guide, self._mean(b), out=out)
        return out


def best_step(
    volume: Volume, inv_depth_min_max: tuple[float, float], *, subpixel: bool, min_margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Depth of the best step of a volume, with sub-step refinement.

    Args:
        volume: D >= 2 steps uniform in inverse depth, step 0 the farthest.
        inv_depth_min_max: (nearest, farthest) inverse depth of the steps (1/m).
        subpixel: fit a parabola through the best step and its neighbours and
            take its vertex (at most half a step away); the end steps and
            steps that are no strict maximum of the parabola are not refined.
        min_margin: the best score must exceed the mean score over the steps
            by more than this (in score units, before ``volume.scale``); a flat
            volume (textureless surface) is invalid.

    Returns:
        depth: (H, W) float32 metres (meaningless where invalid).
        valid: (H, W) bool.
    """
    scores = volume.scores
    steps = scores.shape[0]
    # First maximum, as torch.argmax: a later step must beat the best strictly.
    best = scores[0].copy()
    index = np.zeros(best.shape, np.uint8 if steps < 256 else np.int32)
    total = best.astype(np.float32)
    better = np.empty(best.shape, bool)
    for d in range(1, steps):
        np.greater(scores[d], best, out=better)
        np.copyto(index, d, where=better)
        cv2.max(best, scores[d], dst=best)
        cv2.add(total, scores[d], dst=total)
    idx = index.astype(np.intp)[None]
    offset = np.zeros(best.shape, np.float32)
    if subpixel and steps >= 3:
        prev = np.take_along_axis(scores, np.maximum(idx - 1, 0), axis=0)[0]
        nxt = np.take_along_axis(scores, np.minimum(idx + 1, steps - 1), axis=0)[0]
        curvature = prev - 2 * best + nxt
        interior = (idx[0] > 0) & (idx[0] < steps - 1) & (curvature < 0)
        # Vertex of the parabola through (-1, prev), (0, best), (1, nxt).
        vertex = 0.5 * (prev - nxt) / np.where(interior, curvature, 1)
        offset = np.where(interior, np.clip(vertex, -0.5, 0.5), 0).astype(np.float32)
    near, far = inv_depth_min_max
    inv = far + (idx[0] + offset) * np.float32((near - far) / (steps - 1))
    margin = best - total / steps
    threshold = min_margin if volume.scale is None else min_margin * volume.scale
    ok = volume.valid & (margin > threshold)
    return (1 / inv).astype(np.float32), ok
