"""Results passed between stages; numpy arrays at the target size (H, W).

Every array result is plain numpy so it can be cached in ``.npz`` files and
sent between dask workers. Invalid pixels are flagged by explicit boolean
maps, never by silent zeros.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class Instances:
    """Movable-object instances of one frame.

    Attributes:
        masks: (N, H, W) bool.
        classes: N class names (e.g. ``"car"``, ``"pedestrian"``).
        scores: (N,) float32 detection scores (1.0 for precomputed masks).
        ids: (N,) int64 ids unique within the frame (the PNG value for the
            files backend, 1..N for Mask R-CNN).
    """

    masks: np.ndarray
    classes: tuple[str, ...]
    scores: np.ndarray
    ids: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.classes)
        if self.masks.ndim != 3 or self.masks.shape[0] != n or self.scores.shape != (n,) or self.ids.shape != (n,):
            raise ValueError(
                f"inconsistent instances: masks {self.masks.shape}, {n} classes, "
                f"scores {self.scores.shape}, ids {self.ids.shape}"
            )

    def __len__(self) -> int:
        return len(self.classes)

    @cached_property
    def boxes(self) -> np.ndarray:
        """(N, 4) int64 bounding boxes ``(y0, y1, x0, x1)`` of the masks (end exclusive; empty mask: zeros)."""
        rows, cols = self.masks.any(axis=2), self.masks.any(axis=1)
        out = np.zeros((len(self), 4), np.int64)
        for i, (r, c) in enumerate(zip(rows, cols)):
            if r.any():
                ys, xs = np.flatnonzero(r), np.flatnonzero(c)
                out[i] = (ys[0], ys[-1] + 1, xs[0], xs[-1] + 1)
        return out

    def crop(self, index: int) -> tuple[tuple[slice, slice], np.ndarray]:
        """The bounding box of mask ``index`` as slices, and the mask cropped to it."""
        y0, y1, x0, x1 = self.boxes[index]
        window = (slice(y0, y1), slice(x0, x1))
        return window, self.masks[index][window]

    @staticmethod
    def empty(height: int, width: int) -> "Instances":
        """No instances in an image of ``height`` x ``width`` pixels (masks of shape (0, H, W))."""
        return Instances(np.zeros((0, height, width), bool), (), np.zeros(0, np.float32), np.zeros(0, np.int64))


@dataclass(frozen=True)
class DepthMaps:
    """Temporal and static depth of a keyframe.

    Attributes:
        temporal: (H, W) float32 D_t in metres, from the temporal cost volume.
        temporal_valid: (H, W) bool, where D_t is defined.
        static: (H, W) float32 D_t^S in metres, from the stereo frame.
        static_valid: (H, W) bool, where D_t^S is defined.
    """

    temporal: np.ndarray
    temporal_valid: np.ndarray
    static: np.ndarray
    static_valid: np.ndarray


@dataclass(frozen=True)
class MovingEvidence:
    """The three criteria of the moving-pixel rule and their combination.

    Attributes:
        stereo_error: (H, W) float32 pe_stereo(x, D_t(x)) (perceptual units).
        stereo_valid: (H, W) bool, where the stereo warp with D_t is valid.
        temporal_error: (H, W) float32 combined pe_t'(x, D_t^S(x)) over t'.
        temporal_valid: (H, W) bool.
        depth_ratio: (H, W) float32 max(D_t/D_t^S, D_t^S/D_t).
        ratio_valid: (H, W) bool, both depths valid.
        moving: (H, W) bool, at least ``min_votes`` criteria hold.
        evidence: (H, W) bool, enough valid criteria to decide the pixel.
    """

    stereo_error: np.ndarray
    stereo_valid: np.ndarray
    temporal_error: np.ndarray
    temporal_valid: np.ndarray
    depth_ratio: np.ndarray
    ratio_valid: np.ndarray
    moving: np.ndarray
    evidence: np.ndarray


@dataclass(frozen=True)
class TrackMatch:
    """A linked match of an instance beyond t-1 / t+1 (``match.track_frames``).

    Attributes:
        frame: the frame id of the match (None when the runner did not say).
        id: the matched instance's id in that frame.
        iou: the IoU of the link into that frame (with the match one frame nearer t).
        moving_ratio: that instance's own moving ratio, None when it has none.
    """

    frame: Optional[int]
    id: int
    iou: float
    moving_ratio: Optional[float]


@dataclass(frozen=True)
class InstanceRecord:
    """The decision on one instance of frame t (what aux/<frame>.json lists).

    Attributes:
        id: instance id within the frame.
        cls: class name.
        score: detection score.
        pixels: instance pixels.
        evidence_pixels: pixels with valid evidence.
        moving_ratio: moving pixels over evidence pixels (or over all its pixels,
            ``moving.ratio_over: mask``), None when the instance has too few
            evidence pixels (left to its matches).
        match_prev, match_next: ``(id, IoU)`` of the matched instance in t-1 / t+1, or None.
        mean_ratio: mean moving ratio over the instance and its matches, None when
            none of them has enough evidence.
        decision: ``"moving"``, ``"static"`` or ``"undecided"``.
        moving_pixels: moving pixels among the evidence pixels.
        match_prev_ratio, match_next_ratio: the moving ratio of the matched
            instance in t-1 / t+1 (None when unmatched or without a ratio).
        track: the linked matches beyond t-1 / t+1 (t-2, t-3, ... then t+2,
            t+3, ...) whose ratios ``mean_ratio`` also averages; None when
            the decision was not pooled over a track (``match.track_frames: 1``).
    """

    id: int
    cls: str
    score: float
    pixels: int
    evidence_pixels: int
    moving_ratio: Optional[float]
    match_prev: Optional[tuple[int, float]]
    match_next: Optional[tuple[int, float]]
    mean_ratio: Optional[float]
    decision: str
    moving_pixels: int = 0
    match_prev_ratio: Optional[float] = None
    match_next_ratio: Optional[float] = None
    track: Optional[tuple[TrackMatch, ...]] = None


@dataclass(frozen=True)
class MatchResult:
    """Accepted instances of frame t and the auxiliary mask.

    Attributes:
        mask: (H, W) bool union of accepted instances.
        records: one record per instance of frame t.
    """

    mask: np.ndarray
    records: tuple[InstanceRecord, ...] = field(default_factory=tuple)

    @property
    def has_moving_object(self) -> bool:
        """Whether any pixel of the auxiliary mask is set."""
        return bool(self.mask.any())


@dataclass(frozen=True)
class FrameDecision:
    """The match stage's result for one keyframe.

    Attributes:
        result: the aux mask and one record per instance.
        previous, next: the neighbour frames whose instances were matched (None at a sequence end).
    """

    result: MatchResult
    previous: Optional[int]
    next: Optional[int]
