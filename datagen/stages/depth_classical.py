"""Depth stage, ``classical`` backend (no weights): D_t from the cost volume, D_t^S from stereo.

* **D_t** (temporal): the SSIM plane-sweep cost volume of the keyframe against
  its temporal frames, the network's volume (paper eq. 2-4) computed with
  OpenCV on the CPU (:mod:`datagen.stages.plane_sweep`). Its best depth step
  per pixel, refined below the step by a parabola through the best step and
  its two neighbours (the steps are uniform in inverse depth, so the parabola
  lives in inverse depth; :mod:`datagen.stages.sweep_depth`). Two ways to
  combine the frames (``depth.classical.temporal_cost``): ``weighted`` is the
  paper's multi-frame volume C (eq. 4); ``min`` takes, per depth step, the
  smallest error over the frames (robust to a pixel being occluded in one of
  them, as a passing car does to a parked one).
* **D_t^S** (static): OpenCV's semi-global matcher on the rectified pair
  (``depth.classical.stereo: sgbm``) or the best step of the stereo cost
  volume (``cost_volume``).

Invalid pixels are flagged, never silently zero: D_t is invalid where no
temporal frame sees the pixel (the volume's validity) or where the volume is
flat (the best step beats the volume's mean by no more than
``depth.classical.min_cost_margin``: textureless surfaces, sky); D_t^S from
SGBM is invalid where the matcher or its left-right check gives no disparity
and where the match would fall outside the right image.

The backend runs on the CPU whatever the run's device (OpenCV); with
``workflow.threads`` above 1 the frames' sweeps and SGBM run side by side in
threads (the results do not depend on the thread count).

NOTE: both depths are clamped to the cost volume's depth range (3.03 m to
400 m by default). D_t cannot leave it, and a static surface nearer than the
range would otherwise show a depth ratio D_t^S / D_t < 1 that is only the
range's edge.
"""

from __future__ import annotations

import functools
import math
import threading
from concurrent.futures import Executor, ThreadPoolExecutor
from typing import TYPE_CHECKING, Sequence, Union

import cv2
import numpy as np

from datagen.config import ClassicalDepthConfig, SGBMConfig
from datagen.stages.plane_sweep import SweepScores, plane_homographies, ssim_sweep
from datagen.stages.sweep_depth import aggregated_volume, best_step
from datagen.stages.types import DepthMaps
from datagen.stages.views import UINT8_MAX, KeyframeViews
from monorec import CostVolumeConfig

if TYPE_CHECKING:
    import torch

SGBM_DISPARITY_SCALE = 16.0  # OpenCV returns fixed-point disparities * 16
DISPARITY_MULTIPLE = 16  # numDisparities must be a multiple of this
SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}
Device = Union[str, "torch.device"]  # ignored: the backend is OpenCV on the CPU (no torch import)
_SCORES = threading.local()  # per thread: the scores arrays of its last sweeps by shape (scores_buffer)
KEPT_SWEEPS = 2  # shapes kept per thread: D_t's sweep and the stereo cost volume's


# ------------------------------------------------------------ cost volumes


def sweep_depths(cost_volume: CostVolumeConfig) -> np.ndarray:
    """(D,) float64 depth steps in metres, uniform in inverse depth, farthest first (the network's)."""
    near, far = cost_volume.inv_depth_min_max
    return 1 / np.linspace(far, near, cost_volume.depth_steps, dtype=np.float32).astype(np.float64)


def scores_buffer(shape: tuple[int, ...]) -> np.ndarray:
    """A float32 array of ``shape`` for a sweep's scores: the same one for every call of this thread and shape.

    A keyframe's scores (2 frames x 32 steps at 256 x 512: 33.5 MB) are above
    glibc's largest mmap threshold (32 MiB), so a new array is mapped and
    page-faulted in again for every keyframe, which costs several times the
    ``fill`` of a reused one. The depth stage reads its sweeps before the
    next one; its callers keep nothing of them.
    """
    if not hasattr(_SCORES, "arrays"):
        _SCORES.arrays = {}
    shape = tuple(shape)
    if shape not in _SCORES.arrays:
        _SCORES.arrays = {shape: np.empty(shape, np.float32), **_SCORES.arrays}  # the temporal and stereo sweeps
        _SCORES.arrays = dict(list(_SCORES.arrays.items())[:KEPT_SWEEPS])
    return _SCORES.arrays[shape]


def sweep_frames(
    views: KeyframeViews,
    frames: Sequence[np.ndarray],
    poses: Sequence[np.ndarray],
    cost_volume: CostVolumeConfig,
    executor: Executor | None = None,
    reuse: bool = False,
) -> SweepScores:
    """Plane-sweep scores of the keyframe against ``frames`` (poses camera-to-world), the cost volume's steps.

    Args:
        views: the keyframe (uint8 RGB), its camera-to-world pose and intrinsics (pixels).
        frames: F images (H, W, 3) uint8 RGB.
        poses: their F camera-to-world poses (4, 4).
        cost_volume: the ``cost_volume`` section (steps, range, patch size).
        executor: runs the sweep's strips side by side (same result); None = in this thread.
        reuse: write the scores into this thread's :func:`scores_buffer` (the
            next reusing sweep of the thread overwrites them).

    Returns:
        :class:`SweepScores`: scores (F, D, H, W), higher is better; valid (F, H, W) bool.
    """
    depths = sweep_depths(cost_volume)
    planes = [plane_homographies(views.intrinsics, views.pose, p, depths, views.hw) for p in poses]
    out = scores_buffer((len(frames), len(depths), *views.hw)) if reuse else None
    radius = cost_volume.patch_size // 2 + 1
    return ssim_sweep(views.keyframe, frames, planes, radius=radius, executor=executor, out=out)


def sweep_volume_depth(
    views: KeyframeViews,
    sweep: SweepScores,
    cost_volume: CostVolumeConfig,
    classical: ClassicalDepthConfig,
    combine: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W) float32 metres and validity (H, W) bool of the best step of combined sweep scores."""
    guide = None
    if classical.aggregation == "guided":
        guide = views.keyframe.astype(np.float32).mean(axis=2) / np.float32(UINT8_MAX)
    volume = aggregated_volume(
        sweep,
        combine,
        cost_volume.alpha,
        classical.aggregation,
        classical.aggregation_window,
        guide,
        classical.guided_eps,
    )
    depth, ok = best_step(
        volume, cost_volume.inv_depth_min_max, subpixel=classical.subpixel, min_margin=classical.min_cost_margin
    )
    return clamped(depth, ok, cost_volume)


def temporal_depth(
    views: KeyframeViews,
    cost_volume: CostVolumeConfig,
    classical: ClassicalDepthConfig,
    executor: Executor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """D_t: (H, W) float32 metres and (H, W) bool validity, from the temporal frames.

    ``executor`` runs the sweep's strips side by side (same result).
    """
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: D_t needs at least one temporal frame")
    sweep = sweep_frames(views, views.frames, views.frame_poses, cost_volume, executor, reuse=True)
    return sweep_volume_depth(views, sweep, cost_volume, classical, classical.temporal_cost)


def stereo_cost_volume_depth(
    views: KeyframeViews,
    cost_volume: CostVolumeConfig,
    classical: ClassicalDepthConfig,
    executor: Executor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """D_t^S from the stereo cost volume C^S (single frame, so ``weighted`` = plain)."""
    sweep = sweep_frames(views, [views.stereo], [views.stereo_pose], cost_volume, executor, reuse=True)
    return sweep_volume_depth(views, sweep, cost_volume, classical, "weighted")


def clamped(depth: np.ndarray, valid: np.ndarray, cost_volume: CostVolumeConfig) -> tuple[np.ndarray, np.ndarray]:
    """Depth clamped to the cost volume's range (float32 metres) and the validity."""
    near, far = cost_volume.inv_depth_min_max
    return np.clip(depth, 1.0 / near, 1.0 / far).astype(np.float32), valid


# ------------------------------------------------------------------- SGBM


def sgbm_disparity_range(sgbm: SGBMConfig, fx: float, baseline: float, inv_depth_near: float) -> int:
    """NumDisparities to use: the config's, raised to cover the nearest depth when asked.

    Args:
        sgbm: the ``depth.classical.sgbm`` section.
        fx: focal length in pixels of the target size.
        baseline: metres.
        inv_depth_near: nearest inverse depth of the cost volume (1/m).

    Returns:
        A multiple of 16 pixels.
    """
    needed = fx * baseline * inv_depth_near
    count = sgbm.num_disparities
    if sgbm.cover_depth_range and needed >= count:
        # The largest disparity searched is count - 1.
        count = int(math.ceil((needed + 1) / DISPARITY_MULTIPLE) * DISPARITY_MULTIPLE)
    return count


def sgbm_disparity(left: np.ndarray, right: np.ndarray, sgbm: SGBMConfig, num_disparities: int) -> np.ndarray:
    """Left-image disparity of a rectified pair with OpenCV's StereoSGBM.

    Args:
        left: (H, W, 3) uint8 RGB left image.
        right: (H, W, 3) uint8 RGB right image.
        sgbm: matcher settings.
        num_disparities: search range (multiple of 16), pixels.

    Returns:
        (H, W) float32 disparity in pixels; negative where OpenCV found none
        (including its left-right consistency check, ``disp12_max_diff``).
    """
    channels = left.shape[2]
    area = sgbm.block_size * sgbm.block_size
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num_disparities,
        blockSize=sgbm.block_size,
        P1=sgbm.p1 * channels * area,
        P2=sgbm.p2 * channels * area,
        disp12MaxDiff=sgbm.disp12_max_diff,
        uniquenessRatio=sgbm.uniqueness_ratio,
        speckleWindowSize=sgbm.speckle_window_size,
        speckleRange=sgbm.speckle_range,
        mode=SGBM_MODES[sgbm.mode],
    )
    pad = num_disparities if sgbm.pad_left else 0
    # OpenCV leaves the leftmost numDisparities columns without a disparity;
    # padding both images moves that band off the image.
    lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = matcher.compute(np.ascontiguousarray(lp[..., ::-1]), np.ascontiguousarray(rp[..., ::-1]))
    return raw[:, pad:].astype(np.float32) / SGBM_DISPARITY_SCALE


def sgbm_depth(views: KeyframeViews, cost_volume: CostVolumeConfig, sgbm: SGBMConfig) -> tuple[np.ndarray, np.ndarray]:
    """D_t^S from SGBM: (H, W) float32 metres and (H, W) bool validity."""
    near, far = cost_volume.inv_depth_min_max
    count = sgbm_disparity_range(sgbm, views.fx, views.baseline, near)
    disparity = sgbm_disparity(views.keyframe, views.stereo, sgbm, count)
    columns = np.arange(disparity.shape[1], dtype=np.float32)[None, :]
    # A match left of the right image's first column is not a match (the
    # padded band), whatever OpenCV says.
    valid = (disparity > 0) & (columns - disparity >= 0)
    depth = np.where(valid, views.fx * views.baseline / np.where(valid, disparity, 1.0), 0.0)
    depth = np.clip(depth, 1.0 / near, 1.0 / far).astype(np.float32)
    return depth, valid


# ------------------------------------------------------------------ stage


def classical_depth(
    views: KeyframeViews,
    cost_volume: CostVolumeConfig,
    classical: ClassicalDepthConfig,
    device: Device = "cpu",
    threads: int | None = None,
) -> DepthMaps:
    """The depth stage, classical backend: D_t and D_t^S of one keyframe.

    Args:
        views: keyframe, temporal frames (at least one) and stereo frame.
        cost_volume: the ``cost_volume`` section.
        classical: the ``depth.classical`` section.
        device: ignored: the classical backend runs on the CPU (OpenCV).
        threads: CPU threads; None = OpenCV's thread count, which a stage
            task sets to ``workflow.threads`` (datagen/threads.py). With more
            than one, D_t^S and the strips of the temporal sweep run side by
            side; the result is the same.

    Returns:
        :class:`DepthMaps` in metres with validity maps.
    """
    del device
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: D_t needs at least one temporal frame")
    if classical.stereo == "sgbm":
        static_job = functools.partial(sgbm_depth, views, cost_volume, classical.sgbm)
    elif classical.stereo == "cost_volume":
        static_job = functools.partial(stereo_cost_volume_depth, views, cost_volume, classical)
    else:
        raise ValueError(f"unknown depth.classical.stereo {classical.stereo!r}")
    threads = cv2.getNumThreads() if threads is None else threads
    if threads <= 1:
        temporal, temporal_valid = temporal_depth(views, cost_volume, classical)
        static, static_valid = static_job()
    else:
        # D_t^S first: the sweep's strips keep the other threads busy while it runs.
        with ThreadPoolExecutor(max_workers=threads) as pool:
            static_future = pool.submit(static_job)
            temporal, temporal_valid = temporal_depth(views, cost_volume, classical, pool)
            static, static_valid = static_future.result()
    return DepthMaps(temporal, temporal_valid, static, static_valid)
