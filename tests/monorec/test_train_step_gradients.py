"""One optimisation step of every stage gives f473c1c's losses and gradients, within float tolerance.

The reference is f473c1c's code of everything the faster step changed, pinned in
tests/helpers/train_step_f473c1c.py (its DepthModule and MaskModule forward
passes and the stage losses), run on the same model, batch and random draws.
The new step differs from it by float rounding only: channels-last
convolutions sum in another order and the loss SSIM's gradient is taken by
hand; activations in place, the two-frame maximum, the precomputed warps and
the shared stereo warp are exact.
"""

from __future__ import annotations

import pytest
import torch
from helpers import train_step_f473c1c as f473c1c

from monorec.training.config import load_train_config
from monorec.training.run import build_model
from monorec.training.stages import STAGES

pytestmark = pytest.mark.usefixtures("one_thread")

HEIGHT, WIDTH, BATCH = 64, 128, 2
MOVING_PIXEL_RATIO = 0.1
# Loss terms: within LOSS_RTOL of themselves or of the total loss (the stereo prior |D - D^S| of random
# weights is a difference of two nearly equal predictions, 1e-5 of the loss: cancellation).
LOSS_RTOL = 1e-5
# Gradients: within GRAD_RTOL of each element plus GRAD_ATOL of the stage's largest gradient (a few
# parameters of the MaskModule's deep encoder have gradients 1e5 times smaller than the rest, where
# another summation order moves them by 2.5e-4 of their own size).
GRAD_RTOL, GRAD_ATOL = 1e-3, 2e-5
MASK_LOGIT_SCALE = 1000.0  # depth refinement thresholds M at 0.5: spread the random MaskModule's M around it
# The depth refinement's stereo prior enters with weight 0: its gradient sign(D - D^S) flips wherever the two
# random-weight predictions agree to rounding, which they do at many pixels. Its value is still compared.
DEPTH_REFINEMENT_LOSS = ("loss.stereo_prior_weight=0",)


def _sample() -> tuple[dict, torch.Tensor]:
    """A random batch with a forward-moving camera and a stereo frame (as benchmarks/train_step.py)."""
    g = torch.Generator().manual_seed(0)

    def image():
        return torch.rand(BATCH, 3, HEIGHT, WIDTH, generator=g) - 0.5

    def pose(x: float = 0.0, z: float = 0.0) -> torch.Tensor:
        p = torch.eye(4)
        p[0, 3], p[2, 3] = x, z
        return p.expand(BATCH, 4, 4).clone()

    k = torch.eye(4)
    k[0, 0] = k[1, 1] = 0.95 * WIDTH
    k[0, 2], k[1, 2] = (WIDTH - 1) / 2, (HEIGHT - 1) / 2
    k = k.expand(BATCH, 4, 4).clone()
    sample = {
        "keyframe": image(),
        "keyframe_pose": pose(),
        "keyframe_intrinsics": k,
        "frames": [image(), image()],
        "poses": [pose(z=-0.5), pose(z=0.5)],
        "intrinsics": [k, k.clone()],
        "stereoframe": image(),
        "stereoframe_pose": pose(x=0.54),
        "stereoframe_intrinsics": k.clone(),
        "mvobj_mask": (torch.rand(BATCH, 1, HEIGHT, WIDTH, generator=g) < MOVING_PIXEL_RATIO).float(),
    }
    target = torch.rand(BATCH, 1, HEIGHT, WIDTH, generator=g) * 0.3
    target = torch.where(torch.rand(target.shape, generator=g) < 0.05, target + 0.01, torch.zeros_like(target))
    return sample, target


def _stage_model(stage: str):
    frozen = {"mask_bootstrap": "depth", "mask_refinement": "depth", "depth_refinement": "mask"}.get(stage)
    overrides = [f"stage={stage}", "model.augmentation=none", *([f"model.freeze=[{frozen}]"] if frozen else [])]
    cfg = load_train_config(None, overrides + list(DEPTH_REFINEMENT_LOSS if stage == "depth_refinement" else ()))
    torch.manual_seed(0)
    model = build_model(cfg).train()
    if frozen:  # as the trainer: frozen modules in eval mode
        getattr(model, "att_module" if frozen == "mask" else "depth_module").eval()
    if stage == "depth_refinement":
        with torch.no_grad():
            model.att_module.classifier[0].weight.mul_(MASK_LOGIT_SCALE)
    return cfg, model


def _step(stage: str, cfg, model, sample, target, pinned: bool):
    """The losses and the parameters' gradients of one step, new code or (``pinned``) f473c1c's."""
    spec = STAGES[stage]
    ratio = MOVING_PIXEL_RATIO if spec.uses_mask_loss else None
    model.zero_grad(set_to_none=True)
    torch.manual_seed(1)  # the same dropout draws in both
    if pinned:
        with f473c1c.pinned_modules(model):
            pred = spec.predict(model, sample)
        terms = f473c1c.stage_loss(stage, pred, sample, target, cfg.loss, ratio)
    else:
        pred = spec.predict(model, sample)
        terms = spec.loss(pred, sample, target, cfg.loss, ratio)
    terms["loss"].backward()
    grads = {name: p.grad.clone() for name, p in model.named_parameters() if p.grad is not None}
    return {k: v.detach().clone() for k, v in terms.items()}, grads, pred


@pytest.mark.parametrize("stage", ["depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement"])
def test_one_step_gives_the_losses_and_gradients_of_f473c1c(stage):
    sample, target = _sample()
    cfg, model = _stage_model(stage)
    old_terms, old_grads, old_pred = _step(stage, cfg, model, sample, target, pinned=True)
    new_terms, new_grads, new_pred = _step(stage, cfg, model, sample, target, pinned=False)
    if stage == "depth_refinement":  # a well-posed comparison: rounding moves no pixel across the threshold
        threshold = cfg.loss.mask_threshold
        assert torch.equal(new_pred["mask"] > threshold, old_pred["mask"] > threshold)
    assert new_terms.keys() == old_terms.keys()
    for key, value in old_terms.items():
        atol = LOSS_RTOL * float(old_terms["loss"].abs())
        torch.testing.assert_close(new_terms[key], value, rtol=LOSS_RTOL, atol=atol, msg=key)
    trained = {n for n, p in model.named_parameters() if p.requires_grad}
    assert new_grads.keys() == old_grads.keys() == trained
    scale = max(g.abs().max() for g in old_grads.values())
    assert scale > 0
    for name, grad in old_grads.items():
        torch.testing.assert_close(
            new_grads[name], grad, rtol=GRAD_RTOL, atol=GRAD_ATOL * float(scale), msg=lambda m, n=name: f"{n}: {m}"
        )
