"""SSIM plane-sweep cost volume of MonoRec (paper eq. 2-4).

For each non-keyframe t' and depth step d, the frame is warped into the
keyframe at the fronto-parallel depth ``depths[d]``; the photometric error is
``pe = clamp((1 - SSIM) / 2, 0, 1)`` (3x3 SSIM on images in [0, 1]), averaged
over a 3x3 window (zero padding) and over R, G, B with weights (5, 16, 11)/32.

* Validity: a border of ``patch_size // 2 + 1`` pixels is invalid, and a pixel
  of frame t' is valid only if its warp lands inside that frame's valid area at
  every depth step (the official ``grid_sample`` of the border mask, nonzero).
* Single-frame volume ``C_t' = (1 - 2 pe) * valid``.
* Weights ``w_t' = (1 - (sum_d exp(-alpha (pe - min_d pe)^2) - 1) / (D - 1)) * valid``
  and ``C = 1 - 2 sum_t' pe w_t' / sum_t' w_t'``, 0 where the weights sum to 0.

The computation is vectorised over batch, frames and depth steps; depth steps
are processed in chunks so the intermediate SSIM terms stay small.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Optional, Sequence

import torch
import torch.nn.functional as F

from monorec.geometry import relative_pose, sweep_coefficients, sweep_grid
from monorec.ssim import Buffers, box_sum3, reference_stats, ssim_against, ssim_input

CHANNEL_WEIGHTS = (5 / 32, 16 / 32, 11 / 32)
# Elements (batch x frames x depth steps x pixels) per chunk: 16 MB per
# single-channel intermediate, about 1 GB of scratch at batch 4, 256 x 512.
# Smaller chunks are up to 1.5x faster on an idle 2-core CPU (cache), but every
# chunk costs ~40 parallel kernel calls, and when other processes compete for
# the cores each call waits for a time slice: 4M elements keeps that count low.
CHUNK_ELEMENTS = 1 << 22


class PhotometricMeasure(enum.Enum):
    """Per-pixel error of the official ``use_ssim`` values."""

    L1 = 0  # use_ssim=False: |warped - keyframe|
    SSIM = 1  # use_ssim=True (default)
    SSIM_L1 = 2  # 0.85 * SSIM error + 0.15 * |warped - keyframe|
    L1_MEAN3 = 3  # any other value: 3x3 zero-padded mean of |warped - keyframe|

    @classmethod
    def from_use_ssim(cls, use_ssim: "bool | int | PhotometricMeasure") -> "PhotometricMeasure":
        """The error of an official ``use_ssim`` value (a :class:`PhotometricMeasure` is returned as is)."""
        if isinstance(use_ssim, cls):
            return use_ssim
        return {0: cls.L1, 1: cls.SSIM, 2: cls.SSIM_L1}.get(int(use_ssim), cls.L1_MEAN3)


@dataclass
class CostVolume:
    """A computed cost volume. D depth steps, F frames.

    Attributes:
        cost_volume: (B, D, H, W) multi-frame volume C in [-1, 1].
        single_frame_cvs: F tensors (B, D, H, W), the volumes C_t'.
        errors: (B, F, D, H, W) patch-averaged photometric error pe in [0, 1].
        valid: (B, F, 1, H, W) bool validity of each frame.
        weights: (B, F, 1, H, W) the weights w_t' (0 where invalid).
        depths: (D,) or (B, D) depths in metres; index 0 is the farthest.
    """

    cost_volume: torch.Tensor
    single_frame_cvs: list[torch.Tensor]
    errors: torch.Tensor
    valid: torch.Tensor
    weights: torch.Tensor
    depths: torch.Tensor


def cost_volume_depths(
    inv_depth_min_max: Sequence[float] = (0.33, 0.0025), steps: int = 32, device: torch.device | str | None = None
) -> torch.Tensor:
    """Depth steps uniform in inverse depth, farthest first.

    Args:
        inv_depth_min_max: ``(largest, smallest)`` inverse depth in 1/m, the
            official argument order (0.33 = 3.03 m, 0.0025 = 400 m).
        steps: Number of depth steps D.
        device: Where the tensor is created (default: torch's default device).

    Returns:
        (D,) float32 depths in metres: ``1 / linspace(0.0025, 0.33, D)`` by default.
    """
    return 1 / torch.linspace(inv_depth_min_max[1], inv_depth_min_max[0], steps, device=device)


def border_mask(height: int, width: int, radius: int, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """(H, W) mask, 1 inside and 0 on a border of ``radius`` pixels."""
    mask = torch.zeros(height, width, device=device, dtype=dtype)
    mask[radius : height - radius, radius : width - radius] = 1
    return mask


@torch.no_grad()
def compute_cost_volume(
    keyframe: torch.Tensor,
    keyframe_pose: torch.Tensor,
    keyframe_intrinsics: torch.Tensor,
    frames: Sequence[torch.Tensor] | torch.Tensor,
    poses: Sequence[torch.Tensor] | torch.Tensor,
    intrinsics: Sequence[torch.Tensor] | torch.Tensor,
    depths: torch.Tensor,
    *,
    alpha: float = 10.0,
    patch_size: int = 3,
    channel_weights: Sequence[float] | None = CHANNEL_WEIGHTS,
    error: "PhotometricMeasure | bool | int" = PhotometricMeasure.SSIM,
    sfcv_mult_mask: bool = True,
    chunk_elements: int = CHUNK_ELEMENTS,
) -> CostVolume:
    """Cost volume of a keyframe against F other frames.

    Args:
        keyframe: (B, C, H, W) image in [-0.5, 0.5] (network convention).
        keyframe_pose: (B, 4, 4) camera-to-world.
        keyframe_intrinsics: (B, 4, 4).
        frames: F tensors (B, C, H, W), or one (B, F, C, H, W), in [-0.5, 0.5].
        poses: F tensors (B, 4, 4) camera-to-world, or (B, F, 4, 4).
        intrinsics: F tensors (B, 4, 4), or (B, F, 4, 4).
        depths: (D,) or (B, D) depth steps in metres (:func:`cost_volume_depths`).
        alpha: Sharpness of the multi-frame weights (eq. 4).
        patch_size: Odd window size of the error average; the invalid border is
            ``patch_size // 2 + 1``.
        channel_weights: Weights of the C channels; None = uniform.
        error: Photometric error (the official ``use_ssim`` value or enum).
        sfcv_mult_mask: True (official default): C_t' is zeroed where the frame
            is invalid. False: zeroed per depth where the warped pixel is 0 in
            all channels and differs from the keyframe (official alternative).
        chunk_elements: Depth steps are processed in chunks of about this many
            (batch x frame x depth x pixel) elements; only affects memory/speed.

    Returns:
        :class:`CostVolume`. Computed without gradients, as the official model
        does (``torch.no_grad``); use :mod:`monorec.geometry` to warp with
        gradients.
    """
    frames, poses, intrinsics = (_stack(x) for x in (frames, poses, intrinsics))
    error = PhotometricMeasure.from_use_ssim(error)
    c, h, w = frames.shape[2:]
    weights_c = [float(x) for x in channel_weights] if channel_weights is not None else [1 / c] * c
    a, t = _projection_terms(keyframe_pose, keyframe_intrinsics, poses, intrinsics, h, w)
    frame_depths = depths if depths.dim() == 1 else depths.repeat_interleave(frames.shape[1], dim=0)
    # The border mask travels as an extra channel, so one grid_sample gives the
    # warped image and the official validity test (warped mask != 0) together.
    inner = border_mask(h, w, patch_size // 2 + 1, device=keyframe.device, dtype=frames.dtype)
    sweep = _sweep_errors(
        keyframe, frames, inner, a, t, frame_depths, error, weights_c, patch_size, sfcv_mult_mask, chunk_elements
    )
    errors, always_valid, pixel_valid, step = sweep
    valid = (always_valid & (inner > 0)).unsqueeze(2)
    return _combine(errors, valid, pixel_valid, alpha, depths, step)


def _projection_terms(
    keyframe_pose: torch.Tensor,
    keyframe_intrinsics: torch.Tensor,
    poses: torch.Tensor,
    intrinsics: torch.Tensor,
    h: int,
    w: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per (batch, frame) terms ``a``, ``t``: a keyframe pixel at depth d lands at ``d * a + t`` in the frame.

    Args:
        keyframe_pose: (B, 4, 4) camera-to-world.
        keyframe_intrinsics: (B, 4, 4), pixels.
        poses: (B, F, 4, 4) camera-to-world of the frames.
        intrinsics: (B, F, 4, 4).
        h: image height, pixels.
        w: image width, pixels.

    Returns:
        :func:`monorec.geometry.sweep_coefficients` of the B * F (keyframe, frame) pairs.
    """
    b, n_frames = poses.shape[:2]

    def flat(x: torch.Tensor) -> torch.Tensor:
        return x.reshape(b * n_frames, 4, 4)

    def per_frame(x: torch.Tensor) -> torch.Tensor:
        return flat(x.unsqueeze(1).expand(-1, n_frames, -1, -1))

    keyframe_to_frame = relative_pose(flat(poses), per_frame(keyframe_pose))
    return sweep_coefficients(per_frame(keyframe_intrinsics), flat(intrinsics), keyframe_to_frame, h, w)


def _sweep_errors(
    keyframe: torch.Tensor,
    frames: torch.Tensor,
    inner: torch.Tensor,
    a: torch.Tensor,
    t: torch.Tensor,
    frame_depths: torch.Tensor,
    error: PhotometricMeasure,
    weights_c: list[float],
    patch_size: int,
    sfcv_mult_mask: bool,
    chunk_elements: int,
) -> tuple[torch.Tensor, torch.Tensor, Optional[torch.Tensor], int]:
    """Warp every frame to every depth step, chunk by chunk, and take the patch-averaged error.

    Args:
        keyframe: (B, C, H, W) in [-0.5, 0.5].
        frames: (B, F, C, H, W) in [-0.5, 0.5].
        inner: (H, W) 1 inside the valid border, 0 on it.
        a: (B * F, 3, H * W) of :func:`_projection_terms`.
        t: (B * F, 3, 1) of :func:`_projection_terms`.
        frame_depths: (D,) or (B * F, D) depth steps, metres.
        error: the photometric measure.
        weights_c: one weight per channel.
        patch_size: as :func:`compute_cost_volume`.
        sfcv_mult_mask: as :func:`compute_cost_volume`.
        chunk_elements: as :func:`compute_cost_volume`.

    Returns:
        ``(errors (B, F, D, H, W), always_valid (B, F, H, W) bool, pixel_valid
        (B, F, D, H, W) bool or None, depth steps per chunk)``.
    """
    b, n_frames, c, h, w = frames.shape
    n_depths = frame_depths.shape[-1]
    device = keyframe.device
    sources = torch.cat([frames, inner.expand(b, n_frames, 1, h, w)], dim=2).reshape(b * n_frames, c + 1, h, w)
    # Broadcast layout of a chunk: (B, F, C, Dc, H, W).
    key = keyframe.reshape(b, 1, c, 1, h, w)
    ref = reference_stats(key + 0.5) if error in (PhotometricMeasure.SSIM, PhotometricMeasure.SSIM_L1) else None
    errors = keyframe.new_empty(b, n_frames, n_depths, h, w)
    always_valid = torch.ones(b, n_frames, h, w, dtype=torch.bool, device=device)
    pixel_valid = None if sfcv_mult_mask else torch.empty(b, n_frames, n_depths, h, w, dtype=torch.bool, device=device)
    buffers = Buffers()
    step = _chunk_steps(n_depths, chunk_elements // (b * n_frames * h * w))
    for d0 in range(0, n_depths, step):
        d1 = d0 + step
        grid = sweep_grid(a, t, frame_depths[..., d0:d1], h, w)
        warped = F.grid_sample(sources, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        warped = warped.reshape(b, n_frames, c + 1, step, h, w)
        # The warped border mask is >= 0, so "nonzero at every depth" is "min > 0".
        always_valid &= warped[:, :, c].amin(dim=2) > 0
        image = warped[:, :, :c]
        if pixel_valid is not None:
            pixel_valid[:, :, d0:d1] = (image != 0).any(dim=2) | (image == key).all(dim=2)
        pe = _pixel_error(image, key, ref, error, weights_c, buffers)
        _patch_mean(pe, patch_size, out=errors[:, :, d0:d1], scratch=buffers.get("patch", pe))
    return errors, always_valid, pixel_valid, step


def _chunk_steps(n_depths: int, target: int) -> int:
    """Largest divisor of ``n_depths`` not above ``target`` (at least 1): equal
    chunks let every chunk reuse the same buffers.
    """
    return max(s for s in range(1, max(1, min(target, n_depths)) + 1) if n_depths % s == 0)


def _combine(errors, valid, pixel_valid, alpha, depths, step) -> CostVolume:
    """Single-frame volumes, the eq. 4 weights and the weighted volume."""
    b, n_frames, n_depths, h, w = errors.shape
    single = errors.mul(-2).add_(1).mul_(valid if pixel_valid is None else pixel_valid)
    # sum_d exp(-alpha (pe - min_d pe)^2), chunked over d to bound temporaries.
    min_error = errors.amin(dim=2, keepdim=True)
    agreement = errors.new_zeros(b, n_frames, 1, h, w)
    scratch = errors.new_empty(b, n_frames, step, h, w)
    for d0 in range(0, n_depths, step):
        chunk = torch.sub(errors[:, :, d0 : d0 + step], min_error, out=scratch)
        agreement += chunk.square_().mul_(-alpha).exp_().sum(dim=2, keepdim=True)
    weights = agreement.sub_(1).div_(-(n_depths - 1)).add_(1).mul_(valid)
    weight_sum = weights.sum(dim=1)
    cost_volume = errors[:, 0] * weights[:, 0]
    for f in range(1, n_frames):
        cost_volume.addcmul_(errors[:, f], weights[:, f])
    has_weight = weight_sum != 0
    # Where no frame has weight the weighted sum is 0 too; the final mask zeroes it.
    cost_volume.div_(torch.where(has_weight, weight_sum, 1)).mul_(-2).add_(1).mul_(has_weight)
    return CostVolume(cost_volume, list(single.unbind(1)), errors, valid, weights, depths)


def _pixel_error(image, key, ref, error: PhotometricMeasure, weights: list[float], buffers: Buffers) -> torch.Tensor:
    """Channel-weighted error (B, F, Dc, H, W) of warped images (B, F, C, Dc, H, W).

    Every error is linear in its per-channel terms, so the weighted channel sum
    is taken before the remaining per-pixel arithmetic (a third of the data).
    The result lives in ``buffers``.
    """
    if error in (PhotometricMeasure.SSIM, PhotometricMeasure.SSIM_L1):
        x = torch.add(image, 0.5, out=ssim_input(buffers, image.shape, image))
        ssim = ssim_against(x, ref, buffers)
        # sum_c w_c (1 - s_c) / 2 = sum_c (-w_c / 2) s_c + sum_c w_c / 2
        pe = _weighted_channel_sum(ssim, [-0.5 * w for w in weights], buffers).add_(0.5 * sum(weights))
        if error is PhotometricMeasure.SSIM:
            return pe
        l1 = torch.sub(image, key, out=buffers.get("x", image)).abs_()
        return pe.mul_(0.85).add_(_weighted_channel_sum(l1, weights, buffers, "l1"), alpha=0.15)
    l1 = _weighted_channel_sum(torch.sub(image, key, out=buffers.get("x", image)).abs_(), weights, buffers)
    if error is PhotometricMeasure.L1:
        return l1
    return box_sum3(l1, False, buffers.get("l1", l1), buffers.get("l1_scratch", l1)).div_(9)


def _weighted_channel_sum(
    x: torch.Tensor, weights: list[float], buffers: Buffers, name: str = "weighted"
) -> torch.Tensor:
    """sum_c weights[c] * x[:, :, c] for x (B, F, C, ...)."""
    out = torch.mul(x[:, :, 0], weights[0], out=buffers.get(name, x[:, :, 0]))
    for i in range(1, len(weights)):
        out.add_(x[:, :, i], alpha=weights[i])
    return out


def _patch_mean(x: torch.Tensor, patch_size: int, out: torch.Tensor, scratch: torch.Tensor) -> torch.Tensor:
    """Zero-padded ``patch_size``^2 mean over the last two dimensions, into ``out``."""
    if patch_size == 3:
        return box_sum3(x, False, out, scratch).div_(9)
    shape = x.shape
    pooled = F.avg_pool2d(
        x.reshape(-1, 1, *shape[-2:]), patch_size, stride=1, padding=patch_size // 2, count_include_pad=True
    )
    return out.copy_(pooled.reshape(shape))


def _stack(x: Sequence[torch.Tensor] | torch.Tensor) -> torch.Tensor:
    return x if isinstance(x, torch.Tensor) else torch.stack(list(x), dim=1)


def select_frames(sample: dict, use_mono: bool = True, use_stereo: bool = False) -> tuple[list, list, list]:
    """Frames, poses and intrinsics of a sample dict, in the official order.

    Temporal frames (``frames``, ``poses``, ``intrinsics``) first when
    ``use_mono``, then the stereo frame (``stereoframe``, ``stereoframe_pose``,
    ``stereoframe_intrinsics``) when ``use_stereo``.
    """
    frames, poses, intrinsics = [], [], []
    if use_mono:
        frames += list(sample["frames"])
        poses += list(sample["poses"])
        intrinsics += list(sample["intrinsics"])
    if use_stereo:
        frames.append(sample["stereoframe"])
        poses.append(sample["stereoframe_pose"])
        intrinsics.append(sample["stereoframe_intrinsics"])
    if not frames:
        raise ValueError("a cost volume needs use_mono or use_stereo")
    return frames, poses, intrinsics


class CostVolumeModule(torch.nn.Module):
    """The official ``CostVolumeModule`` options around :func:`compute_cost_volume`.

    Has no parameters; it only holds the settings.
    """

    def __init__(
        self,
        use_mono: bool = True,
        use_stereo: bool = False,
        use_ssim: "bool | int" = True,
        patch_size: int = 3,
        channel_weights: Sequence[float] | None = CHANNEL_WEIGHTS,
        alpha: float = 10.0,
        sfcv_mult_mask: bool = True,
    ) -> None:
        super().__init__()
        self.use_mono, self.use_stereo = use_mono, use_stereo
        self.error = PhotometricMeasure.from_use_ssim(use_ssim)
        self.patch_size, self.channel_weights, self.alpha = patch_size, channel_weights, alpha
        self.sfcv_mult_mask = sfcv_mult_mask

    def forward(
        self, sample: dict, depths: torch.Tensor, use_mono: bool | None = None, use_stereo: bool | None = None
    ) -> CostVolume:
        """Cost volume of ``sample`` (official keys) at ``depths`` (D,) or (B, D).

        ``use_mono`` / ``use_stereo`` override the module's setting for one call
        (e.g. the stereo volume C^S of a mono model).
        """
        frames, poses, intrinsics = select_frames(
            sample,
            self.use_mono if use_mono is None else use_mono,
            self.use_stereo if use_stereo is None else use_stereo,
        )
        return compute_cost_volume(
            sample["keyframe"],
            sample["keyframe_pose"],
            sample["keyframe_intrinsics"],
            frames,
            poses,
            intrinsics,
            depths,
            alpha=self.alpha,
            patch_size=self.patch_size,
            channel_weights=self.channel_weights,
            error=self.error,
            sfcv_mult_mask=self.sfcv_mult_mask,
        )
