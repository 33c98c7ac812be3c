"""Training losses against hand-computed values on tiny tensors, and their stage compositions."""

from __future__ import annotations

import math

import pytest
import torch
from helpers.monorec_scenes import Plane, pose
from helpers.monorec_scenes import sample as scene_sample

from monorec.losses import (
    depth_bootstrap_loss,
    depth_refinement_loss,
    edge_aware_smoothness,
    loss_ssim_error,
    mask_bootstrap_loss,
    mask_class_weights,
    mask_loss,
    mask_refinement_loss,
    masked_mean,
    min_reprojection,
    photometric_error,
    reprojection_errors,
    smoothness_map,
    sparse_depth_loss,
    stereo_view,
    temporal_views,
)
from monorec.losses.image_error import GAUSSIAN_3X3
from monorec.losses.smoothness import Smoothness
from monorec.losses.stages import ignore_mask
from monorec.ssim import C1, C2
from monorec.training.config import LossConfig

W = LossConfig()  # the paper's weights


def constant(value: float, h: int = 5, w: int = 6) -> torch.Tensor:
    return torch.full((1, 3, h, w), value)


def ssim_error_of_constants(a: float, b: float) -> float:
    """(1 - SSIM)/2 of two constant images at an interior pixel, from the window's sum s."""
    s = sum(sum(row) for row in GAUSSIAN_3X3)
    mu_a, mu_b = s * a, s * b
    var_a, var_b, cov = s * a * a - mu_a**2, s * b * b - mu_b**2, s * a * b - mu_a * mu_b
    ssim = (2 * mu_a * mu_b + C1) * (2 * cov + C2) / ((mu_a**2 + mu_b**2 + C1) * (var_a + var_b + C2))
    return min(max(1 - ssim, 0.0), 1.0) / 2


# ------------------------------------------------------------------ photometric


def test_ssim_error_of_constant_images_by_hand():
    # float64: the variances of constant images are differences of nearly equal numbers.
    error = loss_ssim_error(constant(0.2).double(), constant(0.6).double())
    assert error[0, 0, 2, 2].item() == pytest.approx(
        ssim_error_of_constants(0.2, 0.6), rel=1e-6
    )  # inputs are float32 values
    assert loss_ssim_error(constant(0.3), constant(0.3))[0, :, 1:-1, 1:-1].abs().max() < 1e-6


def test_ssim_error_is_capped_at_one_half():
    x = torch.rand(1, 3, 8, 8, generator=torch.Generator().manual_seed(0))
    assert loss_ssim_error(x, 1 - x).max() <= 0.5


def test_photometric_error_by_hand():
    error = photometric_error(constant(0.2).double(), constant(0.6).double(), ssim_weight=0.85)
    expected = 0.85 * ssim_error_of_constants(0.2, 0.6) + 0.15 * 0.4
    assert error.shape == (1, 1, 5, 6)
    assert error[0, 0, 2, 3].item() == pytest.approx(expected, rel=1e-6)  # inputs are float32 values


def plane_sample(height: int = 32, width: int = 64, depth: float = 3.0, stereo: bool = True):
    """A textured plane at ``depth`` metres seen from t-1, t, t+1 (0.5 m apart, sideways and forward)
    and from the stereo camera 0.5 m to the right."""
    planes = [Plane(z=depth, seed=3)]
    poses = {"key": pose(), "prev": pose(x=-0.3, z=-0.4), "next": pose(x=0.3, z=0.4)}
    if stereo:
        poses["stereo"] = pose(x=0.5)
    frames = {name: planes for name in poses}
    return scene_sample(frames, poses, height, width)


def test_true_depth_has_the_lowest_photometric_error():
    sample, depth = plane_sample()
    views = temporal_views(sample) + [stereo_view(sample)]
    losses = {}
    for factor in (0.7, 1.0, 1.4):  # the warp's sub-pixel shift (official normalisation) leaves a small error
        error, valid = min_reprojection(1 / (depth * factor), sample, views, ssim_weight=0.85, automask=False)
        losses[factor] = masked_mean(error, valid).item()
    assert losses[1.0] < 0.01
    assert losses[1.0] < 0.2 * losses[0.7] and losses[1.0] < 0.2 * losses[1.4]


def test_minimum_over_views_and_invalid_warps():
    sample, depth = plane_sample()
    inv = 1 / depth
    errors = reprojection_errors(
        inv, sample, temporal_views(sample) + [stereo_view(sample)], ssim_weight=0.85, automask=False
    )
    assert errors.shape == (1, 3, 32, 64)
    error, valid = min_reprojection(
        inv, sample, temporal_views(sample) + [stereo_view(sample)], ssim_weight=0.85, automask=False
    )
    finite = torch.where(torch.isfinite(errors), errors, torch.full_like(errors, math.inf))
    assert torch.equal(error[valid], finite.min(1, keepdim=True).values[valid])
    # The stereo camera 0.5 m to the right does not see the keyframe's left border at 3 m.
    _, stereo_valid = min_reprojection(inv, sample, [stereo_view(sample)], ssim_weight=0.85, automask=False)
    assert not stereo_valid[..., 0].any() and stereo_valid[..., -1].all()


def test_border_excludes_the_frames_edge():
    sample, depth = plane_sample()
    args = dict(ssim_weight=0.85, automask=False)
    _, plain = min_reprojection(1 / depth, sample, [stereo_view(sample)], **args)
    _, bordered = min_reprojection(1 / depth, sample, [stereo_view(sample)], border=3, **args)
    assert bordered.sum() < plain.sum() and not (bordered & ~plain).any()
    assert not bordered[..., :2, :].any()  # the top rows map onto the stereo frame's top rows


def test_automask_drops_frames_that_move_with_the_camera():
    sample, depth = plane_sample()
    # Frames identical to the keyframe although the camera moved: an object moving with the camera.
    static = dict(sample, frames=[sample["keyframe"].clone() for _ in sample["frames"]])
    _, kept = min_reprojection(1 / depth, static, temporal_views(static), ssim_weight=0.85, automask=False)
    _, automasked = min_reprojection(1 / depth, static, temporal_views(static), ssim_weight=0.85, automask=True)
    assert kept.float().mean() > 0.9
    assert automasked.float().mean() < 0.1


# ------------------------------------------------------------- sparse, smooth


def test_sparse_depth_loss_by_hand():
    pred = torch.tensor([[0.1, 0.2], [0.3, 0.4]]).view(1, 1, 2, 2)
    target = torch.tensor([[0.1, 0.0], [0.5, 0.0]]).view(1, 1, 2, 2)
    assert sparse_depth_loss(pred, target).item() == pytest.approx(0.1)  # (0 + 0.2) / 2 known pixels
    assert sparse_depth_loss(pred, torch.zeros_like(target)).item() == 0.0


def test_masked_mean_ignores_inf_outside():
    values = torch.tensor([1.0, math.inf, 3.0]).view(1, 1, 1, 3)
    assert masked_mean(values, torch.isfinite(values)).item() == 2.0


def test_smoothness_by_hand():
    inv = torch.tensor([[1.0, 3.0], [1.0, 3.0]]).view(1, 1, 2, 2)  # mean 2 -> [[0.5, 1.5], [0.5, 1.5]]
    flat = torch.zeros(1, 3, 2, 2)
    assert edge_aware_smoothness(inv, flat).item() == pytest.approx(1.0)  # mean |dx| 1, mean |dy| 0
    edges = torch.tensor([[0.0, 0.5], [0.0, 0.5]]).expand(1, 3, 2, 2)
    assert edge_aware_smoothness(inv, edges).item() == pytest.approx(math.exp(-0.5))
    assert smoothness_map(inv, flat).view(-1).tolist() == pytest.approx([1.0, 0.0, 1.0, 0.0])


def test_smoothness_is_scale_free():
    inv = torch.rand(1, 1, 6, 7, generator=torch.Generator().manual_seed(1)) + 0.1
    image = torch.rand(1, 3, 6, 7, generator=torch.Generator().manual_seed(2))
    assert edge_aware_smoothness(3 * inv, image).item() == pytest.approx(edge_aware_smoothness(inv, image).item())


def test_smoothness_of_one_keyframe_is_the_functions_values_and_gradient():
    g = torch.Generator().manual_seed(3)
    image = torch.rand(2, 3, 9, 11, generator=g)
    smoothness = Smoothness(image)
    for scale in (1.0, 0.25):
        inv = (scale * torch.rand(2, 1, 9, 11, generator=g) + 0.1).requires_grad_()
        mine = inv.detach().clone().requires_grad_()
        expected = edge_aware_smoothness(inv, image)
        got = smoothness.mean(mine)
        assert torch.equal(got, expected)  # the same operations: bit for bit
        (expected * 3).backward()
        (got * 3).backward()
        torch.testing.assert_close(mine.grad, inv.grad, rtol=1e-5, atol=1e-8)  # another summation order
        assert torch.equal(smoothness.map(inv.detach()), smoothness_map(inv.detach(), image))


# ------------------------------------------------------------------------ mask


def test_mask_class_weights():
    assert mask_class_weights(0.2) == pytest.approx((5.0, 1.25))
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match="strictly between"):
            mask_class_weights(bad)


def test_mask_loss_by_hand():
    prob = torch.tensor([0.8, 0.4]).view(1, 1, 1, 2)
    target = torch.tensor([1.0, 0.0]).view(1, 1, 1, 2)
    expected = (4 * -math.log(0.8) + 4 / 3 * -math.log(0.6)) / 2  # r = 0.25: weights 4 and 4/3
    assert mask_loss(prob, target, 0.25).item() == pytest.approx(expected, rel=1e-6)


def test_ignored_pixels_contribute_nothing_to_the_mask_loss_by_hand():
    prob = torch.tensor([[0.9, 0.2], [0.6, 0.5]]).view(1, 1, 2, 2).requires_grad_()
    target = torch.tensor([[1.0, 0.0], [1.0, 0.0]]).view(1, 1, 2, 2)
    ignore = torch.tensor([[0.0, 0.0], [1.0, 0.0]]).view(1, 1, 2, 2)  # the moving pixel at (1, 0) is undecided
    # r = 0.25: weights 4 (moving), 4/3 (static); the mean over the 3 pixels left.
    expected = (4 * -math.log(0.9) + 4 / 3 * -math.log(0.8) + 4 / 3 * -math.log(0.5)) / 3
    loss = mask_loss(prob, target, 0.25, ignore)
    assert loss.item() == pytest.approx(expected, rel=1e-6)
    (grad,) = torch.autograd.grad(loss, prob)
    assert grad[0, 0, 1, 0] == 0 and (grad.flatten()[[0, 1, 3]] != 0).all()
    other = prob.detach().clone()
    other[0, 0, 1, 0] = 0.01  # whatever the prediction there, the loss is the same
    assert mask_loss(other, target, 0.25, ignore).item() == pytest.approx(expected, rel=1e-6)
    # Nothing ignored: the official loss (mean over all pixels); everything ignored: 0.
    official = (4 * -math.log(0.9) + 4 / 3 * -math.log(0.8) + 4 * -math.log(0.6) + 4 / 3 * -math.log(0.5)) / 4
    assert mask_loss(prob, target, 0.25).item() == pytest.approx(official, rel=1e-6)
    assert mask_loss(prob, target, 0.25, torch.zeros_like(ignore)).item() == pytest.approx(official, rel=1e-6)
    assert mask_loss(prob, target, 0.25, torch.ones_like(ignore)).item() == 0


def test_ignore_undecided_reaches_both_mask_losses():
    prob = torch.full((1, 1, 2, 2), 0.5)
    aux = torch.tensor([[1.0, 0.0], [0.0, 0.0]]).view(1, 1, 2, 2)
    ignore = torch.tensor([[1.0, 0.0], [0.0, 0.0]]).view(1, 1, 2, 2)
    on = LossConfig(ignore_undecided=True)
    plain = mask_bootstrap_loss(prob, aux, 0.25)["loss"]
    assert mask_bootstrap_loss(prob, aux, 0.25, ignore_mask({"i": ignore}, "i", on))["loss"] != plain
    assert ignore_mask({"i": ignore}, "i", LossConfig()) is None  # default: the official loss
    with pytest.raises(ValueError, match="mvobj_ignore"):
        ignore_mask({}, "i", on)


# ------------------------------------------------------------ stage losses


def multiscale(inv: torch.Tensor) -> list[torch.Tensor]:
    return [torch.nn.functional.interpolate(inv, scale_factor=0.5**s, mode="nearest") if s else inv for s in range(4)]


def test_depth_bootstrap_loss_is_the_weighted_sum_over_scales():
    sample, depth = plane_sample()
    target = torch.where(torch.rand(depth.shape, generator=torch.Generator().manual_seed(4)) < 0.2, 1 / depth, 0)
    preds = multiscale(1 / (depth * 1.1))
    terms = depth_bootstrap_loss(preds, sample, target, W)
    views = temporal_views(sample) + [stereo_view(sample)]
    expected = 0.0
    for s, p in enumerate(preds):
        d = torch.nn.functional.interpolate(p, size=(32, 64), mode="nearest")
        e, v = min_reprojection(d, sample, views, ssim_weight=0.85, automask=True)
        expected += (
            masked_mean(e, v)
            + 4.0 * sparse_depth_loss(d, target)
            + 1e-3 * 2**-s * edge_aware_smoothness(d, sample["keyframe"])
        )
    assert terms["loss"].item() == pytest.approx(float(expected), rel=1e-6)
    assert set(terms) == {"loss", "photometric", "sparse", "smoothness"}


def test_depth_refinement_without_mask_is_the_bootstrap_loss():
    sample, depth = plane_sample()
    target = torch.where(torch.rand(depth.shape, generator=torch.Generator().manual_seed(5)) < 0.2, 1 / depth, 0)
    preds = multiscale(1 / (depth * 1.2))
    static = multiscale(1 / depth)
    refined = depth_refinement_loss(preds, static, torch.zeros_like(depth), sample, target, W)
    bootstrap = depth_bootstrap_loss(preds, sample, target, W)
    assert refined["loss"].item() == pytest.approx(bootstrap["loss"].item(), rel=1e-6)
    assert refined["stereo_prior"].item() == 0.0


def test_depth_refinement_inside_the_mask_pulls_towards_the_stereo_prior():
    sample, depth = plane_sample()
    target = torch.zeros_like(depth)
    static = multiscale(1 / depth)
    moving = torch.ones_like(depth)
    same = depth_refinement_loss(static, static, moving, sample, target, W)
    assert same["stereo_prior"].item() == 0.0
    off = depth_refinement_loss(multiscale(1 / depth + 0.01), static, moving, sample, target, W)
    assert off["stereo_prior"].item() == pytest.approx(4 * 0.01, rel=1e-4)  # 4 scales, |difference| 0.01


def test_mask_refinement_trains_only_the_mask_towards_the_better_depth():
    sample, depth = plane_sample()
    sample["mvobj_mask"] = torch.zeros_like(depth)
    target = torch.zeros_like(depth)
    temporal = [p.requires_grad_() for p in multiscale(1 / (depth * 1.5))]  # wrong: the temporal depth is off
    static = multiscale(1 / depth)  # right
    mask = torch.full_like(depth, 0.5, requires_grad=True)
    terms = mask_refinement_loss(temporal, static, mask, sample, target, W, moving_pixel_ratio=0.1)
    terms["loss"].backward()
    assert all(p.grad is None for p in temporal)
    # Without the BCE term, raising M where the stereo depth explains the image better lowers the loss.
    photometric_part = mask.grad - torch.autograd.grad(mask_loss(mask, sample["mvobj_mask"], 0.1), mask)[0]
    assert (photometric_part < 0).float().mean() > 0.6
    assert set(terms) == {"loss", "photometric", "sparse", "smoothness", "mask_bce"}


def test_window_mean_is_the_official_window_with_zero_padding():
    from monorec.losses import window_mean

    x = torch.rand(2, 3, 7, 9, generator=torch.Generator().manual_seed(6), dtype=torch.float64)
    window = torch.tensor(GAUSSIAN_3X3, dtype=torch.float64).expand(3, 1, 3, 3)
    expected = torch.nn.functional.conv2d(torch.nn.functional.pad(x, (1, 1, 1, 1)), window, groups=3)
    assert torch.allclose(window_mean(x), expected, atol=1e-12)
