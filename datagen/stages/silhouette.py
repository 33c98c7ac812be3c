"""Silhouette criterion: does an instance's outline follow the static-scene motion?

A texture-free test of the static hypothesis (``moving.silhouette``). Each
instance pixel x of keyframe t, placed at its static depth D_t^S(x), is
projected into a temporal frame t' with the camera motion alone, where it
should land on the same object if the object is static. The instance's
*leave share* in t' is the share of its pixels that land on background
instead. A moving object leaves its predicted outline by its own image
motion (a crossing car moving 13 px per frame leaves about 13 px of its
length); a static one leaves only by depth and mask errors. The criterion
holds when the largest leave share over the temporal frames exceeds
``moving.silhouette_threshold``. It needs no texture, which is what
plain-coloured bodies lack, and uses the instances' own masks in t'.

What counts, per temporal frame t' (NOTE: each rule removes an ambiguity, not noise):

* only pixels at least ``moving.silhouette_erosion`` pixels inside the
  instance (mask outlines are uncertain by about a pixel) with a valid
  D_t^S;
* pixels landing outside t', or hidden in t' behind a nearer surface (the
  occlusion test of the moving stage, when it runs), are not counted: they
  say nothing about the object;
* the instance's match in t' is the same-class instance most of its pixels
  land on; a pixel landing on another instance is not counted (hidden by
  it, or moved onto it: no way to tell);
* a pixel *leaves* only if it lands on background for every static depth
  within ``moving.silhouette_disparity_tolerance`` pixels of stereo
  disparity of D_t^S (the projection at D_t^S and at the two ends of that
  interval): a stereo error of that size cannot make it leave.

Projections here are exact pinhole projections rounded to the nearest pixel
(a label lookup), not the cost volume's grid normalisation of docs/design.md.
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import cv2
import numpy as np
import torch

from datagen.config import MovingConfig
from datagen.stages.types import DepthMaps, Instances
from datagen.stages.views import KeyframeViews
from monorec import project, relative_pose

BACKGROUND = 0  # label of pixels that belong to no instance
OUTSIDE = -1  # label of projections that leave the image


def label_map(instances: Instances) -> np.ndarray:
    """(H, W) int32: 1 + index of the instance at each pixel (later instances win), 0 background."""
    out = np.zeros(instances.masks.shape[1:], np.int32)
    for i, mask in enumerate(instances.masks):
        out[mask] = i + 1
    return out


def project_pixels(
    xs: np.ndarray, ys: np.ndarray, inverse_depth: np.ndarray, intrinsics: np.ndarray, transform: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of keyframe pixels into another camera (:func:`monorec.geometry.project`, float64).

    Args:
        xs: (N,) pixel columns in the keyframe.
        ys: (N,) pixel rows in the keyframe.
        inverse_depth: (N,) 1/m, positive.
        intrinsics: (4, 4) K (pixels), shared by both cameras.
        transform: (4, 4) keyframe camera to the other camera.

    Returns:
        (N,) u, v in the other camera's pixels (NaN behind the camera).
    """
    k = _float64(intrinsics)[None]
    pixel = torch.from_numpy(np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64))
    rays = torch.linalg.solve(k[0, :3, :3], pixel)  # K^-1 [x, y, 1]
    points = rays * torch.from_numpy(1.0 / np.asarray(inverse_depth, np.float64))
    uv, z = project(points[None], k, _float64(transform)[None])
    uv = uv[0].numpy().copy()
    uv[:, z[0, 0].numpy() <= 0] = np.nan
    return uv[0], uv[1]


def _float64(matrix: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(matrix, np.float64))


def lookup(labels: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Labels at the nearest pixels of (u, v); :data:`OUTSIDE` where that is off the image."""
    h, w = labels.shape
    ok = np.isfinite(u) & np.isfinite(v)
    ui = np.rint(np.where(ok, u, -1)).astype(np.int64)
    vi = np.rint(np.where(ok, v, -1)).astype(np.int64)
    inside = ok & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    out = np.full(u.shape, OUTSIDE, np.int64)
    out[inside] = labels[vi[inside], ui[inside]]
    return out


def eroded_masks(masks: np.ndarray, radius: int) -> np.ndarray:
    """(N, H, W) bool masks eroded by a disc of ``radius`` pixels (0: unchanged); the image border erodes too."""
    if radius <= 0 or len(masks) == 0:
        return masks
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return np.stack(
        [cv2.erode(m.astype(np.uint8), disc, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0 for m in masks]
    )


def silhouette_leave(
    views: KeyframeViews,
    depth: DepthMaps,
    instances: Instances,
    neighbour_instances: Sequence[Optional[Instances]],
    occluded: Optional[np.ndarray],
    *,
    erosion: int,
    disparity_tolerance: float,
    min_pixels: int,
) -> np.ndarray:
    """Largest leave share over the temporal frames of every keyframe instance.

    Args:
        views: keyframe, temporal frames (poses, intrinsics, baseline).
        depth: D_t^S (``static``, ``static_valid``) is used.
        instances: the keyframe's N instances.
        neighbour_instances: per temporal frame (``views.frame_ids`` order) its
            instances, or None when unknown (that frame is not used).
        occluded: (F, H, W) bool, keyframe pixels hidden in each temporal
            frame (:func:`datagen.stages.moving_occlusion.occluded_in_frames`), or None.
        erosion: pixels removed from each mask's outline first.
        disparity_tolerance: stereo disparity (pixels) a pixel's depth may be
            off by; it leaves only if it does so across that whole interval.
        min_pixels: counted pixels a frame needs to give a share.

    Returns:
        (N,) float64 leave share in [0, 1], NaN where no temporal frame had
        ``min_pixels`` counted pixels.
    """
    n = len(instances)
    best = np.full(n, np.nan)
    if n == 0:
        return best
    inner = eroded_masks(instances.masks, erosion) & depth.static_valid[None]
    owner = label_map(Instances(inner, instances.classes, instances.scores, instances.ids))
    ys, xs = np.nonzero(owner)
    index = owner[ys, xs] - 1  # keyframe instance of each pixel
    inv = 1.0 / depth.static[ys, xs].astype(np.float64)
    # Stereo disparity d = fx * baseline / Z, so +-tolerance pixels of d is
    # +-tolerance / (fx * baseline) of inverse depth.
    step = disparity_tolerance / (views.fx * views.baseline)
    depths = (inv, inv + step, np.maximum(inv - step, np.finfo(np.float64).tiny))
    classes = np.asarray(instances.classes)
    for f, (pose, others) in enumerate(zip(views.frame_poses, neighbour_instances)):
        if others is None:
            continue
        to_frame = relative_pose(_float64(pose), _float64(views.pose)).numpy()
        labels = label_map(others)
        seen = [lookup(labels, *project_pixels(xs, ys, d, views.intrinsics, to_frame)) for d in depths]
        centre = seen[0]
        usable = centre != OUTSIDE
        if occluded is not None:
            usable &= ~occluded[f][ys, xs]
        other_classes = np.asarray(("",) + tuple(others.classes))
        # The match of each keyframe instance: the same-class instance of t'
        # that receives most of its pixels (at D_t^S).
        hits = usable & (centre > 0) & (other_classes[np.maximum(centre, 0)] == classes[index])
        counts = np.zeros((n, len(others) + 1), np.int64)
        np.add.at(counts, (index[hits], centre[hits]), 1)
        match = np.full(n, -2)  # no match (also when t' has no instances at all)
        if len(others):
            match = np.where(counts[:, 1:].max(axis=1) > 0, counts[:, 1:].argmax(axis=1) + 1, -2)
        on_match = centre == match[index]
        leaves = np.all([s == BACKGROUND for s in seen], axis=0)
        beside = np.all([(s == BACKGROUND) | (s == match[index]) for s in seen], axis=0)
        counted = usable & (on_match | beside)
        total = np.bincount(index[counted], minlength=n)
        left = np.bincount(index[counted & leaves], minlength=n)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(total >= min_pixels, left / np.maximum(total, 1), np.nan)
        best = np.fmax(best, share)
    return best


def silhouette_criterion(
    views: KeyframeViews,
    depth: DepthMaps,
    instances: Instances,
    neighbour_instances: Optional[Mapping[int, Instances]],
    occluded: Optional[np.ndarray],
    moving: MovingConfig,
) -> tuple[np.ndarray, float]:
    """``moving.silhouette``: the per-instance criterion (leave share, threshold) for instance pooling.

    Args:
        views: the keyframe and its temporal frames.
        depth: D_t^S of the keyframe.
        instances: the keyframe's instances.
        neighbour_instances: frame id -> instances of temporal frames (frames
            missing from it are not used).
        occluded: (F, H, W) bool occlusion test of the moving stage, or None.
        moving: the ``moving`` section (``silhouette_*`` keys).
    """
    others = [None if neighbour_instances is None else neighbour_instances.get(i) for i in views.frame_ids]
    leave = silhouette_leave(
        views,
        depth,
        instances,
        others,
        occluded,
        erosion=moving.silhouette_erosion,
        disparity_tolerance=moving.silhouette_disparity_tolerance,
        min_pixels=moving.silhouette_min_pixels,
    )
    return leave, moving.silhouette_threshold
