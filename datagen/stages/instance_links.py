"""Links between the instances of two frames: IoU on bounding boxes, the best same-class match, tracks.

The match stage (:mod:`datagen.stages.matching`) decides on these links;
they know nothing of moving evidence.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from datagen.stages.types import Instances


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every pair of masks.

    Args:
        a: (N, H, W) bool masks.
        b: (M, H, W) bool masks.

    Returns:
        (N, M) float64 IoU; 0 where both masks are empty.
    """
    if a.shape[1:] != b.shape[1:]:
        raise ValueError(f"masks of different sizes: {a.shape[1:]} and {b.shape[1:]}")

    def wrap(masks):
        n = len(checked_masks(masks))
        return Instances(masks, ("",) * n, np.zeros(n, np.float32), np.zeros(n, np.int64))

    return instance_iou(wrap(a), wrap(b))


def instance_iou(a: Instances, b: Instances) -> np.ndarray:
    """:func:`iou_matrix` of two frames' instances, on the masks' bounding boxes.

    Returns:
        (N, M) float64 IoU; 0 where both masks are empty.
    """
    if a.masks.shape[1:] != b.masks.shape[1:]:
        raise ValueError(f"masks of different sizes: {a.masks.shape[1:]} and {b.masks.shape[1:]}")
    box_a, box_b = a.boxes, b.boxes
    inter = np.zeros((len(a), len(b)), np.int64)
    # Only pairs whose boxes overlap can intersect; count them on the boxes' overlap.
    y0 = np.maximum(box_a[:, None, 0], box_b[None, :, 0])
    y1 = np.minimum(box_a[:, None, 1], box_b[None, :, 1])
    x0 = np.maximum(box_a[:, None, 2], box_b[None, :, 2])
    x1 = np.minimum(box_a[:, None, 3], box_b[None, :, 3])
    for i, j in zip(*np.nonzero((y1 > y0) & (x1 > x0))):
        ys, xs = slice(y0[i, j], y1[i, j]), slice(x0[i, j], x1[i, j])
        inter[i, j] = np.count_nonzero(a.masks[i, ys, xs] & b.masks[j, ys, xs])
    area_a = np.array([np.count_nonzero(a.crop(i)[1]) for i in range(len(a))], np.int64)
    area_b = np.array([np.count_nonzero(b.crop(j)[1]) for j in range(len(b))], np.int64)
    union = area_a[:, None] + area_b[None, :] - inter
    out = np.zeros(inter.shape, np.float64)
    np.divide(inter, union, out=out, where=union > 0, dtype=np.float64)
    return out


def best_matches(
    current: Instances, other: Instances, *, iou_threshold: float, mutual: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The best same-class match in ``other`` of each instance of ``current``.

    A match needs IoU >= ``iou_threshold`` and IoU > 0 (disjoint masks never
    match, even with a threshold of 0). Ties go to the lower index. With
    ``mutual`` (``match.mutual``) the instance must also be its match's best
    same-class instance in ``current``: where a mover passes a parked object
    of its class, its mask may overlap the other's next mask more than its own,
    and the link would jump between the two.

    Returns:
        index: (N,) int64 index into ``other``, -1 where unmatched.
        iou: (N,) float64 IoU of that match (0 where unmatched).
    """
    if len(current) == 0 or len(other) == 0:
        return best_from_iou(np.zeros((len(current), len(other))), (), (), iou_threshold=iou_threshold)
    iou = instance_iou(current, other)
    return best_from_iou(iou, current.classes, other.classes, iou_threshold=iou_threshold, mutual=mutual)


def best_from_iou(
    iou: np.ndarray,
    classes: Sequence[str],
    other_classes: Sequence[str],
    *,
    iou_threshold: float,
    mutual: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`best_matches` from the (N, M) IoU of two frames' instances and their classes (N and M names).

    Returns:
        index: (N,) int64 index into the other frame, -1 where unmatched.
        iou: (N,) float64 IoU of that match (0 where unmatched).
    """
    n, m = iou.shape
    if n == 0 or m == 0:
        return np.full(n, -1, np.int64), np.zeros(n, np.float64)
    same = np.asarray(classes)[:, None] == np.asarray(other_classes)[None, :]
    iou = np.where(same, iou, -1.0)
    index = iou.argmax(axis=1)
    best = iou[np.arange(n), index]
    ok = (best >= iou_threshold) & (best > 0)
    if mutual:
        ok &= iou.argmax(axis=0)[index] == np.arange(n)
    return np.where(ok, index, -1).astype(np.int64), np.where(ok, best, 0.0)


def linked_matches(
    current: Instances, chain: Sequence[Optional[Instances]], *, iou_threshold: float, mutual: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Follow every instance of t along ``chain`` (frames t+-1, t+-2, ... in that order).

    The link into ``chain[s]`` is the :func:`best_matches` match, in
    ``chain[s]``, of the instance reached in ``chain[s-1]`` (of t itself for
    ``s = 0``). A track ends at the first frame without a match (or a None
    frame: absent, or its stage failed). ``mutual``: as in :func:`best_matches`.

    Returns:
        index: (S, N) int64, the instance reached in each frame, -1 once the track has ended.
        iou: (S, N) float64, the IoU of each link (0 once ended).
    """
    frames = [current, *chain]

    def step(s: int) -> Optional[tuple[np.ndarray, np.ndarray]]:
        if chain[s] is None:
            return None
        return best_matches(frames[s], chain[s], iou_threshold=iou_threshold, mutual=mutual)

    return follow_links(len(current), len(chain), step)


def follow_links(
    n: int, length: int, step: Callable[[int], Optional[tuple[np.ndarray, np.ndarray]]]
) -> tuple[np.ndarray, np.ndarray]:
    """The tracks of :func:`linked_matches` from the best matches of each link.

    Args:
        n: instances of t.
        length: frames of the chain (S).
        step: ``step(s)``: the :func:`best_matches` (index, iou) of the
            instances of the chain's frame ``s - 1`` (of t for ``s = 0``) into
            frame ``s``; None where frame ``s`` is absent (the tracks end).

    Returns:
        index: (S, N) int64, the instance reached in each frame, -1 once the track has ended.
        iou: (S, N) float64, the IoU of each link (0 once ended).
    """
    index = np.full((length, n), -1, np.int64)
    iou = np.zeros((length, n), np.float64)
    reached = np.arange(n)
    for s in range(length):
        links = step(s)
        if links is None:
            break
        best, best_iou = links
        alive = reached >= 0
        safe = np.where(alive, reached, 0)
        index[s] = np.where(alive, best[safe] if len(best) else -1, -1)
        iou[s] = np.where(index[s] >= 0, best_iou[safe] if len(best) else 0.0, 0.0)
        reached = index[s]
    return index, iou


def checked_masks(masks: np.ndarray) -> np.ndarray:
    """``masks`` if (N, H, W) bool, else a ValueError."""
    if masks.ndim != 3 or masks.dtype != bool:
        raise ValueError(f"masks must be (N, H, W) bool, got {masks.shape} {masks.dtype}")
    return masks
