"""Match stage: temporal matching of instances and the accept/reject decision (paper).

Each instance of frame t is matched with the instances of t-1 and of t+1 of
the same class whose IoU with it is at least ``match.iou_threshold`` (the best
one per neighbouring frame). Its moving ratio is its moving pixels over its
pixels with valid evidence (``moving.ratio_over: evidence``) or over all its
pixels (``mask``, the paper's "more than 40% moving pixels"); an instance
with fewer than ``moving.min_evidence_pixels`` evidence pixels has no ratio
of its own and is left to its matches. It is accepted as moving when the
mean ratio of itself and its matches (those that have a ratio) exceeds
``match.moving_ratio_threshold``; when none of them has a ratio it is
*undecided*: recorded as such, not in the mask, never silently static. At a
sequence end only the existing neighbour is used.

``match.track_frames: k`` (default 1: t-1, t+1 only) pools the decision over
the instance's track: the matches are followed frame by frame to t-k and t+k
(:func:`linked_matches`: the match of the match, same class, same IoU
threshold, until a frame has none), and the mean runs over every ratio on the
track. A small or far object whose evidence is short in some frames is then
decided by the frames that have it, and one noisy frame is outvoted.

Two steps, so a runner scores each frame once and reuses it as t-k..t+k:
:func:`score_instances` (per frame) and :func:`match_frame` (per keyframe).
:func:`match_instances` does both from per-pixel maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from datagen.config import MatchConfig, MovingConfig
from datagen.stages.instance_links import checked_masks, linked_matches
from datagen.stages.types import FrameDecision, InstanceRecord, Instances, MatchResult, MovingEvidence, TrackMatch

MOVING = "moving"
STATIC = "static"
UNDECIDED = "undecided"


@dataclass(frozen=True)
class ScoredInstances:
    """The instances of one frame with their moving evidence.

    Attributes:
        instances: the frame's instances (N of them).
        evidence_pixels: (N,) int64 instance pixels with valid evidence.
        moving_pixels: (N,) int64 instance pixels with valid evidence that move.
        ratios: (N,) float64 moving pixels over evidence (or mask) pixels; NaN
            where an instance has fewer than the minimum evidence pixels (no
            ratio of its own).
        frame_id: the frame's id (recorded in track matches), None when unknown.
    """

    instances: Instances
    evidence_pixels: np.ndarray
    moving_pixels: np.ndarray
    ratios: np.ndarray
    frame_id: Optional[int] = None

    def __post_init__(self) -> None:
        n = len(self.instances)
        for name in ("evidence_pixels", "moving_pixels", "ratios"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected ({n},)")

    def ratio(self, index: int) -> Optional[float]:
        """The ratio of instance ``index``, None when it has too little evidence."""
        r = float(self.ratios[index])
        return None if np.isnan(r) else r

    @property
    def ids(self) -> np.ndarray:
        """(N,) int64 instance ids."""
        return self.instances.ids

    @property
    def classes(self) -> tuple[str, ...]:
        """N class names."""
        return self.instances.classes

    @property
    def scores(self) -> np.ndarray:
        """(N,) float32 detection scores."""
        return self.instances.scores

    @cached_property  # read per instance while deciding: count the masks once
    def pixels(self) -> np.ndarray:
        """(N,) int64 pixels of each mask."""
        return np.count_nonzero(self.instances.masks, axis=(1, 2)).astype(np.int64)


def score_instances(
    instances: Instances,
    moving: np.ndarray,
    evidence: np.ndarray,
    *,
    min_evidence_pixels: int,
    ratio_over: str = "evidence",
    frame_id: Optional[int] = None,
) -> ScoredInstances:
    """Count each instance's evidence and moving pixels.

    Args:
        instances: N instances, masks (N, H, W) bool.
        moving: (H, W) bool moving-pixel map (``MovingEvidence.moving``).
        evidence: (H, W) bool, pixels with valid evidence (``MovingEvidence.evidence``);
            moving pixels without evidence do not count.
        min_evidence_pixels: below this many evidence pixels an instance has no
            ratio (0: no minimum).
        ratio_over: ``evidence`` (the ratio's denominator is the instance's
            evidence pixels) or ``mask`` (all its pixels, the paper).
        frame_id: the frame's id, kept in the result.

    Returns:
        :class:`ScoredInstances`.
    """
    hw = instances.masks.shape[1:]
    for name, m in (("moving", moving), ("evidence", evidence)):
        if m.shape != hw or m.dtype != bool:
            raise ValueError(f"{name} must be a {hw} bool map like the instance masks, got {m.shape} {m.dtype}")
    if min_evidence_pixels < 0:
        raise ValueError(f"min_evidence_pixels must be >= 0, got {min_evidence_pixels}")
    checked_masks(instances.masks)
    n = len(instances)
    evidence_px, moving_px, pixels = (np.zeros(n, np.int64) for _ in range(3))
    moving_evidence = moving & evidence
    for i in range(n):  # on each mask's bounding box
        window, mask = instances.crop(i)
        evidence_px[i] = np.count_nonzero(mask & evidence[window])
        moving_px[i] = np.count_nonzero(mask & moving_evidence[window])
        pixels[i] = np.count_nonzero(mask)
    ratios = moving_ratios(evidence_px, moving_px, pixels, min_evidence_pixels, ratio_over)
    return ScoredInstances(instances, evidence_px, moving_px, ratios, frame_id)


def moving_ratios(
    evidence_pixels: np.ndarray,
    moving_pixels: np.ndarray,
    pixels: np.ndarray,
    min_evidence_pixels: int,
    ratio_over: str,
) -> np.ndarray:
    """(N,) float64 moving ratios from each instance's pixel counts ((N,) int64 each); NaN: too little evidence.

    ``ratio_over``: ``evidence`` (over the evidence pixels) or ``mask`` (over all pixels).
    """
    if ratio_over == "evidence":
        denominator = evidence_pixels
    elif ratio_over == "mask":
        denominator = pixels
    else:
        raise ValueError(f"unknown moving.ratio_over {ratio_over!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = moving_pixels / denominator.astype(np.float64)
    ratios[evidence_pixels < min_evidence_pixels] = np.nan
    return ratios


def match_frame(
    current: ScoredInstances,
    previous: Optional[ScoredInstances] = None,
    following: Optional[ScoredInstances] = None,
    *,
    iou_threshold: float,
    moving_ratio_threshold: float,
    earlier: Optional[Sequence[Optional[ScoredInstances]]] = None,
    later: Optional[Sequence[Optional[ScoredInstances]]] = None,
    mutual: bool = False,
    weighting: str = "none",
    min_ratios: int = 1,
) -> MatchResult:
    """Decide every instance of frame t and build its auxiliary mask.

    Args:
        current: the scored instances of frame t.
        previous: those of t-1, None at the start of a sequence (or when absent).
        following: those of t+1, None at the end of a sequence (or when absent).
        iou_threshold: ``match.iou_threshold``.
        moving_ratio_threshold: ``match.moving_ratio_threshold``; accepted when
            the mean ratio is strictly above it.
        earlier: for track pooling, those of t-2, t-3, ... (outwards; None
            where absent); None: no track pooling (records carry no track).
        later: the same for t+2, t+3, ...
        mutual: ``match.mutual``: only mutual best matches link (:func:`datagen.stages.instance_links.best_matches`).
        weighting: ``match.weighting``: ``none`` (the mean of the ratios) or
            ``iou`` (each match's ratio weighs the product of the link IoUs
            from t to it, :func:`pooled_ratio`).
        min_ratios: ``match.min_ratios`` (:func:`pooled_ratio`).

    Returns:
        :class:`MatchResult`: (H, W) bool union of the accepted instances and one
        :class:`InstanceRecord` per instance of t, in instance order.
    """
    inst = current.instances
    tracking = earlier is not None or later is not None
    sides = []  # per side: (frames outwards from t+-1, index (S, N), iou (S, N))
    for near, far in ((previous, earlier), (following, later)):
        frames = [near, *(far or ())]
        index, iou = linked_matches(
            inst, [None if f is None else f.instances for f in frames], iou_threshold=iou_threshold, mutual=mutual
        )
        sides.append((frames, index, iou))

    records = decide_instances(current, sides, moving_ratio_threshold, tracking, weighting, min_ratios)
    return MatchResult(mask=accepted_mask(inst, records), records=records)


def decide_instances(
    current: Any,
    sides: list,
    moving_ratio_threshold: float,
    tracking: bool,
    weighting: str = "none",
    min_ratios: int = 1,
) -> tuple[InstanceRecord, ...]:
    """One record per instance of t: its matches, its track, the pooled ratio and the decision.

    Args:
        current: frame t's :class:`ScoredInstances` (or anything with its
            ``ids``, ``classes``, ``scores``, ``pixels``, ``evidence_pixels``,
            ``moving_pixels``, ``ratio(i)``, :mod:`datagen.stages.track_pooling`).
        sides: per side, (frames outwards from t+-1, index (S, N), iou (S, N)) of
            :func:`~datagen.stages.instance_links.linked_matches`; each frame likewise
            (``ids``, ``ratio(j)``, ``frame_id``), None where absent.
        moving_ratio_threshold: accepted when the pooled ratio is strictly above it.
        tracking: records carry their track (``match.track_frames`` > 1).
        weighting: as :func:`pooled_ratio`.
        min_ratios: as :func:`pooled_ratio`.
    """
    records = []
    for i in range(len(current.classes)):
        own = current.ratio(i)
        found, found_ratios = _nearest_matches(sides, i)
        track = _track_matches(sides, i)
        mean = pooled_ratio(own, sides, i, weighting, min_ratios)
        decision = UNDECIDED if mean is None else MOVING if mean > moving_ratio_threshold else STATIC
        records.append(
            InstanceRecord(
                id=int(current.ids[i]),
                cls=current.classes[i],
                score=float(current.scores[i]),
                pixels=int(current.pixels[i]),
                evidence_pixels=int(current.evidence_pixels[i]),
                moving_ratio=own,
                match_prev=found[0],
                match_next=found[1],
                mean_ratio=mean,
                decision=decision,
                moving_pixels=int(current.moving_pixels[i]),
                match_prev_ratio=found_ratios[0],
                match_next_ratio=found_ratios[1],
                track=tuple(track) if tracking else None,
            )
        )
    return tuple(records)


def pooled_ratio(
    own: Optional[float], sides: list, i: int, weighting: str = "none", min_ratios: int = 1
) -> Optional[float]:
    """The mean moving ratio of instance ``i`` and its matches (those that have a ratio); None when none has one.

    ``weighting: iou`` weighs the instance's own ratio 1 and each match's the
    product of the IoUs of the links from t to it: where masks overlap little
    from frame to frame (small or fast objects, a mover passing a parked
    object of its class) a link is as likely another object's, and the track
    far away counts less than the frames near t.

    Args:
        own: the instance's own ratio.
        sides: per side, (frames outwards from t+-1, index (S, N), iou (S, N)) of :func:`linked_matches`.
        i: the instance.
        weighting: ``none`` or ``iou``.
        min_ratios: ``match.min_ratios``: fewer ratios than this (the instance's
            and its matches') give no pooled ratio (undecided).
    """
    if weighting not in ("none", "iou"):
        raise ValueError(f"unknown match.weighting {weighting!r}")
    values, weights = ([own], [1.0]) if own is not None else ([], [])
    for frames, index, iou in sides:
        weight = 1.0
        for s in range(len(frames)):
            j = int(index[s, i])
            if j < 0:
                break
            weight *= float(iou[s, i]) if weighting == "iou" else 1.0
            ratio = frames[s].ratio(j)
            if ratio is not None:
                values.append(ratio)
                weights.append(weight)
    if not values or len(values) < min_ratios:
        return None
    return float(np.average(values, weights=weights)) if weighting == "iou" else float(np.mean(values))


def _nearest_matches(sides: list, i: int) -> tuple[list, list]:
    """Instance ``i``'s match in t-1 and in t+1: ``([(id, iou) or None] * 2, [its moving ratio or None] * 2)``."""
    found: list[Optional[tuple[int, float]]] = []
    ratios: list[Optional[float]] = []
    for frames, index, iou in sides:
        j = int(index[0, i])
        if j < 0:
            found.append(None)
            ratios.append(None)
            continue
        found.append((int(frames[0].ids[j]), float(iou[0, i])))
        ratios.append(frames[0].ratio(j))
    return found, ratios


def _track_matches(sides: list, i: int) -> list[TrackMatch]:
    """Instance ``i``'s linked matches beyond t+-1 on each side, outwards, up to the first frame without one."""
    track = []
    for frames, index, iou in sides:
        for s in range(1, len(frames)):
            j = int(index[s, i])
            if j < 0:
                break
            track.append(TrackMatch(frames[s].frame_id, int(frames[s].ids[j]), float(iou[s, i]), frames[s].ratio(j)))
    return track


def decide_keyframe(
    frames: Mapping[int, tuple[Instances, MovingEvidence]],
    frame_id: int,
    step: int,
    moving: MovingConfig,
    match: MatchConfig,
) -> FrameDecision:
    """The match stage of one keyframe: score t and its neighbours, match, decide.

    Args:
        frames: frame id -> (instances, moving evidence) of t and of the
            neighbours that exist (t-1, t+1, or t-k .. t+k with
            ``match.track_frames``; a missing one is a sequence end or a failed stage).
        frame_id: t.
        step: the frame-id step between neighbours (``data.dilation``).
        moving: the ``moving`` section (``min_evidence_pixels``, ``ratio_over``).
        match: the ``match`` section.
    """

    def scored(f: int) -> Optional[ScoredInstances]:
        if f not in frames:
            return None
        inst, ev = frames[f]
        return score_instances(
            inst,
            ev.moving,
            ev.evidence,
            min_evidence_pixels=moving.min_evidence_pixels,
            ratio_over=moving.ratio_over,
            frame_id=f,
        )

    previous, following = frame_id - step, frame_id + step
    before, after = scored(previous), scored(following)
    track = {}
    if match.track_frames > 1:
        far = range(2, match.track_frames + 1)
        track = {
            "earlier": [scored(frame_id - o * step) for o in far],
            "later": [scored(frame_id + o * step) for o in far],
        }
    result = match_frame(
        scored(frame_id),
        before,
        after,
        iou_threshold=match.iou_threshold,
        moving_ratio_threshold=match.moving_ratio_threshold,
        mutual=match.mutual,
        weighting=match.weighting,
        min_ratios=match.min_ratios,
        **track,
    )
    return FrameDecision(result, previous if before is not None else None, following if after is not None else None)


def accepted_mask(instances: Instances, records: Sequence[InstanceRecord]) -> np.ndarray:
    """(H, W) bool: the aux mask, the union of the instances decided moving (``records`` in instance order)."""
    accepted = np.array([r.decision == MOVING for r in records], bool)
    if not accepted.any():
        return np.zeros(instances.masks.shape[1:], bool)
    return instances.masks[accepted].any(axis=0)


def undecided_pixels(result: MatchResult, instances: Instances) -> np.ndarray:
    """(H, W) bool: the pixels of the undecided instances of a frame that are not in its aux mask.

    Args:
        result: the frame's match result (records in instance order).
        instances: the frame's instances, the ones ``result`` decided.
    """
    if len(result.records) != len(instances):
        raise ValueError(f"{len(result.records)} records for {len(instances)} instances")
    undecided = np.array([r.decision == UNDECIDED for r in result.records], bool)
    if not undecided.any():
        return np.zeros(instances.masks.shape[1:], bool)
    return instances.masks[undecided].any(axis=0) & ~result.mask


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
    ratio_over: str = "evidence",
) -> MatchResult:
    """:func:`score_instances` then :func:`match_frame`, from per-pixel maps.

    Args:
        instances: frame t's instances (masks (N, H, W)).
        moving: (H, W) bool moving pixels of frame t.
        evidence: (H, W) bool pixels of frame t with enough valid criteria.
        previous: ``(instances, moving, evidence)`` of t-1, or None.
        following: ``(instances, moving, evidence)`` of t+1, or None.
        iou_threshold: ``match.iou_threshold``.
        moving_ratio_threshold: ``match.moving_ratio_threshold``.
        min_evidence_pixels: ``moving.min_evidence_pixels``.
        ratio_over: ``moving.ratio_over``.
    """

    def score(frame):
        if frame is None:
            return None
        return score_instances(*frame, min_evidence_pixels=min_evidence_pixels, ratio_over=ratio_over)

    return match_frame(
        score((instances, moving, evidence)),
        score(previous),
        score(following),
        iou_threshold=iou_threshold,
        moving_ratio_threshold=moving_ratio_threshold,
    )
