"""Angular visibility of objects from the camera in the ground plane (used for placement only).

An object's footprint, seen from the camera at one frame, covers an interval
of horizontal angles; nearer objects whose intervals overlap it hide that
part. The renderer decides what is really seen; these tests only steer
where the layout puts objects.
"""

from __future__ import annotations

import math

import numpy as np

from datagen.synth import objects as ob
from datagen.synth.placement import CameraTrack

#: Sampling of angles within a target's angular extent for the coverage test.
_COVERAGE_SAMPLES = 64
#: Objects farther than this never count as visible (metres).
_MAX_VISIBLE_RANGE_M = 400.0


def _camera_coords(obj: ob.Movable, frame: int, camera: CameraTrack):
    """Forward and rightward distances (metres) of the four footprint
    corners of an object from the camera, in the ground plane.
    """
    cx, cz = obj.positions(np.array([frame]))[0]
    hx, hz = obj.half_footprint()
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    ax, az = np.array([c, -s]), np.array([s, c])
    corners = np.array([[cx, cz]]) + np.array([sx * hx * ax + sz * hz * az for sx in (-1, 1) for sz in (-1, 1)])
    rel = corners - np.array([camera.x[frame], camera.z[frame]])
    cyaw, syaw = math.cos(camera.yaw[frame]), math.sin(camera.yaw[frame])
    fwd = rel[:, 0] * syaw + rel[:, 1] * cyaw
    lat = rel[:, 0] * cyaw - rel[:, 1] * syaw
    return fwd, lat


def _angular_extent(obj: ob.Movable, frame: int, camera: CameraTrack):
    """Angular interval (radians, right positive) of an object's footprint
    seen from the camera, or None unless it is entirely ahead.
    """
    fwd, lat = _camera_coords(obj, frame, camera)
    if np.any(fwd <= 0.1):
        return None
    angles = np.arctan2(lat, fwd)
    return float(angles.min()), float(angles.max())


def _centre_distance(obj: ob.Movable, frame: int, camera: CameraTrack) -> float:
    cx, cz = obj.positions(np.array([frame]))[0]
    return float(math.hypot(cx - camera.x[frame], cz - camera.z[frame]))


def hidden_share(
    target: ob.Movable, occluders: list[ob.Movable], frame: int, camera: CameraTrack, half_fov: float
) -> float | None:
    """Share of the target's in-view angular extent hidden by nearer movers.

    Args:
        target: The object that may be hidden.
        occluders: Objects that may hide it (only those nearer count).
        frame: The frame.
        camera: The camera positions.
        half_fov: Horizontal half field of view (radians).

    Returns:
        The share in [0, 1], or None when the target is not in view.
    """
    ext = _angular_extent(target, frame, camera)
    if ext is None:
        return None
    lo, hi = max(ext[0], -half_fov), min(ext[1], half_fov)
    if hi <= lo:
        return None
    dist = _centre_distance(target, frame, camera)
    samples = np.linspace(lo, hi, _COVERAGE_SAMPLES)
    hidden = np.zeros(samples.shape, dtype=bool)
    for occ in occluders:
        occ_ext = _angular_extent(occ, frame, camera)
        if occ_ext is None or _centre_distance(occ, frame, camera) >= dist:
            continue
        hidden |= (samples >= occ_ext[0]) & (samples <= occ_ext[1])
    return float(hidden.mean())


def in_view(obj: ob.Movable, frame: int, camera: CameraTrack, half_fov: float) -> bool:
    """Whether any part of the footprint may be inside the horizontal view (within 400 m)."""
    fwd, lat = _camera_coords(obj, frame, camera)
    if np.all(fwd <= 0.0) or np.all(fwd > _MAX_VISIBLE_RANGE_M):
        return False
    slope = math.tan(half_fov)
    right = lat > slope * np.maximum(fwd, 0.0)
    left = lat < -slope * np.maximum(fwd, 0.0)
    # Entirely outside on one side (corners behind count as that side).
    return not (np.all(right) or np.all(left))
