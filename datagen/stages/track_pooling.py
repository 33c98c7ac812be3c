"""The match decided from small per-frame summaries: cost per frame independent of ``match.track_frames``.

:func:`datagen.stages.matching.decide_keyframe` reads the instance masks and
the moving maps of every frame of t-k .. t+k for each keyframe, so its cost
grows with ``match.track_frames: k``. Everything the decision needs of a
frame is far smaller: its instances' ids, classes, scores and pixel counts
(pixels, evidence, moving evidence) and the IoU of its instances with those
of the next frame (:class:`FrameLinks`, one per frame, made once). The links
of a track are the :func:`~datagen.stages.instance_links.best_from_iou` of
those IoU matrices (that of t with t-1 is t-1's with t, transposed: IoU is
symmetric, to the bit), so :func:`decide_from_links` gives the records of
:func:`~datagen.stages.matching.decide_keyframe`, field for field
(tests/datagen/stages/test_track_pooling.py), and :func:`decide_chunk` does
it for many keyframes over one read of their summaries.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from datagen.config import MatchConfig, MovingConfig
from datagen.stages.instance_links import best_from_iou, follow_links, instance_iou
from datagen.stages.matching import decide_instances, moving_ratios, score_instances
from datagen.stages.types import InstanceRecord, Instances, MovingEvidence


@dataclass(frozen=True)
class FrameLinks:
    """One frame's instances as the match sees them.

    Attributes:
        frame_id: the frame.
        ids: (N,) int64 instance ids.
        classes: N class names.
        scores: (N,) float32 detection scores.
        pixels: (N,) int64 mask pixels.
        evidence_pixels: (N,) int64 mask pixels with valid evidence.
        moving_pixels: (N,) int64 of those, the moving ones.
        next_iou: (N, M) float64 IoU with the M instances of the next frame
            (t + ``data.dilation``); None when that frame has none to give
            (a sequence end, or its instances failed).
    """

    frame_id: int
    ids: np.ndarray
    classes: tuple[str, ...]
    scores: np.ndarray
    pixels: np.ndarray
    evidence_pixels: np.ndarray
    moving_pixels: np.ndarray
    next_iou: Optional[np.ndarray] = None


def frame_links(
    frame_id: int, instances: Instances, evidence: MovingEvidence, following: Optional[Instances] = None
) -> FrameLinks:
    """The :class:`FrameLinks` of a frame from its instances, its moving evidence and the next frame's instances."""
    scored = score_instances(instances, evidence.moving, evidence.evidence, min_evidence_pixels=0)
    return FrameLinks(
        frame_id=int(frame_id),
        ids=np.asarray(instances.ids, np.int64),
        classes=tuple(instances.classes),
        scores=np.asarray(instances.scores, np.float32),
        pixels=scored.pixels,
        evidence_pixels=scored.evidence_pixels,
        moving_pixels=scored.moving_pixels,
        next_iou=None if following is None else instance_iou(instances, following),
    )


class _Scored:
    """A frame's :class:`FrameLinks` with its moving ratios: what :func:`decide_instances` reads of a frame."""

    def __init__(self, links: FrameLinks, moving: MovingConfig):
        self.links = links
        self.frame_id = links.frame_id
        self.ids, self.classes, self.scores, self.pixels = links.ids, links.classes, links.scores, links.pixels
        self.evidence_pixels, self.moving_pixels = links.evidence_pixels, links.moving_pixels
        self.ratios = moving_ratios(
            links.evidence_pixels, links.moving_pixels, links.pixels, moving.min_evidence_pixels, moving.ratio_over
        )

    def ratio(self, index: int) -> Optional[float]:
        r = float(self.ratios[index])
        return None if np.isnan(r) else r


def decide_from_links(
    links: Mapping[int, FrameLinks], frame_id: int, step: int, moving: MovingConfig, match: MatchConfig
) -> tuple[tuple[InstanceRecord, ...], Optional[int], Optional[int]]:
    """The records of frame t's instances and its matched neighbours, from the summaries of t-k .. t+k.

    Args:
        links: frame id -> summary, for t and the neighbours that exist (a
            missing one is a sequence end or a failed stage).
        frame_id: t.
        step: the frame-id step between neighbours (``data.dilation``).
        moving: the ``moving`` section (``min_evidence_pixels``, ``ratio_over``).
        match: the ``match`` section.

    Returns:
        The records (in instance order), and t-1 / t+1 where they were
        matched (None at a sequence end), as :class:`~datagen.stages.types.FrameDecision` has them.
    """
    return _decide({f: _Scored(v, moving) for f, v in links.items()}, frame_id, step, match)


def _decide(scored: Mapping[int, _Scored], frame_id: int, step: int, match: MatchConfig):
    """:func:`decide_from_links` on summaries already scored."""
    tracking = match.track_frames > 1
    sides = []
    for sign in (-1, 1):
        chain = [scored.get(frame_id + sign * o * step) for o in range(1, match.track_frames + 1)]
        frames = chain if tracking else chain[:1]
        index, iou = follow_links(len(scored[frame_id].ids), len(frames), _stepper(scored, frame_id, sign, step, match))
        sides.append((frames, index, iou))
    records = decide_instances(
        scored[frame_id], sides, match.moving_ratio_threshold, tracking, match.weighting, match.min_ratios
    )
    before, after = frame_id - step, frame_id + step
    return records, before if before in scored else None, after if after in scored else None


def _stepper(scored: Mapping[int, _Scored], frame_id: int, sign: int, step: int, match: MatchConfig):
    """``step(s)`` of :func:`follow_links` on one side of t: the best matches from frame s-1 into frame s."""

    def links(s: int) -> Optional[tuple[np.ndarray, np.ndarray]]:
        here, there = frame_id + sign * s * step, frame_id + sign * (s + 1) * step
        if there not in scored:
            return None
        # The IoU of (here, there) is kept by the earlier of the two frames, as its next_iou.
        iou = scored[here].links.next_iou if sign > 0 else scored[there].links.next_iou
        if iou is None:
            return None
        iou = iou if sign > 0 else iou.T
        a, b = scored[here], scored[there]
        return best_from_iou(iou, a.classes, b.classes, iou_threshold=match.iou_threshold, mutual=match.mutual)

    return links


def decide_chunk(
    frames: Sequence[int], links: Mapping[int, FrameLinks], step: int, moving: MovingConfig, match: MatchConfig
) -> dict[int, tuple[tuple[InstanceRecord, ...], Optional[int], Optional[int]]]:
    """:func:`decide_from_links` of each frame of ``frames`` that has a summary, from one set of summaries."""
    scored = {f: _Scored(v, moving) for f, v in links.items()}
    return {f: _decide(scored, f, step, match) for f in frames if f in scored}
