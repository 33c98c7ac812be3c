"""How many pixels an object covers from the camera, and how many of them nearer objects hide (placement only).

The small-mover cases are placed by their size in the image (far oncoming
cars of 800-1,500 pixels, crossing pedestrians of 300-600 at 256 x 512) and
so that they are really seen. :func:`projected_pixels` rasterises an
object's boxes (the convex hull of each box's corners), seen from the camera
track's position and heading (pitch and roll, below a degree, are ignored),
at ``REFERENCE_SIZE``; :class:`ImageTrack` keeps one object's outline at every
frame and counts how much of it nearer objects paint over. The renderer
decides what is really seen (within a few per cent of these counts);
:func:`distance_for_pixels` finds where to put an object for a given size.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import cv2
import numpy as np

from datagen.synth import objects as ob
from datagen.synth.camera import intrinsics_for
from datagen.synth.params import REFERENCE_SIZE
from datagen.synth.placement import CameraTrack

#: Nearest camera z (metres) a projected corner may have (else the object is not drawn).
_MIN_DEPTH_M = 0.5
#: Sub-pixel bits of the rasterisation (OpenCV's ``shift``).
_SHIFT_BITS = 4
#: Bisection steps of :func:`distance_for_pixels` (the bracket shrinks 2^-20).
_BISECTION_STEPS = 20

Outlines = list[np.ndarray]  # per box, (8, 2) float64 pixel corners (x, y)


def _box_corners(box: ob.Box) -> np.ndarray:
    """(8, 3) corners of a box in its object's frame."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return np.asarray(box.centre, np.float64) + signs * np.asarray(box.half, np.float64)


def outlines(obj: ob.Movable, frame: int, camera: CameraTrack) -> Optional[Outlines]:
    """Per box, its corners in pixels of ``REFERENCE_SIZE`` at ``frame``.

    Returns:
        The corners, or None when one is behind (or within 0.5 m of) the camera.
    """
    k = intrinsics_for(REFERENCE_SIZE)
    pose = obj.pose(frame)
    c, s = math.cos(camera.yaw[frame]), math.sin(camera.yaw[frame])
    street_from_camera = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    origin = np.array([camera.x[frame], 0.0, camera.z[frame]])
    out = []
    for box in obj.boxes:
        corners = _box_corners(box) @ pose[:3, :3].T + pose[:3, 3]
        cam = (corners - origin) @ street_from_camera  # rows: street_from_camera.T @ (p - origin)
        if (cam[:, 2] < _MIN_DEPTH_M).any():
            return None
        out.append(np.stack([k.fx * cam[:, 0] / cam[:, 2] + k.cx, k.fy * cam[:, 1] / cam[:, 2] + k.cy], axis=-1))
    return out


def _fill(canvas: np.ndarray, boxes: Outlines, origin: np.ndarray, value: int) -> None:
    """Fill the convex hull of each box's corners (pixels, shifted by ``-origin``) into ``canvas``."""
    for corners in boxes:
        points = np.round((corners - origin) * (1 << _SHIFT_BITS)).astype(np.int32)
        cv2.fillConvexPoly(canvas, cv2.convexHull(points), value, lineType=cv2.LINE_8, shift=_SHIFT_BITS)


def _window(boxes: Outlines) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """The (x0, y0) and exclusive (x1, y1) integer pixel bounds of ``boxes`` within the image; None outside it."""
    h, w = REFERENCE_SIZE
    corners = np.concatenate(boxes)
    lo = np.maximum(np.floor(corners.min(axis=0)), 0).astype(np.int64)
    hi = np.minimum(np.ceil(corners.max(axis=0)) + 1, [w, h]).astype(np.int64)
    return None if (hi <= lo).any() else (lo, hi)


def _centre_distance(obj: ob.Movable, frame: int, camera: CameraTrack) -> float:
    x, z = obj.positions(np.array([frame]))[0]
    return float(math.hypot(x - camera.x[frame], z - camera.z[frame]))


class ImageTrack:
    """One object's image at every frame, and what nearer objects leave of it.

    An occluder is nearer when its footprint centre is nearer the camera than
    the object's; occluders with a corner behind the camera are left out
    (they pass beside it, at the image border).

    Args:
        obj: The object.
        frames: Number of frames.
        camera: The camera track.
    """

    def __init__(self, obj: ob.Movable, frames: int, camera: CameraTrack):
        self.obj, self.camera = obj, camera
        self.outlines = [outlines(obj, f, camera) for f in range(frames)]
        self.windows = [None if o is None else _window(o) for o in self.outlines]
        self.distance = [_centre_distance(obj, f, camera) for f in range(frames)]
        self.projected = np.array(
            [np.count_nonzero(self._canvas(f)) if self.windows[f] else 0 for f in range(frames)], np.int64
        )
        self._camera_xz = np.stack([camera.x[:frames], camera.z[:frames]], axis=-1)

    def _canvas(self, frame: int) -> np.ndarray:
        lo, hi = self.windows[frame]
        canvas = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
        _fill(canvas, self.outlines[frame], lo, 1)
        return canvas

    def _covering(self, other: ob.Movable, frame: int) -> Optional[Outlines]:
        """``other``'s outline at ``frame`` when it is nearer and its bounds meet this object's, else None."""
        window = self.windows[frame]
        if other is self.obj or window is None or _centre_distance(other, frame, self.camera) >= self.distance[frame]:
            return None
        boxes = outlines(other, frame, self.camera)
        bounds = None if boxes is None else _window(boxes)
        if bounds is None or (bounds[1] <= window[0]).any() or (window[1] <= bounds[0]).any():
            return None
        return boxes

    def may_hide(self, other: ob.Movable) -> bool:
        """Whether ``other`` is nearer and overlaps this object's bounds at some frame (it may hide a part)."""
        frames = np.arange(len(self.outlines))
        nearer = np.hypot(*(other.positions(frames) - self._camera_xz).T) < np.array(self.distance)
        return any(self._covering(other, int(f)) is not None for f in np.flatnonzero(nearer))

    def visible(self, occluders: Sequence[ob.Movable]) -> np.ndarray:
        """(F,) int64 pixels of the object that ``occluders`` leave visible at each frame."""
        seen = self.projected.copy()
        for f, window in enumerate(self.windows):
            covering = [b for b in (self._covering(o, f) for o in occluders) if b is not None]
            if covering:
                canvas = self._canvas(f)
                for boxes in covering:
                    _fill(canvas, boxes, window[0], 0)
                seen[f] = np.count_nonzero(canvas)
        return seen


def projected_pixels(obj: ob.Movable, frame: int, camera: CameraTrack) -> int:
    """Pixels of ``REFERENCE_SIZE`` that ``obj``'s boxes cover at ``frame``, occlusion ignored (0 when not drawn)."""
    boxes = outlines(obj, frame, camera)
    window = None if boxes is None else _window(boxes)
    if window is None:
        return 0
    lo, hi = window
    canvas = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
    _fill(canvas, boxes, lo, 1)
    return int(np.count_nonzero(canvas))


def distance_for_pixels(
    place: Callable[[float], ob.Movable], size: Callable[[ob.Movable], int], target: float, near: float, far: float
) -> ob.Movable:
    """The object ``place(d)`` whose ``size`` is closest to ``target``, for d in [near, far].

    ``size(place(d))`` must shrink as d grows (a distance from the camera);
    bisection on d.

    Args:
        place: Distance (metres) -> the object placed there.
        size: Object -> its size in pixels (e.g. :func:`projected_pixels` at a frame).
        target: The wanted size in pixels.
        near: Nearest distance tried (metres).
        far: Farthest distance tried.
    """
    lo, hi = near, far
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if size(place(mid)) > target:
            lo = mid
        else:
            hi = mid
    return place(0.5 * (lo + hi))
