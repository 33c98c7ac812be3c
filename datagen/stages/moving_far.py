"""Far evidence (``moving.far_frames``): small and far instances decided by per-instance depth sweeps over t-k .. t+k.

With t-1 and t+1 only, a far car or a pedestrian moves less than a pixel:
the cost volume's D_t is noise there (its steps are 0.7 px of disparity),
SGBM's D_t^S mixes the object with the background behind it, and the three
criteria of the paper say nothing reliable. This step decides those
instances on their own, with two depths each estimated once per instance
over all its pixels:

* the *stereo* inverse depth: the one inverse depth for all the instance's
  pixels whose warp of the right image fits them best (a fronto-parallel
  sweep, like the stereo cost volume restricted to the instance);
* the *temporal* inverse depth: the same sweep against every temporal frame
  t-k .. t+k the sequence has (``moving.far_frames: k``), the costs averaged
  over the frames, with the camera motion of the poses. k frames give k
  times the parallax of one.

A static object gives the same inverse depth both ways. An object moving
along the line of sight (oncoming, followed, overtaken cars: the hard far
cases) moves in the image exactly like a static object at another depth,
so its temporal inverse depth is off by ``v_object / (v_camera * Z)``; a
crossing object fits no static depth at all. The instance is *moving* when
``max(Z_temporal / Z_stereo, Z_stereo / Z_temporal) > moving.far_ratio_threshold``,
the paper's depth-ratio test on instance-level depths. A ratio, not an
inverse-depth difference: the signal of a mover is relative (a far
oncoming car at 80 m is off by as much as a near one at 20 m, in ratio),
and so is the sweeps' noise in the far range where they are used.

Which instances: those whose static-scene motion between t and t-1 / t+1
(at the stereo depth, the median over the instance's pixels) is below
``moving.far_min_flow`` pixels, i.e. too small for the per-pixel rule, and
whose stereo sweep has a clear minimum inside the range (an instance
narrower than ``moving.far_min_width`` pixels is not swept: it is left to
the per-pixel rule). Their decision replaces the pooled vote
(:func:`far_decisions`), or leaves
them undecided when a sweep has no clear minimum (the best cost must beat
the sweep's median by ``moving.far_min_margin``, relative) or their motion
is still below ``far_min_flow`` pixels at the farthest frame.

The per-pixel cost is the absolute difference of the high-passed grey
image (grey minus its 3 x 3 mean: insensitive to the per-frame exposure),
on the instance's pixels eroded by one pixel (its outline carries the
background). Projections are exact pinhole projections sampled bilinearly at
pixel centres (``align_corners=True``), not the cost volume's grid
normalisation of docs/design.md: nothing here feeds the network.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from datagen.stages.content_cache import ContentCache
from datagen.stages.silhouette import eroded_masks
from datagen.stages.types import Instances
from datagen.stages.views import KeyframeViews, unit_image
from datagen.threads import fixed_threads

HIGH_PASS_WINDOW = 3  # the grey image minus its 3 x 3 mean
EROSION = 1  # pixels removed from each outline (it carries the background)
OFF_GRID = 4.0  # a grid coordinate outside [-1, 1]: zero padding, outside share 0
FINE_SPAN = 2  # the fine sweep covers +-2 coarse steps around the coarse minimum
INSIDE_SHARE = 0.999
# The sweeps are many small tensor operations: one thread is fastest (and the result independent of workflow.threads).
SWEEP_THREADS = 1  # a bilinear sample counts when (nearly) all its weight is inside the frame
# The next keyframe's window t-k .. t+k is this one's shifted by one frame: keep its frames' high passes.
_HIGH_PASSED = ContentCache(capacity=24)


@dataclass(frozen=True)
class FarViews:
    """The frames t-k .. t+k of a keyframe beyond its temporal frames, for far evidence.

    Attributes:
        frame_ids: ids of the frames (t-2, t+2, ..., those the sequence has).
        frames: (H, W, 3) uint8 RGB of each, at the target size.
        poses: (4, 4) float32 camera-to-world of each.
    """

    frame_ids: tuple[int, ...] = ()
    frames: tuple[np.ndarray, ...] = ()
    poses: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        if not (len(self.frame_ids) == len(self.frames) == len(self.poses)):
            raise ValueError(f"{len(self.frame_ids)} frame ids, {len(self.frames)} frames and {len(self.poses)} poses")


@dataclass(frozen=True)
class FarEvidence:
    """Per-instance result of the far-evidence step (N instances).

    Attributes:
        stereo: (N,) float64 stereo inverse depth (1/m), NaN where the sweep has no clear minimum.
        temporal: (N,) float64 temporal inverse depth (1/m), NaN likewise.
        near_flow: (N,) float64 median static-scene motion (pixels) to t-1 / t+1 (the larger), NaN without stereo.
        far_flow: (N,) float64 the same to the farthest frame used.
        selected: (N,) bool, instances too small in motion for the per-pixel rule (decided here).
        decided: (N,) bool, selected instances with a decision (both sweeps clear, enough motion).
        moving: (N,) bool, decided instances that move.
    """

    stereo: np.ndarray
    temporal: np.ndarray
    near_flow: np.ndarray
    far_flow: np.ndarray
    selected: np.ndarray
    decided: np.ndarray
    moving: np.ndarray


def high_pass(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 -> (1, 1, H, W) float32 grey minus its 3 x 3 mean, in [0, 1] units (shared: do not edit)."""
    return _HIGH_PASSED.get(image, _high_pass)


def _high_pass(image: np.ndarray) -> torch.Tensor:
    grey = unit_image(image).mean(dim=1, keepdim=True)
    mean = F.avg_pool2d(grey, HIGH_PASS_WINDOW, stride=1, padding=HIGH_PASS_WINDOW // 2, count_include_pad=False)
    return grey - mean


def sampled_frames(images: Sequence[np.ndarray]) -> torch.Tensor:
    """(F, 2, H, W): each image high-passed, with a channel of ones (:func:`sweep_costs`)."""
    hp = torch.cat([high_pass(i) for i in images])
    return torch.cat([hp, torch.ones_like(hp)], dim=1)


def sweep_costs(
    reference: torch.Tensor,
    others: torch.Tensor,
    transforms: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    inverse_depths: np.ndarray,
    intrinsics: np.ndarray,
    owner: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Mean cost of every inverse-depth hypothesis for sets of keyframe pixels, over frames.

    Several instances are swept in one pass: ``owner`` gives each pixel's set.

    Args:
        reference: (1, 1, H, W) high-passed keyframe.
        others: (F, 2, H, W) high-passed frames, each with a channel of ones
            (its bilinear sample is the share of the sample inside the frame).
        transforms: (F, 4, 4) keyframe camera -> each frame's camera.
        xs: (P,) pixel x coordinates in the keyframe.
        ys: (P,) pixel y coordinates.
        inverse_depths: (D,) hypotheses shared by every set, or (N, D) per
            set, 1/m, positive.
        intrinsics: (4, 4) K, shared by every camera.
        owner: (P,) int, the set (0 .. N-1) of each pixel; None: one set.

    Returns:
        (N, D) float64 mean absolute difference per set over its pixel-frame
        pairs that land inside their frame (NaN where none does); (D,) when
        ``owner`` is None.
    """
    single = owner is None
    owner = np.zeros(len(xs), np.int64) if single else np.asarray(owner, np.int64)
    q_sets = np.asarray(inverse_depths, np.float64)
    n = int(owner.max()) + 1 if len(owner) else 0
    if q_sets.ndim == 1:
        q_sets = np.broadcast_to(q_sets, (n, len(q_sets)))
    h, w = reference.shape[-2:]
    k = np.asarray(intrinsics, np.float64)[:3, :3]
    rays = np.linalg.solve(k, np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64))  # (3, P)
    t = np.asarray(transforms, np.float64)  # (F, 4, 4)
    # K maps to grid_sample's [-1, 1] (align_corners=True) once the 1 is subtracted.
    grid_k = np.diag([2.0 / (w - 1), 2.0 / (h - 1), 1.0]) @ k
    # A point at inverse depth q, times q, is R r + t q: its projection is linear in q over linear in q.
    a = torch.from_numpy(grid_k @ t[:, :3, :3] @ rays).float()[:, None]  # (F, 1, 3, P)
    b = torch.from_numpy(grid_k @ t[:, :3, 3:]).float()[:, None]  # (F, 1, 3, 1)
    q = torch.from_numpy(q_sets[owner].T.astype(np.float32))[None]  # (1, D, P): each pixel its set's hypotheses
    z = a[:, :, 2] + b[:, :, 2] * q  # (F, D, P), z times q: positive in front of the camera
    gu = (a[:, :, 0] + b[:, :, 0] * q) / z - 1
    gv = (a[:, :, 1] + b[:, :, 1] * q) / z - 1
    gu = torch.where(z > 0, gu, torch.full_like(gu, OFF_GRID))  # behind the camera: outside
    sampled = F.grid_sample(others, torch.stack([gu, gv], dim=-1), mode="bilinear", align_corners=True)
    inside = sampled[:, 1] > INSIDE_SHARE  # (F, D, P)
    ref = reference[0, 0, torch.from_numpy(ys), torch.from_numpy(xs)]  # (P,)
    diff = (sampled[:, 0] - ref).abs_().mul_(inside).double().sum(dim=0)  # (D, P)
    hits = inside.sum(dim=0).double()  # (D, P)
    index = torch.from_numpy(owner)
    total = torch.zeros(diff.shape[0], n, dtype=torch.float64).index_add_(1, index, diff)
    count = torch.zeros(diff.shape[0], n, dtype=torch.float64).index_add_(1, index, hits)
    cost = torch.where(count > 0, total / count.clamp_min(1), torch.full_like(total, float("nan"))).T.numpy()
    return cost[0] if single else cost


def best_inverse_depth(cost: np.ndarray, inverse_depths: np.ndarray, min_margin: float) -> tuple[float, int]:
    """The hypothesis of least cost, refined by a parabola; NaN when the minimum is not clear.

    Clear: the least cost beats the median cost by at least ``min_margin``
    times the median (a flat sweep: no texture, or nothing fits).

    Returns:
        The inverse depth (1/m, NaN when not clear) and the index of the least cost (-1 when none).
    """
    if not np.isfinite(cost).any():
        return float("nan"), -1
    finite = np.where(np.isfinite(cost), cost, np.inf)
    i = int(np.argmin(finite))
    median = float(np.median(cost[np.isfinite(cost)]))
    if not median > 0 or (median - finite[i]) < min_margin * median:
        return float("nan"), i
    best = float(inverse_depths[i])
    if 0 < i < len(cost) - 1 and np.isfinite(finite[i - 1]) and np.isfinite(finite[i + 1]):
        a, b, c = finite[i - 1], finite[i], finite[i + 1]
        denom = a - 2 * b + c
        if denom > 0:
            offset = 0.5 * (a - c) / denom
            step = inverse_depths[i + 1] - inverse_depths[i]  # uniform steps
            best += float(np.clip(offset, -0.5, 0.5) * step)
    return best, i


def sweep(
    reference: torch.Tensor,
    others: torch.Tensor,
    transforms: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    intrinsics: np.ndarray,
    inverse_depth_range: tuple[float, float],
    steps: int,
    min_margin: float,
    ends_valid: bool = True,
    owner: Optional[np.ndarray] = None,
) -> np.ndarray:
    """The best inverse depth (1/m) of each pixel set: ``steps`` hypotheses, then as many again within +-2 steps.

    The margin test is taken on the coarse sweep (which spans the range); NaN
    when it fails, or when the coarse minimum is at an end of the range and
    ``ends_valid`` is False (for the stereo sweep: nothing there to tell apart).

    Returns:
        (N,) float64, one per set of ``owner`` (one set when None).
    """
    lo, hi = sorted(inverse_depth_range)
    coarse = np.linspace(lo, hi, steps)
    owner = np.zeros(len(xs), np.int64) if owner is None else owner
    costs = sweep_costs(reference, others, transforms, xs, ys, coarse, intrinsics, owner)
    step = coarse[1] - coarse[0]
    best = np.full(len(costs), np.nan)
    fine = np.repeat(coarse[None], len(costs), axis=0)
    for n, cost in enumerate(costs):
        value, i = best_inverse_depth(cost, coarse, min_margin)
        if np.isfinite(value) and (ends_valid or i not in (0, steps - 1)):
            best[n] = value
            fine[n] = np.linspace(max(coarse[i] - FINE_SPAN * step, lo), min(coarse[i] + FINE_SPAN * step, hi), steps)
    todo = np.isfinite(best)
    if todo.any():
        keep = todo[owner]
        renumber = np.cumsum(todo) - 1
        refined = sweep_costs(
            reference, others, transforms, xs[keep], ys[keep], fine[todo], intrinsics, renumber[owner[keep]]
        )
        for n, cost in zip(np.flatnonzero(todo), refined):
            value, _ = best_inverse_depth(cost, fine[n], 0.0)
            if np.isfinite(value):
                best[n] = value
    return best


def row_width(mask: np.ndarray) -> float:
    """Median width in pixels of the non-empty rows of an (H, W) bool mask (0 when empty)."""
    widths = np.count_nonzero(mask, axis=1)
    widths = widths[widths > 0]
    return float(np.median(widths)) if len(widths) else 0.0


def instance_pixels(masks: np.ndarray, min_pixels: int, max_pixels: int, min_width: float) -> dict:
    """The pixels a sweep uses per instance: ``{i: (xs, ys)}`` of each mask eroded by ``EROSION``.

    Instances with fewer than ``min_pixels`` eroded pixels or a median row
    width below ``min_width`` are left out; larger ones give an even subset of
    ``max_pixels`` (the sweep's cost is per pixel).

    Args:
        masks: (N, H, W) bool instance masks.
        min_pixels: eroded pixels an instance needs.
        max_pixels: pixels kept at most.
        min_width: median row width (pixels) of the eroded mask an instance needs.
    """
    inner = eroded_masks(masks, EROSION)
    pixels = {}
    for i in range(len(masks)):
        ys, xs = np.nonzero(inner[i])
        if len(xs) < min_pixels or row_width(inner[i]) < min_width:
            continue
        if len(xs) > max_pixels:
            keep = np.linspace(0, len(xs) - 1, max_pixels).round().astype(np.int64)
            ys, xs = ys[keep], xs[keep]
        pixels[i] = (xs, ys)
    return pixels


def static_flow(xs, ys, inverse_depth: float, intrinsics: np.ndarray, transform: np.ndarray) -> float:
    """Median image motion (pixels) of keyframe pixels at one inverse depth under a camera transform."""
    k = np.asarray(intrinsics, np.float64)[:3, :3]
    rays = np.linalg.solve(k, np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64))
    t = np.asarray(transform, np.float64)
    cam = t[:3, :3] @ rays / inverse_depth + t[:3, 3:4]
    if not (cam[2] > 0).all():
        return float("inf")
    u = k[0, 0] * cam[0] / cam[2] + k[0, 2]
    v = k[1, 1] * cam[1] / cam[2] + k[1, 2]
    return float(np.median(np.hypot(u - xs, v - ys)))


def relative(pose_frame: np.ndarray, pose_keyframe: np.ndarray) -> np.ndarray:
    """(4, 4) keyframe camera -> frame camera, ``inverse(pose_frame) @ pose_keyframe`` (float64)."""
    return np.linalg.inv(np.asarray(pose_frame, np.float64)) @ np.asarray(pose_keyframe, np.float64)


def far_evidence(
    views: KeyframeViews,
    far: FarViews,
    instances: Instances,
    *,
    inverse_depth_range: tuple[float, float],
    steps: int,
    min_flow: float,
    min_margin: float,
    min_pixels: int,
    max_pixels: int,
    min_width: float,
    threshold: float,
) -> FarEvidence:
    """The far-evidence step of one keyframe (module docstring).

    Args:
        views: keyframe, stereo frame and temporal frames t-1, t+1.
        far: the frames beyond them (t-2 .. t-k, t+2 .. t+k that exist).
        instances: the keyframe's N instances.
        inverse_depth_range: (far, near) hypotheses range, 1/m (the cost volume's).
        steps: hypotheses of each of the coarse and the fine sweep, uniform in inverse depth.
        min_flow: ``moving.far_min_flow`` (pixels).
        min_margin: ``moving.far_min_margin``.
        min_pixels: eroded instance pixels a sweep needs.
        max_pixels: pixels a sweep uses at most (an even subset of larger instances).
        min_width: ``moving.far_min_width``: the eroded mask's median row width
            (pixels) the stereo sweep needs (a sliver seen end-on has no
            extent along the stereo baseline and matches at many disparities).
        threshold: ``moving.far_ratio_threshold`` (> 1).
    """
    with fixed_threads(SWEEP_THREADS):
        return _far_evidence(
            views,
            far,
            instances,
            (inverse_depth_range, steps, min_margin),
            min_flow,
            min_pixels,
            max_pixels,
            min_width,
            threshold,
        )


def _far_evidence(views, far, instances, sweep_args, min_flow, min_pixels, max_pixels, min_width, threshold):
    """:func:`far_evidence` on the caller's threads; ``sweep_args`` = (range, steps, min_margin)."""
    n = len(instances)
    nan = np.full(n, np.nan)
    out = dict(stereo=nan.copy(), temporal=nan.copy(), near_flow=nan.copy(), far_flow=nan.copy())
    selected, decided, moving = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    if n:
        key = high_pass(views.keyframe)
        stereo_img = sampled_frames([views.stereo])
        stereo_t = relative(views.stereo_pose, views.pose)[None]
        near_t = [relative(p, views.pose) for p in views.frame_poses]
        frames = sampled_frames([*views.frames, *far.frames])
        frame_t = np.stack(near_t + [relative(p, views.pose) for p in far.poses])
        pixels = instance_pixels(instances.masks, min_pixels, max_pixels, min_width)
        swept = list(pixels)
        stereo = batched_sweep(key, stereo_img, stereo_t, pixels, swept, views.intrinsics, sweep_args, False)
        for i, value in zip(swept, stereo):
            out["stereo"][i] = value
            if not np.isfinite(value) or value <= 0:
                continue
            xs, ys = pixels[i]
            near = max(static_flow(xs, ys, value, views.intrinsics, t) for t in near_t)
            out["near_flow"][i] = near
            if near < min_flow:  # else the per-pixel rule resolves it
                selected[i] = True
                out["far_flow"][i] = max(static_flow(xs, ys, value, views.intrinsics, t) for t in frame_t)
        chosen = list(np.flatnonzero(selected))
        temporal = batched_sweep(key, frames, frame_t, pixels, chosen, views.intrinsics, sweep_args, True)
        for i, value in zip(chosen, temporal):
            out["temporal"][i] = value
            if out["far_flow"][i] < min_flow or not np.isfinite(value):
                continue
            decided[i] = True
            stereo_i = out["stereo"][i]
            moving[i] = max(value / stereo_i, stereo_i / value) > threshold
    return FarEvidence(**out, selected=selected, decided=decided, moving=moving)


def batched_sweep(
    reference: torch.Tensor,
    others: torch.Tensor,
    transforms: np.ndarray,
    pixels: dict,
    which: list,
    intrinsics: np.ndarray,
    sweep_args: tuple,
    ends_valid: bool,
) -> np.ndarray:
    """:func:`sweep` of the instances ``which`` (``pixels[i]`` = their (xs, ys)) in one pass; (len(which),)."""
    if not which:
        return np.zeros(0)
    xs = np.concatenate([pixels[i][0] for i in which])
    ys = np.concatenate([pixels[i][1] for i in which])
    owner = np.repeat(np.arange(len(which)), [len(pixels[i][0]) for i in which])
    return sweep(reference, others, transforms, xs, ys, intrinsics, *sweep_args, ends_valid, owner)


def far_decisions(
    moving: np.ndarray, evidence: np.ndarray, instances: Instances, far: FarEvidence
) -> tuple[np.ndarray, np.ndarray]:
    """The selected instances' pixels get the far decision (evidence only where decided).

    Args:
        moving: (H, W) bool moving map (pooled or per pixel).
        evidence: (H, W) bool evidence map.
        instances: the keyframe's instances (later ones win where masks overlap, as in pooling).
        far: :func:`far_evidence` of these instances.

    Returns:
        moving, evidence: (H, W) bool.
    """
    moving, evidence = moving.copy(), evidence.copy()
    for i in np.flatnonzero(far.selected):
        mask = instances.masks[i]
        moving[mask] = bool(far.moving[i])
        evidence[mask] = bool(far.decided[i])
    return moving, evidence
