"""The training-step code of f473c1c that later commits made faster, pinned as it was there.

The reference of tests/monorec/test_train_step_gradients.py: the DepthModule
and MaskModule forward passes (default memory layout, activations out of
place, ``amax`` over the frames), the loss SSIM and photometric error through
autograd, ``warp_frame`` recomputing the rays and the projection at every
call, and the three stage losses that use them (the depth refinement warping
the stereo frame once per region). What f473c1c shares with today's code
(convolution modules, cost volume, ResNet, masked means, smoothness, BCE,
the stages' forward passes) is imported.
"""

from __future__ import annotations

import contextlib
from functools import partial
from typing import Iterator, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from monorec.geometry import INSIDE_TOLERANCE, backproject, normalize_pixels, project, relative_pose
from monorec.layers import LEAKY_SLOPE, ConvReLU, ConvReLU2, Refine
from monorec.losses.image_error import CENTRE, CORNER, EDGE, SsimReference
from monorec.losses.mask import mask_loss
from monorec.losses.photometric import IMAGE_SHIFT, INSIDE, View, stereo_view, temporal_views
from monorec.losses.smoothness import edge_aware_smoothness, smoothness_map
from monorec.losses.sparse import masked_mean, sparse_depth_errors, sparse_depth_loss
from monorec.losses.stages import _add, _beta, _self_views, ignore_mask, upsample
from monorec.ssim import C1, C2

# ----------------------------------------------------------------- the modules' forward passes


def _run(module: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``module(x)`` with f473c1c's activations (out of place)."""
    if isinstance(module, nn.Sequential):
        for part in module:
            x = _run(part, x)
        return x
    if isinstance(module, ConvReLU):
        return F.leaky_relu(module.conv(x), LEAKY_SLOPE)
    if isinstance(module, ConvReLU2):
        return F.leaky_relu(module.conv_x(F.leaky_relu(module.conv_y(x), LEAKY_SLOPE)), LEAKY_SLOPE)
    if isinstance(module, Refine):
        return F.leaky_relu(module.conv2d_t(x), LEAKY_SLOPE)[..., 1:-1, 1:-1]
    if isinstance(module, nn.LeakyReLU):
        return F.leaky_relu(x, module.negative_slope)
    return module(x)


def depth_forward(self, cost_volume, keyframe, image_features, **_) -> list[torch.Tensor]:
    """f473c1c's ``DepthModule.forward``."""
    x = torch.cat([cost_volume, keyframe], dim=1)
    skips = []
    for block in self.enc:
        x = _run(block, x)
        skips.append(x)
    p = []
    x = _run(self.dec[0], skips[4])
    p.append(torch.tanh(self.predictors[0](x)).abs())
    for i in (1, 2, 3):
        x = _run(self.dec[i], torch.cat([skips[4 - i], image_features[3 - i], x], dim=1))
        if i < 3:
            p.append(torch.tanh(self.predictors[i](x)).abs())
    x = _run(self.dec[4], torch.cat([skips[0], x], dim=1))
    p.append(torch.tanh(self.predictors[3](x)).abs())
    return p[::-1]


def mask_forward(self, single_frame_cvs, image_features, **_) -> torch.Tensor:
    """f473c1c's ``MaskModule.forward``."""
    cvs = single_frame_cvs if isinstance(single_frame_cvs, torch.Tensor) else torch.stack(list(single_frame_cvs))
    n_frames, b = cvs.shape[:2]
    if not self.use_cv:
        cvs = torch.zeros_like(cvs)
    if not self.use_features:
        image_features = [torch.zeros_like(f) for f in image_features]
    x = cvs.flatten(0, 1)
    skips = []
    for block in self.enc:
        x = _run(block, x)
        pooled = x.unflatten(0, (n_frames, b)).amax(dim=0)
        skips.append(F.dropout(pooled, training=self.training))
    x = self.dec[0][0](torch.cat([skips[4], image_features[3]], dim=1))
    x = _run(self.dec[0][1:], torch.cat([skips[3], image_features[2], x], dim=1))
    for i in (1, 2, 3):
        x = self.dec[i][0](x)
        parts = [skips[3 - i], image_features[2 - i], x] if i < 3 else [skips[0], x]
        x = _run(self.dec[i][1:], torch.cat(parts, dim=1))
    return self.classifier(x)


@contextlib.contextmanager
def pinned_modules(model: nn.Module) -> Iterator[None]:
    """Within: the model's DepthModule and MaskModule (those it has) run f473c1c's forward passes."""
    patched = []
    for name, forward in (("depth_module", depth_forward), ("att_module", mask_forward)):
        module = getattr(model, name, None)
        if module is not None:
            module.forward = partial(forward, module)
            patched.append(module)
    try:
        yield
    finally:
        for module in patched:
            del module.forward


# ----------------------------------------------------------------- the photometric error and the warp


def window_mean(t: torch.Tensor) -> torch.Tensor:
    p = F.pad(t, (1, 1, 1, 1))
    horizontal = p[..., :, :-2] + p[..., :, 2:]
    middle = p[..., :, 1:-1]
    return (
        CENTRE * middle[..., 1:-1, :]
        + EDGE * (horizontal[..., 1:-1, :] + middle[..., :-2, :] + middle[..., 2:, :])
        + CORNER * (horizontal[..., :-2, :] + horizontal[..., 2:, :])
    )


def ssim_reference(y: torch.Tensor) -> SsimReference:
    mu = window_mean(y)
    return SsimReference(y, mu, window_mean(y * y) - mu * mu)


def ssim_error_against(x: torch.Tensor, ref: SsimReference) -> torch.Tensor:
    mu_x, xx, xy = window_mean(torch.stack(torch.broadcast_tensors(x, x * x, x * ref.y))).unbind(0)
    sigma_x = xx - mu_x * mu_x
    sigma_xy = xy - mu_x * ref.mu
    ssim = ((2 * mu_x * ref.mu + C1) * (2 * sigma_xy + C2)) / (
        (mu_x * mu_x + ref.mu * ref.mu + C1) * (sigma_x + ref.sigma + C2)
    )
    return (1 - ssim).clamp(0, 1) / 2


def photometric_error_against(x: torch.Tensor, ref: SsimReference, ssim_weight: float) -> torch.Tensor:
    ssim = ssim_error_against(x, ref).mean(-3, keepdim=True)
    l1 = (x - ref.y).abs().mean(-3, keepdim=True)
    return ssim_weight * ssim + (1 - ssim_weight) * l1


def warp_frame(frame, depth, keyframe_pose, frame_pose, keyframe_intrinsics, frame_intrinsics):
    b, _, h, w = depth.shape
    hf, wf = frame.shape[-2:]
    points = backproject(depth, keyframe_intrinsics)
    pixels, z = project(points, frame_intrinsics, relative_pose(frame_pose, keyframe_pose))
    pixels = pixels.transpose(1, 2).reshape(b, h, w, 2)
    warped = F.grid_sample(
        frame, normalize_pixels(pixels, hf, wf), mode="bilinear", padding_mode="zeros", align_corners=False
    )
    u, v = pixels[..., 0], pixels[..., 1]
    tol = INSIDE_TOLERANCE
    inside = (u >= -tol) & (u <= wf - 1 + tol) & (v >= -tol) & (v <= hf - 1 + tol)
    valid = inside & (z.reshape(b, h, w) > 0) & (depth[:, 0] > 0)
    return warped, valid.unsqueeze(1)


class Reprojection:
    """f473c1c's ``monorec.losses.photometric.Reprojection``."""

    def __init__(self, sample: dict, views: Sequence[View], *, ssim_weight: float, automask: bool, border: int = 0):
        keyframe = sample["keyframe"] + IMAGE_SHIFT
        b, _, h, w = keyframe.shape
        self.shape, self.v, self.border, self.ssim_weight = (b, h, w), len(views), border, ssim_weight
        images = torch.cat([view.image for view in views]) + IMAGE_SHIFT
        if border > 0:
            inner = images.new_zeros(1, 1, h, w)
            inner[..., border : h - border, border : w - border] = 1
            images = torch.cat([images, inner.expand(images.shape[0], -1, -1, -1)], 1)
        self.images = images
        self.keyframe_pose = sample["keyframe_pose"].repeat(self.v, 1, 1)
        self.keyframe_intrinsics = sample["keyframe_intrinsics"].repeat(self.v, 1, 1)
        self.poses = torch.cat([view.pose for view in views])
        self.intrinsics = torch.cat([view.intrinsics for view in views])
        self.reference = ssim_reference(keyframe)
        self.identity = None
        if automask:
            with torch.no_grad():
                unwarped = images[:, :3].reshape(self.v, b, 3, h, w)
                self.identity = photometric_error_against(unwarped, self.reference, ssim_weight)

    def errors(self, inv_depth: torch.Tensor) -> torch.Tensor:
        b, h, w = self.shape
        warped, valid = warp_frame(
            self.images,
            (1 / inv_depth).repeat(self.v, 1, 1, 1),
            self.keyframe_pose,
            self.poses,
            self.keyframe_intrinsics,
            self.intrinsics,
        )
        if self.border > 0:
            valid = valid & (warped[:, 3:] > INSIDE)
        warped, valid = warped[:, :3].reshape(self.v, b, 3, h, w), valid.reshape(self.v, b, 1, h, w)
        errors = photometric_error_against(warped, self.reference, self.ssim_weight)
        if self.identity is not None:
            valid = valid & ~(self.identity < errors)
        errors = torch.where(valid, errors, torch.full_like(errors, float("inf")))
        return errors.reshape(self.v, b, h, w).transpose(0, 1)

    def min_error(self, inv_depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        error = self.errors(inv_depth).min(1, keepdim=True).values
        valid = torch.isfinite(error)
        return torch.where(valid, error, torch.zeros_like(error)), valid


# ----------------------------------------------------------------- the stage losses


def depth_bootstrap_loss(inv_depths, sample, target, w) -> dict:
    size, terms = target.shape[-2:], {}
    views = Reprojection(sample, _self_views(sample, w), ssim_weight=w.ssim_weight, automask=w.automask)
    total = target.new_zeros(())
    for s, pred in enumerate(inv_depths):
        d = upsample(pred.float(), size, w.upsample)
        photo = masked_mean(*views.min_error(d))
        sparse = sparse_depth_loss(d, target)
        smooth = edge_aware_smoothness(d, sample["keyframe"])
        total = total + photo + w.sparse_weight * sparse + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, smoothness=smooth)
    terms["loss"] = total
    return terms


def mask_refinement_loss(temporal, static, mask, sample, target, w, moving_pixel_ratio) -> dict:
    size, terms = target.shape[-2:], {}
    m = mask.float()
    temporal_frames = Reprojection(sample, temporal_views(sample), ssim_weight=w.ssim_weight, automask=False)
    stereo = Reprojection(
        sample, [stereo_view(sample)], ssim_weight=w.ssim_weight, automask=False, border=w.stereo_border
    )
    total = target.new_zeros(())
    for s, (pred_t, pred_s) in enumerate(zip(temporal, static)):
        d_t = upsample(pred_t.detach().float(), size, w.upsample)
        d_s = upsample(pred_s.detach().float(), size, w.upsample)
        e_t, v_t = temporal_frames.min_error(d_t)
        e_s, v_s = stereo.min_error(d_s)
        photo_map = e_t * torch.maximum(1 - m, (~v_s).float()) + e_s * torch.maximum(m, (~v_t).float())
        photo = masked_mean(photo_map, v_t | v_s)
        err_t, known = sparse_depth_errors(d_t, target)
        err_s, _ = sparse_depth_errors(d_s, target)
        sparse = masked_mean(err_t * (1 - m), known) + masked_mean(err_s * m, known)
        keyframe = sample["keyframe"]
        smooth = (smoothness_map(d_t, keyframe) * (1 - m) + smoothness_map(d_s, keyframe) * m).mean()
        total = total + photo + w.sparse_weight * sparse + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, smoothness=smooth)
    bce = mask_loss(mask, sample["mvobj_mask"], moving_pixel_ratio, ignore_mask(sample, "mvobj_ignore", w))
    terms["mask_bce"] = bce.detach()
    terms["loss"] = total + w.mask_weight * bce
    return terms


def depth_refinement_loss(inv_depths, static, mask, sample, target, w) -> dict:
    size, terms = target.shape[-2:], {}
    moving = mask.detach().float() > w.mask_threshold
    r = moving.float().mean()
    outside = Reprojection(sample, _self_views(sample, w), ssim_weight=w.ssim_weight, automask=w.automask)
    inside = Reprojection(
        sample, [stereo_view(sample)], ssim_weight=w.ssim_weight, automask=False, border=w.stereo_border
    )
    total = target.new_zeros(())
    for s, (pred, prior) in enumerate(zip(inv_depths, static)):
        d = upsample(pred.float(), size, w.upsample)
        d_s = upsample(prior.detach().float(), size, w.upsample)
        e_out, v_out = outside.min_error(d)
        e_in, v_in = inside.min_error(d)
        photo = (1 - r) * masked_mean(e_out, v_out & ~moving) + r * masked_mean(e_in, v_in & moving)
        err, known = sparse_depth_errors(d, target)
        sparse = (1 - r) * masked_mean(err, known & ~moving)
        stereo_prior = r * masked_mean((d - d_s).abs(), moving)
        smooth = edge_aware_smoothness(d, sample["keyframe"])
        total = total + photo + w.sparse_weight * sparse + w.stereo_prior_weight * stereo_prior + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, stereo_prior=stereo_prior, smoothness=smooth)
    terms["loss"] = total
    return terms


def stage_loss(stage: str, pred: dict, sample: dict, target: torch.Tensor, w, ratio) -> dict:
    """f473c1c's loss of ``stage`` on the forward pass's outputs (``TrainingStage.loss`` with the pinned losses)."""
    from monorec.training.stages import STAGES

    if stage == "depth_bootstrap":
        return depth_bootstrap_loss(pred["inverse_depths"], sample, target, w)
    if stage == "mask_refinement":
        return mask_refinement_loss(pred["inverse_depths"], pred["static"], pred["mask"], sample, target, w, ratio)
    if stage == "depth_refinement":
        return depth_refinement_loss(pred["inverse_depths"], pred["static"], pred["mask"], sample, target, w)
    return STAGES[stage].loss(pred, sample, target, w, ratio)  # mask_bootstrap: the BCE, unchanged
