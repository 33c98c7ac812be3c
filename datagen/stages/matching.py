"""Match stage: temporal matching of instances and the accept/reject decision (paper).

Each instance of frame t is matched with the instances of t-1 and of t+1 of
the same class whose IoU with it is at least ``match.iou_threshold`` (the best
one per neighbouring frame). Its moving ratio is its moving pixels over its
pixels with valid evidence; an instance with fewer than
``moving.min_evidence_pixels`` evidence pixels has no ratio of its own and is
left to its matches. It is accepted as moving when the mean ratio of itself
and its matches (those that have a ratio) exceeds
``match.moving_ratio_threshold``; when none of them has a ratio it is
*undecided*: recorded as such, not in the mask, never silently static. At a
sequence end only the existing neighbour is used.

Two steps, so a runner scores each frame once and reuses it as t-1, t, t+1:
:func:`score_instances` (per frame) and :func:`match_frame` (per keyframe).
:func:`match_instances` does both from per-pixel maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from datagen.stages.types import InstanceRecord, Instances, MatchResult

MOVING = "moving"
STATIC = "static"
UNDECIDED = "undecided"
# float32 sums of 0/1 products are exact up to 2**24; larger masks use float64.
FLOAT32_EXACT_COUNT = 2**24


@dataclass(frozen=True)
class ScoredInstances:
    """The instances of one frame with their moving evidence.

    Attributes:
        instances: the frame's instances (N of them).
        evidence_pixels: (N,) int64 instance pixels with valid evidence.
        moving_pixels: (N,) int64 instance pixels with valid evidence that move.
        ratios: (N,) float64 moving / evidence pixels; NaN where an instance has
            fewer than the minimum evidence pixels (no ratio of its own).
    """

    instances: Instances
    evidence_pixels: np.ndarray
    moving_pixels: np.ndarray
    ratios: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.instances)
        for name in ("evidence_pixels", "moving_pixels", "ratios"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected ({n},)")

    def ratio(self, index: int) -> Optional[float]:
        """The ratio of instance ``index``, None when it has too little evidence."""
        r = float(self.ratios[index])
        return None if np.isnan(r) else r


def score_instances(
    instances: Instances, moving: np.ndarray, evidence: np.ndarray, *, min_evidence_pixels: int
) -> ScoredInstances:
    """Count each instance's evidence and moving pixels.

    Args:
        instances: N instances, masks (N, H, W) bool.
        moving: (H, W) bool moving-pixel map (``MovingEvidence.moving``).
        evidence: (H, W) bool, pixels with valid evidence (``MovingEvidence.evidence``);
            moving pixels without evidence do not count.
        min_evidence_pixels: below this many evidence pixels an instance has no ratio.

    Returns:
        :class:`ScoredInstances`.
    """
    hw = instances.masks.shape[1:]
    for name, m in (("moving", moving), ("evidence", evidence)):
        if m.shape != hw or m.dtype != bool:
            raise ValueError(f"{name} must be a {hw} bool map like the instance masks, got {m.shape} {m.dtype}")
    if min_evidence_pixels < 1:
        raise ValueError(f"min_evidence_pixels must be >= 1, got {min_evidence_pixels}")
    flat = _flat(instances.masks)
    dtype = flat.dtype
    evidence_px = np.rint(flat @ evidence.reshape(-1).astype(dtype)).astype(np.int64)
    moving_px = np.rint(flat @ (moving & evidence).reshape(-1).astype(dtype)).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = moving_px / evidence_px.astype(np.float64)
    ratios[evidence_px < min_evidence_pixels] = np.nan
    return ScoredInstances(instances, evidence_px, moving_px, ratios)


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
    fa, fb = _flat(a), _flat(b)
    if fa.dtype != fb.dtype:
        fa, fb = fa.astype(np.float64), fb.astype(np.float64)
    inter = fa @ fb.T
    area_a, area_b = fa.sum(1), fb.sum(1)
    union = area_a[:, None] + area_b[None, :] - inter
    out = np.zeros(inter.shape, np.float64)
    np.divide(inter, union, out=out, where=union > 0, dtype=np.float64)
    return out


def best_matches(current: Instances, other: Instances, *, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The best same-class match in ``other`` of each instance of ``current``.

    A match needs IoU >= ``iou_threshold`` and IoU > 0 (disjoint masks never
    match, even with a threshold of 0). Ties go to the lower index.

    Returns:
        index: (N,) int64 index into ``other``, -1 where unmatched.
        iou: (N,) float64 IoU of that match (0 where unmatched).
    """
    n = len(current)
    if n == 0 or len(other) == 0:
        return np.full(n, -1, np.int64), np.zeros(n, np.float64)
    iou = iou_matrix(current.masks, other.masks)
    same = np.asarray(current.classes)[:, None] == np.asarray(other.classes)[None, :]
    iou = np.where(same, iou, -1.0)
    index = iou.argmax(axis=1)
    best = iou[np.arange(n), index]
    ok = (best >= iou_threshold) & (best > 0)
    return np.where(ok, index, -1).astype(np.int64), np.where(ok, best, 0.0)


def match_frame(
    current: ScoredInstances,
    previous: Optional[ScoredInstances] = None,
    following: Optional[ScoredInstances] = None,
    *,
    iou_threshold: float,
    moving_ratio_threshold: float,
) -> MatchResult:
    """Decide every instance of frame t and build its auxiliary mask.

    Args:
        current: the scored instances of frame t.
        previous: those of t-1, None at the start of a sequence (or when absent).
        following: those of t+1, None at the end of a sequence (or when absent).
        iou_threshold: ``match.iou_threshold``.
        moving_ratio_threshold: ``match.moving_ratio_threshold``; accepted when
            the mean ratio is strictly above it.

    Returns:
        :class:`MatchResult`: (H, W) bool union of the accepted instances and one
        :class:`InstanceRecord` per instance of t, in instance order.
    """
    inst = current.instances
    matches = []
    for other in (previous, following):
        if other is None:
            matches.append(None)
        else:
            matches.append((other, *best_matches(inst, other.instances, iou_threshold=iou_threshold)))

    records = []
    accepted = np.zeros(len(inst), bool)
    for i in range(len(inst)):
        own = current.ratio(i)
        ratios = [own] if own is not None else []
        found: list[Optional[tuple[int, float]]] = []
        found_ratios: list[Optional[float]] = []
        for m in matches:
            if m is None or m[1][i] < 0:
                found.append(None)
                found_ratios.append(None)
                continue
            other, index, iou = m
            j = int(index[i])
            r = other.ratio(j)
            found.append((int(other.instances.ids[j]), float(iou[i])))
            found_ratios.append(r)
            if r is not None:
                ratios.append(r)
        mean = float(np.mean(ratios)) if ratios else None
        if mean is None:
            decision = UNDECIDED
        elif mean > moving_ratio_threshold:
            decision = MOVING
            accepted[i] = True
        else:
            decision = STATIC
        records.append(
            InstanceRecord(
                id=int(inst.ids[i]),
                cls=inst.classes[i],
                score=float(inst.scores[i]),
                pixels=int(inst.masks[i].sum()),
                evidence_pixels=int(current.evidence_pixels[i]),
                moving_ratio=own,
                match_prev=found[0],
                match_next=found[1],
                mean_ratio=mean,
                decision=decision,
                moving_pixels=int(current.moving_pixels[i]),
                match_prev_ratio=found_ratios[0],
                match_next_ratio=found_ratios[1],
            )
        )
    mask = inst.masks[accepted].any(axis=0) if accepted.any() else np.zeros(inst.masks.shape[1:], bool)
    return MatchResult(mask=mask, records=tuple(records))


def match_instances(
    instances: Instances,
    moving: np.ndarray,
    evidence: np.ndarray,
    previous: Optional[tuple[Instances, np.ndarray, np.ndarray]] = None,
    following: Optional[tuple[Instances, np.ndarray, np.ndarray]] = None,
    *,
    iou_threshold: float,
    moving_ratio_threshold: float,
    min_evidence_pixels: int,
) -> MatchResult:
    """:func:`score_instances` then :func:`match_frame`, from per-pixel maps.

    Args:
        instances: frame t's instances, masks (N, H, W).
        moving: (H, W) bool moving map of frame t.
        evidence: (H, W) bool evidence map of frame t.
        previous: ``(instances, moving, evidence)`` of t-1, or None.
        following: ``(instances, moving, evidence)`` of t+1, or None.
        iou_threshold: ``match.iou_threshold``.
        moving_ratio_threshold: ``match.moving_ratio_threshold``.
        min_evidence_pixels: ``moving.min_evidence_pixels``.
    """

    def score(frame):
        if frame is None:
            return None
        return score_instances(*frame, min_evidence_pixels=min_evidence_pixels)

    return match_frame(
        score((instances, moving, evidence)),
        score(previous),
        score(following),
        iou_threshold=iou_threshold,
        moving_ratio_threshold=moving_ratio_threshold,
    )


def _flat(masks: np.ndarray) -> np.ndarray:
    """(N, H, W) bool -> (N, H*W) float, exact for pixel counts."""
    if masks.ndim != 3 or masks.dtype != bool:
        raise ValueError(f"masks must be (N, H, W) bool, got {masks.shape} {masks.dtype}")
    pixels = masks.shape[1] * masks.shape[2]
    dtype = np.float32 if pixels < FLOAT32_EXACT_COUNT else np.float64
    return masks.reshape(masks.shape[0], pixels).astype(dtype)
