"""The losses of the four training stages (paper section 3.4, eq. 5, 8 and 9).

Every function takes the multi-scale predictions (finest first, as the
DepthModule returns them), upsamples each to full size and sums over the
scales s = 0..3. Weights come from :class:`monorec.training.config.LossConfig`
(``alpha`` = ``sparse_weight``, ``beta`` = ``smoothness_weight * 2^-s``,
``gamma`` = ``stereo_prior_weight``, ``lambda`` = ``ssim_weight``). Each
returns a dict of scalar tensors: ``"loss"`` (to minimise) and its terms
summed over the scales (for logging).
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch
import torch.nn.functional as F

from monorec.losses.mask import mask_loss
from monorec.losses.photometric import Reprojection, stereo_view, temporal_views
from monorec.losses.smoothness import Smoothness
from monorec.losses.sparse import masked_mean, sparse_depth_errors, sparse_depth_loss
from monorec.training.config import LossConfig

Terms = dict[str, torch.Tensor]
SCALE_BASE = 2.0  # beta halves with every scale: beta_s = beta * 2^-s


def upsample(x: torch.Tensor, size: Sequence[int], mode: str) -> torch.Tensor:
    """(B, C, h, w) -> (B, C, H, W); the identity at full size."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode=mode, **({} if mode == "nearest" else {"align_corners": False}))


def _beta(w: LossConfig, scale: int) -> float:
    return w.smoothness_weight * SCALE_BASE**-scale


def _self_views(sample: dict, w: LossConfig) -> list:
    return temporal_views(sample) + ([stereo_view(sample)] if w.use_stereo_frame and "stereoframe" in sample else [])


def _add(terms: Terms, **values: torch.Tensor) -> None:
    for key, value in values.items():
        terms[key] = terms.get(key, 0) + value.detach()


def depth_bootstrap_loss(
    inv_depths: Sequence[torch.Tensor], sample: dict, target: torch.Tensor, w: LossConfig
) -> Terms:
    """Eq. 5: ``sum_s L_self,s + alpha L_sparse,s + beta_s L_smooth,s``.

    Args:
        inv_depths: four (B, 1, H/2^s, W/2^s) predicted inverse depths (1/m).
        sample: the sample dict (keyframe, temporal frames, stereo frame if present).
        target: (B, 1, H, W) sparse inverse depth (1/m), 0 = unknown.
        w: loss weights.
    """
    size, terms = target.shape[-2:], {}
    views = Reprojection(sample, _self_views(sample, w), ssim_weight=w.ssim_weight, automask=w.automask)
    smoothness = Smoothness(sample["keyframe"])
    total = target.new_zeros(())
    for s, pred in enumerate(inv_depths):
        d = upsample(pred.float(), size, w.upsample)
        photo = masked_mean(*views.min_error(d))
        sparse = sparse_depth_loss(d, target)
        smooth = smoothness.mean(d)
        total = total + photo + w.sparse_weight * sparse + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, smoothness=smooth)
    terms["loss"] = total
    return terms


def ignore_mask(source: dict, key: str, w: LossConfig) -> Optional[torch.Tensor]:
    """The (B, 1, H, W) ignore mask the mask losses use: ``source[key]`` with ``loss.ignore_undecided``, else None.

    Raises:
        ValueError: ``ignore_undecided`` is on and the batch has no ignore mask.
    """
    if not w.ignore_undecided:
        return None
    if source.get(key) is None:
        raise ValueError(
            "loss.ignore_undecided needs mvobj_ignore in the samples (shards built from masks with export.ignore_mask)"
        )
    return source[key]


def mask_bootstrap_loss(
    mask: torch.Tensor, aux_mask: torch.Tensor, moving_pixel_ratio: float, ignore: Optional[torch.Tensor] = None
) -> Terms:
    """Weighted BCE of the predicted mask against the auxiliary mask.

    Args:
        mask: (B, 1, H, W) predicted probability.
        aux_mask: (B, 1, H, W) auxiliary mask 0/1.
        moving_pixel_ratio: the training set's moving-pixel ratio (class weights).
        ignore: (B, 1, H, W) pixels left out (undecided instances), or None (official).
    """
    loss = mask_loss(mask, aux_mask, moving_pixel_ratio, ignore)
    return {"loss": loss, "mask_bce": loss.detach()}


def mask_refinement_loss(
    temporal: Sequence[torch.Tensor],
    static: Sequence[torch.Tensor],
    mask: torch.Tensor,
    sample: dict,
    target: torch.Tensor,
    w: LossConfig,
    moving_pixel_ratio: float,
) -> Terms:
    """Eq. 8: ``sum_s M L'^S_s + (1 - M) L'^T_s + L_mask``; only ``mask`` gets gradients.

    ``L'^T`` is the depth loss of the prediction on the temporal volume C with
    the temporal frames only, ``L'^S`` that of the prediction on the static
    stereo volume C^S with the stereo frame only, both without auto-masking.
    Per pixel the photometric error of one is used where the other's warp is
    invalid (official).

    Args:
        temporal: four inverse depths predicted from C (no gradient needed).
        static: four inverse depths predicted from C^S (no gradient needed).
        mask: (B, 1, H, W) predicted moving-object probability M.
        sample: the sample dict with the stereo frame and ``mvobj_mask`` (and
            ``mvobj_ignore``: pixels L_mask leaves out with ``loss.ignore_undecided``).
        target: (B, 1, H, W) sparse inverse depth (1/m), 0 = unknown.
        w: loss weights.
        moving_pixel_ratio: class weights of L_mask.
    """
    size, terms = target.shape[-2:], {}
    m = mask.float()
    temporal_frames = Reprojection(sample, temporal_views(sample), ssim_weight=w.ssim_weight, automask=False)
    stereo = Reprojection(
        sample, [stereo_view(sample)], ssim_weight=w.ssim_weight, automask=False, border=w.stereo_border
    )
    smoothness = Smoothness(sample["keyframe"])
    total = target.new_zeros(())
    for s, (pred_t, pred_s) in enumerate(zip(temporal, static)):
        d_t = upsample(pred_t.detach().float(), size, w.upsample)
        d_s = upsample(pred_s.detach().float(), size, w.upsample)
        e_t, v_t = temporal_frames.min_error(d_t)
        e_s, v_s = stereo.min_error(d_s)
        # Where one warp is invalid the other's error takes the whole pixel weight.
        photo_map = e_t * torch.maximum(1 - m, (~v_s).float()) + e_s * torch.maximum(m, (~v_t).float())
        photo = masked_mean(photo_map, v_t | v_s)
        err_t, known = sparse_depth_errors(d_t, target)
        err_s, _ = sparse_depth_errors(d_s, target)
        sparse = masked_mean(err_t * (1 - m), known) + masked_mean(err_s * m, known)
        smooth = (smoothness.map(d_t) * (1 - m) + smoothness.map(d_s) * m).mean()
        total = total + photo + w.sparse_weight * sparse + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, smoothness=smooth)
    bce = mask_loss(mask, sample["mvobj_mask"], moving_pixel_ratio, ignore_mask(sample, "mvobj_ignore", w))
    terms["mask_bce"] = bce.detach()
    terms["loss"] = total + w.mask_weight * bce
    return terms


def depth_refinement_loss(
    inv_depths: Sequence[torch.Tensor],
    static: Sequence[torch.Tensor],
    mask: torch.Tensor,
    sample: dict,
    target: torch.Tensor,
    w: LossConfig,
) -> Terms:
    """Eq. 9: ``sum_s (1 - M) L_depth,s + M (L'_self,s + gamma |D_t - D_t^S|)``.

    The mask is binarised (``w.mask_threshold``); with r the batch's fraction
    of moving pixels, the static part is ``(1 - r)`` times its mean over the
    static pixels and the moving part ``r`` times its mean over the moving
    pixels (official). Outside the mask: L_self over the temporal frames (and
    the stereo frame, ``use_stereo_frame``) with auto-masking, and alpha times
    the sparse loss; inside: L'_self over the stereo frame alone, and gamma
    times the L1 to the static-stereo prior D_t^S. Smoothness covers the
    whole image (official).

    NOTE: the official code also multiplies the prior term by alpha (weight
    alpha * gamma = 16); this follows the paper (gamma = 4).

    Args:
        inv_depths: four inverse depths predicted on the masked volume (trained).
        static: four inverse depths predicted on C^S (the prior, no gradient).
        mask: (B, 1, H, W) predicted mask M (not trained here).
        sample: the sample dict with the stereo frame.
        target: (B, 1, H, W) sparse inverse depth (1/m), 0 = unknown.
        w: loss weights.
    """
    size, terms = target.shape[-2:], {}
    moving = mask.detach().float() > w.mask_threshold
    r = moving.float().mean()
    # One warp for both regions: the stereo frame (last) is warped once, with its border for the inside.
    views = temporal_views(sample) + [stereo_view(sample)]
    outside = slice(0, len(_self_views(sample, w)))
    warps = Reprojection(sample, views, ssim_weight=w.ssim_weight, automask=w.automask, border=w.stereo_border)
    smoothness = Smoothness(sample["keyframe"])
    total = target.new_zeros(())
    for s, (pred, prior) in enumerate(zip(inv_depths, static)):
        d = upsample(pred.float(), size, w.upsample)
        d_s = upsample(prior.detach().float(), size, w.upsample)
        warped = warps.warped(d)
        e_out, v_out = warped.min_error(outside, border=False)
        e_in, v_in = warped.min_error(slice(-1, None), automask=False)
        photo = (1 - r) * masked_mean(e_out, v_out & ~moving) + r * masked_mean(e_in, v_in & moving)
        err, known = sparse_depth_errors(d, target)
        sparse = (1 - r) * masked_mean(err, known & ~moving)
        stereo_prior = r * masked_mean((d - d_s).abs(), moving)
        smooth = smoothness.mean(d)
        total = total + photo + w.sparse_weight * sparse + w.stereo_prior_weight * stereo_prior + _beta(w, s) * smooth
        _add(terms, photometric=photo, sparse=sparse, stereo_prior=stereo_prior, smoothness=smooth)
    terms["loss"] = total
    return terms
