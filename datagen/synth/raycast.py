"""Vectorised ray casting against the scene's analytic primitives.

Rays start at the camera centre and go through a grid of sample points at
half-pixel spacing: sample (i, j) sits at pixel coordinates
``(x, y) = (j / 2 - 0.5, i / 2 - 0.5)`` of an ``H x W`` image, so the grid is
``(2H + 1) x (2W + 1)`` and its odd samples ``[1::2, 1::2]`` are exactly the
pixel centres (where the ground truth is read). A ray's direction is
``R @ K^-1 [x, y, 1]``, so its parameter t at a hit *is* the hit's depth (its
camera z), the KITTI depth convention.

Primitives: the road plane, the two facade planes with their per-block
heights and side-street gaps (with the gap's far wall and back wall), and
the boxes of the movable objects. Boxes are only tested inside the
rectangle of the image they project to.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from datagen.synth.camera import Intrinsics
from datagen.synth.params import CAMERA_HEIGHT_M
from datagen.synth.scene import Scene
from datagen.synth.street import Facade

KIND_SKY = 0
KIND_GROUND = 1
KIND_FACADE = 2
KIND_SIDE_WALL = 3
KIND_BACK_WALL = 4
KIND_OBJECT = 5
#: Hits closer than this (metres) are ignored (the camera sits on its car).
NEAR_M = 0.05
#: Direction components smaller than this are treated as parallel.
_PARALLEL = 1e-7
#: Sample-grid margin added around a box's projected rectangle.
_BBOX_MARGIN_SAMPLES = 2
#: Edges of a box as pairs of corner indices (corner bits: x, y, z sign).
_BOX_EDGES = tuple((i, i | bit) for i in range(8) for bit in (1, 2, 4) if not i & bit)
_CORNER_SIGNS = np.array(
    [[1 if i & 1 else -1, 1 if i & 2 else -1, 1 if i & 4 else -1] for i in range(8)], dtype=np.float64
)


@functools.lru_cache(maxsize=8)
def sample_directions(intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame ray directions (z = 1) of the half-pixel sample grid.

    Returns:
        (2H + 1, 2W + 1, 3) float32, read-only.
    """
    h, w = intrinsics.height, intrinsics.width
    x = np.arange(2 * w + 1, dtype=np.float64) / 2.0 - 0.5
    y = np.arange(2 * h + 1, dtype=np.float64) / 2.0 - 0.5
    dirs = np.empty((2 * h + 1, 2 * w + 1, 3), dtype=np.float32)
    dirs[..., 0] = ((x - intrinsics.cx) / intrinsics.fx)[None, :]
    dirs[..., 1] = ((y - intrinsics.cy) / intrinsics.fy)[:, None]
    dirs[..., 2] = 1.0
    dirs.setflags(write=False)
    return dirs


@dataclass
class Hits:
    """Nearest hit of every sample ray.

    Attributes:
        t: (Hs, Ws) float32 ray parameter = depth (metres); inf for sky.
        kind: (Hs, Ws) int8 KIND_* of the surface hit.
        index: (Hs, Ws) int32 block index (walls) or box slot (objects).
        side: (Hs, Ws) int8 facade side (+1 right, -1 left) of wall hits.
        face: (Hs, Ws) int8 box face ``2 * axis + (0 if + else 1)``.
        t_static: (Hs, Ws) float32 depth of the static scene alone.
    """

    t: np.ndarray
    kind: np.ndarray
    index: np.ndarray
    side: np.ndarray
    face: np.ndarray
    t_static: np.ndarray


@dataclass(frozen=True)
class BoxView:
    """One object box as seen from the current camera.

    Attributes:
        object_index: Index of the object in ``scene.objects``.
        box_index: Index of the box within the object.
        rows, cols: Sample-grid slices of its projected rectangle.
        to_local: (3, 3) rotation from camera to box coordinates.
        origin: (3,) camera centre in box coordinates (metres).
        half: (3,) box half extents (metres).
        to_street: (3, 3) rotation from object to street frame (normals).
    """

    object_index: int
    box_index: int
    rows: slice
    cols: slice
    to_local: np.ndarray
    origin: np.ndarray
    half: np.ndarray
    to_street: np.ndarray


def _update(hits: Hits, rays: np.ndarray, t: np.ndarray, kind: int, index, side: int = 0) -> None:
    """Keep the new hits of the given (flat) rays where they are nearer.

    Args:
        hits: The hit buffers.
        rays: (n,) flat sample indices.
        t: (n,) depths of the new hits (inf for none).
        kind: KIND_* of the surface hit.
        index: Block index (walls) or box slot (objects); an int or an (n,) array.
        side: Facade side (+1 right, -1 left) of wall hits.
    """
    flat_t = hits.t.reshape(-1)
    closer = t < flat_t[rays]
    sel = rays[closer]
    flat_t[sel] = t[closer]
    hits.kind.reshape(-1)[sel] = kind
    hits.index.reshape(-1)[sel] = index[closer] if isinstance(index, np.ndarray) else index
    hits.side.reshape(-1)[sel] = side


def _cast_ground(hits: Hits, origin: np.ndarray, d: np.ndarray) -> None:
    dy = d[..., 1].reshape(-1)
    rays = np.flatnonzero(dy > _PARALLEL)
    t = ((CAMERA_HEIGHT_M - origin[1]) / dy[rays]).astype(np.float32)
    keep = t > NEAR_M
    _update(hits, rays[keep], t[keep], KIND_GROUND, 0)


def _cast_facade(hits: Hits, facade: Facade, side_depth: float, origin: np.ndarray, d: np.ndarray) -> None:
    """Facade plane, and through its gaps the side streets' walls.

    Only rays heading towards the plane and reaching it before their current
    hit are followed, so the block lookup runs on few samples.
    """
    flat = d.reshape(-1, 3)
    rays = np.flatnonzero(flat[:, 0] * facade.side > _PARALLEL)
    t = ((facade.x - origin[0]) / flat[rays, 0]).astype(np.float32)
    keep = (t > NEAR_M) & (t < hits.t.reshape(-1)[rays])
    rays, t = rays[keep], t[keep]
    dr = flat[rays]
    z = origin[2] + t * dr[:, 2]
    height = (CAMERA_HEIGHT_M - origin[1]) - t * dr[:, 1]
    block = facade.block_at(z)
    up = height >= 0.0
    gap = facade.gap[block]
    solid = up & ~gap & (height <= facade.height[block])
    _update(hits, rays[solid], t[solid], KIND_FACADE, block[solid].astype(np.int32), facade.side)

    through = up & gap
    if not through.any():
        return
    rays, dr, blk = rays[through], dr[through], block[through]
    nxt = np.minimum(blk + 1, len(facade.gap) - 1)
    end_z = facade.edges[blk + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_far = ((end_z - origin[2]) / dr[:, 2]).astype(np.float32)
        back_x = facade.x + facade.side * side_depth
        t_back = ((back_x - origin[0]) / dr[:, 0]).astype(np.float32)
    inside = facade.side * (origin[0] + t_far * dr[:, 0] - facade.x)
    h_far = (CAMERA_HEIGHT_M - origin[1]) - t_far * dr[:, 1]
    far_ok = (
        (dr[:, 2] > _PARALLEL)
        & (inside >= 0.0)
        & (inside <= side_depth)
        & (h_far >= 0.0)
        & (h_far <= facade.height[nxt])
        & (t_far > NEAR_M)
    )
    _update(hits, rays[far_ok], t_far[far_ok], KIND_SIDE_WALL, nxt[far_ok].astype(np.int32), facade.side)
    z_back = origin[2] + t_back * dr[:, 2]
    h_back = (CAMERA_HEIGHT_M - origin[1]) - t_back * dr[:, 1]
    back_ok = (
        (z_back >= facade.edges[blk])
        & (z_back <= end_z)
        & (h_back >= 0.0)
        & (h_back <= facade.height[nxt])
        & (t_back > NEAR_M)
    )
    _update(hits, rays[back_ok], t_back[back_ok], KIND_BACK_WALL, blk[back_ok].astype(np.int32), facade.side)


def _box_rect(corners_cam: np.ndarray, intr: Intrinsics, shape) -> tuple[slice, slice] | None:
    """Sample-grid rectangle covering a box's projection (near-clipped)."""
    front = corners_cam[:, 2] >= NEAR_M
    if not front.any():
        return None
    pts = [corners_cam[front]]
    for a, b in _BOX_EDGES:
        if front[a] != front[b]:
            pa, pb = corners_cam[a], corners_cam[b]
            s = (NEAR_M - pa[2]) / (pb[2] - pa[2])
            pts.append((pa + s * (pb - pa))[None])
    p = np.concatenate(pts)
    u = intr.fx * p[:, 0] / p[:, 2] + intr.cx
    v = intr.fy * p[:, 1] / p[:, 2] + intr.cy
    hs, ws = shape
    c0 = int(np.clip(np.floor(2.0 * u.min() + 1.0) - _BBOX_MARGIN_SAMPLES, 0, ws))
    c1 = int(np.clip(np.ceil(2.0 * u.max() + 1.0) + _BBOX_MARGIN_SAMPLES + 1, 0, ws))
    r0 = int(np.clip(np.floor(2.0 * v.min() + 1.0) - _BBOX_MARGIN_SAMPLES, 0, hs))
    r1 = int(np.clip(np.ceil(2.0 * v.max() + 1.0) + _BBOX_MARGIN_SAMPLES + 1, 0, hs))
    if c1 <= c0 or r1 <= r0:
        return None
    return slice(r0, r1), slice(c0, c1)


def box_intersect(view: BoxView, dirs: np.ndarray):
    """Slab test of a box against the rays of its rectangle.

    Args:
        view: The box and its rectangle.
        dirs: (Hs, Ws, 3) camera-frame sample directions.

    Returns:
        (t, face, d_local): (h, w) float32 entry depth (inf where missed),
        (h, w) int8 entry face, and (h, w, 3) ray directions in box
        coordinates.
    """
    d = dirs[view.rows, view.cols] @ view.to_local.T.astype(np.float32)
    o = view.origin.astype(np.float32)
    half = view.half.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-half - o) * inv
        t2 = (half - o) * inv
    near = np.minimum(t1, t2)
    far = np.maximum(t1, t2)
    axis = np.argmax(near, axis=-1)
    t_in = np.take_along_axis(near, axis[..., None], axis=-1)[..., 0]
    t_out = far.min(axis=-1)
    hit = (t_out >= t_in) & (t_in > NEAR_M)
    t = np.where(hit, t_in, np.float32(np.inf)).astype(np.float32)
    d_axis = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0]
    face = (2 * axis + (d_axis > 0)).astype(np.int8)  # entering face opposes d
    return t, face, d


def _ahead(scene: Scene, frame: int, camera_centre: np.ndarray) -> np.ndarray:
    """Indices of the objects not entirely behind the camera.

    Rays never point backwards (the field of view is well under 180 degrees
    and the camera looks along the street), so an object whose footprint
    lies behind the camera centre along the street cannot be seen.
    """
    if not scene.objects:
        return np.zeros(0, dtype=np.int64)
    x0, z0, vx, vz, radius = scene.object_table.T
    z = z0 + vz * frame
    return np.flatnonzero(z + radius > camera_centre[2])


def box_views(scene: Scene, frame: int, cam_to_street: np.ndarray, shape) -> list[BoxView]:
    """The boxes of all objects whose projection meets the image."""
    r_cam = cam_to_street[:3, :3]
    c_cam = cam_to_street[:3, 3]
    views = []
    for oi in _ahead(scene, frame, c_cam):
        obj = scene.objects[oi]
        pose = obj.pose(frame)
        r_obj, t_obj = pose[:3, :3], pose[:3, 3]
        to_local = r_obj.T @ r_cam  # camera -> object (box axes = object axes)
        for bi, box in enumerate(obj.boxes):
            centre = np.array(box.centre)
            half = np.array(box.half)
            corners_obj = centre + _CORNER_SIGNS * half
            corners_cam = (corners_obj @ r_obj.T + t_obj - c_cam) @ r_cam
            rect = _box_rect(corners_cam, scene.intrinsics, shape)
            if rect is None:
                continue
            origin = r_obj.T @ (c_cam - t_obj) - centre
            views.append(BoxView(oi, bi, rect[0], rect[1], to_local, origin, half, r_obj))
    return views


@dataclass
class CastResult:
    """Everything the shading and ground-truth passes need from a cast.

    Attributes:
        hits: Nearest hit per sample.
        views: The boxes in view; slot k of ``hits.index`` is ``views[k]``.
        directions: (Hs, Ws, 3) street-frame ray directions.
        pose: 4x4 camera-to-street pose of the view.
        silhouettes: object index -> (Hs, Ws) bool, samples where the object
            is hit in front of the static scene (whether or not another
            object hides it); only filled when requested.
    """

    hits: Hits
    views: list[BoxView]
    directions: np.ndarray
    pose: np.ndarray
    silhouettes: dict[int, np.ndarray]


def cast(scene: Scene, frame: int, right: bool, silhouettes: bool = False) -> CastResult:
    """Cast all sample rays of one view.

    Args:
        scene: The scene.
        frame: Frame index.
        right: Whether to cast from the right camera.
        silhouettes: Also record each object's unoccluded silhouette.

    Returns:
        The cast result.
    """
    dirs = sample_directions(scene.intrinsics)
    pose = scene.camera_to_street(frame, right)
    origin = pose[:3, 3]
    d = dirs @ pose[:3, :3].T.astype(np.float32)
    shape = dirs.shape[:2]
    hits = Hits(
        t=np.full(shape, np.inf, dtype=np.float32),
        kind=np.zeros(shape, dtype=np.int8),
        index=np.zeros(shape, dtype=np.int32),
        side=np.zeros(shape, dtype=np.int8),
        face=np.zeros(shape, dtype=np.int8),
        t_static=np.empty(0, dtype=np.float32),
    )
    _cast_ground(hits, origin, d)
    for facade in (scene.street.right, scene.street.left):
        _cast_facade(hits, facade, scene.street.side_depth, origin, d)
    hits.t_static = hits.t.copy()
    views = box_views(scene, frame, pose, shape)
    sil: dict[int, np.ndarray] = {}
    for slot, view in enumerate(views):
        t, face, _ = box_intersect(view, dirs)
        if silhouettes:
            mask = sil.setdefault(view.object_index, np.zeros(shape, dtype=bool))
            mask[view.rows, view.cols] |= t < hits.t_static[view.rows, view.cols]
        region_t = hits.t[view.rows, view.cols]
        closer = t < region_t
        region_t[closer] = t[closer]
        hits.kind[view.rows, view.cols][closer] = KIND_OBJECT
        hits.index[view.rows, view.cols][closer] = slot
        hits.face[view.rows, view.cols][closer] = face[closer]
    return CastResult(hits, views, d, pose, sil)
