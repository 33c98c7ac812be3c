"""The four training stages: which model they train, their forward passes and their loss.

=================  =====================  =================================================
stage              model (``Mode``)       forward passes
=================  =====================  =================================================
depth_bootstrap    DEPTH (no MaskModule)  DepthModule on C (eq. 5)
mask_bootstrap     FULL, depth frozen     MaskModule on the C_t' (weighted BCE)
mask_refinement    FULL, depth frozen     M on C_t'; D on C and D^S on C^S, no gradient (eq. 8)
depth_refinement   FULL, mask frozen      D on C (1 - M); D^S on C^S, no gradient (eq. 9)
=================  =====================  =================================================

From mask_bootstrap on the model is a full MonoRecModel, so each stage
starts from the whole checkpoint of the one before (the DepthModule of the
depth bootstrap rides along, frozen, through the mask bootstrap).

NOTE: the official mask bootstrap trains a mask-only model (``pretrain_mode``
2) and the official mask-refinement config leaves the DepthModule trainable;
here the mask stages keep the DepthModule frozen, as the paper describes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import torch

from monorec.losses import depth_bootstrap_loss, depth_refinement_loss, mask_bootstrap_loss, mask_refinement_loss
from monorec.losses.stages import ignore_mask
from monorec.model import Mode, MonoRecModel
from monorec.training.config import LossConfig

ModelOutputs = dict  # the forward pass's outputs, by key
Terms = dict[str, torch.Tensor]


@dataclass(frozen=True)
class TrainingStage:
    """What a stage trains and needs.

    Attributes:
        name: the stage's name (``TrainConfig.stage``).
        mode: the model's ``Mode``.
        trains: "depth" or "mask", the module this stage optimises.
        needs_masks: the training samples must carry auxiliary masks.
        needs_stereo: the stage always needs the stereo frame.
        photometric: the loss warps frames (then the stereo frame is read
            when the loss uses it, ``loss.use_stereo_frame``).
        requires_init: modules the ``init_from`` checkpoint must supply.
        official_loss: the official loss function's name (checkpoint config).
        predict: ``(model, sample) -> prediction dict`` (the forward passes).
        loss: ``(prediction, sample, target, weights, moving_pixel_ratio) -> terms``.
    """

    name: str
    mode: Mode
    trains: str
    needs_masks: bool
    needs_stereo: bool
    photometric: bool
    requires_init: tuple[str, ...]
    official_loss: str
    predict: Callable[[MonoRecModel, dict], ModelOutputs]
    loss: Callable[[ModelOutputs, dict, torch.Tensor, LossConfig, Optional[float]], Terms]

    def uses_stereo(self, weights: LossConfig) -> bool:
        """Whether the stage reads the stereo frame with these loss weights."""
        return self.needs_stereo or (self.photometric and weights.use_stereo_frame)

    @property
    def uses_mask_loss(self) -> bool:
        """Whether the loss is the mask loss (the mask stages)."""
        return self.name in ("mask_bootstrap", "mask_refinement")

    @property
    def predicts_depth(self) -> bool:
        """Whether the stage predicts depth (all but mask_bootstrap)."""
        return self.name != "mask_bootstrap"


def _augmenter(model: MonoRecModel):
    return model.augmenter if model.training else None


def _volumes(model: MonoRecModel, sample: dict, stereo: bool = False):
    """C (and C^S) in float32: the cost volume is fixed arithmetic on images, never autocast."""
    with torch.autocast(sample["keyframe"].device.type, enabled=False):
        cv = model.compute_cost_volume(sample)
        cv_stereo = model.compute_cost_volume(sample, use_mono=False, use_stereo=True) if stereo else None
    return cv, cv_stereo


def _work(sample: dict, cv) -> dict:
    """What the training-time augmentation transforms (and, for flips, undoes)."""
    return {"keyframe": sample["keyframe"], "cost_volume": cv.cost_volume, "single_frame_cvs": cv.single_frame_cvs}


def _static_prior(model: MonoRecModel, sample: dict, cv_stereo) -> list[torch.Tensor]:
    """D_t^S: the DepthModule on the static stereo volume C^S, without gradients (unaugmented)."""
    with torch.no_grad():
        return model.predict_inverse_depths(sample["keyframe"], cv_stereo.cost_volume)


def predict_depth_bootstrap(model: MonoRecModel, sample: dict) -> ModelOutputs:
    """depth_bootstrap's forward pass: the DepthModule on the unmasked cost volume C.

    Returns:
        ``inverse_depths``: list of (B, 1, H_s, W_s) inverse depths (1/m), one per scale.
    """
    # Mode.DEPTH's forward pass with the official cost-volume dropout of 0: the unmasked C.
    cv, _ = _volumes(model, sample)
    work, augment = _work(sample, cv), _augmenter(model)
    if augment is not None:
        augment.apply(work)
    work["predicted_inverse_depths"] = model.predict_inverse_depths(work["keyframe"], work["cost_volume"])
    if augment is not None:
        augment.revert(work)
    return {"inverse_depths": work["predicted_inverse_depths"]}


def predict_mask_bootstrap(model: MonoRecModel, sample: dict) -> ModelOutputs:
    """mask_bootstrap's forward pass: the MaskModule on the single-frame volumes C_t'.

    Returns:
        ``mask``: (B, 1, H, W) mask probabilities; ``aux_mask``: the (augmented) auxiliary mask.
    """
    cv, _ = _volumes(model, sample)
    work, augment = {**_work(sample, cv), "mvobj_mask": sample["mvobj_mask"]}, _augmenter(model)
    if "mvobj_ignore" in sample:
        work["mvobj_ignore"] = sample["mvobj_ignore"]
    if augment is not None:
        augment.apply(work)  # "mask": crops the target (and ignore) mask too; "depth": flips, undone below
    work["cv_mask"] = model.predict_mask(work["keyframe"], work["single_frame_cvs"])
    if augment is not None:
        augment.revert(work)
    return {"mask": work["cv_mask"], "aux_mask": work["mvobj_mask"], "aux_ignore": work.get("mvobj_ignore")}


def _refinement_inputs(model: MonoRecModel, sample: dict):
    """What both refinement stages start from.

    Returns:
        (work, augment, static, features): the augmented work dict (see
        :func:`_work`), the augmenter or None, D_t^S (list of (B, 1, H_s, W_s)
        inverse depths, unaugmented) and the keyframe's ResNet features.
    """
    cv, cv_stereo = _volumes(model, sample, stereo=True)
    static = _static_prior(model, sample, cv_stereo)
    work, augment = _work(sample, cv), _augmenter(model)
    if augment is not None:
        augment.apply(work)
    return work, augment, static, model.image_features(work["keyframe"])


def predict_mask_refinement(model: MonoRecModel, sample: dict) -> ModelOutputs:
    """mask_refinement's forward pass: M on the C_t'; D on C and D^S on C^S without gradients.

    Returns:
        ``inverse_depths`` and ``static``: lists of (B, 1, H_s, W_s) inverse depths (1/m);
        ``mask``: (B, 1, H, W) mask probabilities.
    """
    work, augment, static, features = _refinement_inputs(model, sample)
    work["cv_mask"] = model.predict_mask(work["keyframe"], work["single_frame_cvs"], features)
    with torch.no_grad():  # D_t on the unmasked C: a fixed reference for the mask, not trained
        work["predicted_inverse_depths"] = model.predict_inverse_depths(
            work["keyframe"], work["cost_volume"], image_features=features
        )
    if augment is not None:
        augment.revert(work)
    return {"inverse_depths": work["predicted_inverse_depths"], "static": static, "mask": work["cv_mask"]}


def predict_depth_refinement(model: MonoRecModel, sample: dict) -> ModelOutputs:
    """depth_refinement's forward pass: M (detached) from the C_t', the DepthModule on C (1 - M).

    Returns:
        ``inverse_depths`` and ``static``: lists of (B, 1, H_s, W_s) inverse depths (1/m);
        ``mask``: (B, 1, H, W) mask probabilities.
    """
    # Mode.FULL's forward pass: M from the C_t', the DepthModule on C (1 - M).
    work, augment, static, features = _refinement_inputs(model, sample)
    work["cv_mask"] = model.predict_mask(work["keyframe"], work["single_frame_cvs"], features).detach()
    work["predicted_inverse_depths"] = model.predict_inverse_depths(
        work["keyframe"], work["cost_volume"], cv_mask=work["cv_mask"], image_features=features
    )
    if augment is not None:
        augment.revert(work)
    return {"inverse_depths": work["predicted_inverse_depths"], "static": static, "mask": work["cv_mask"]}


def _loss_depth_bootstrap(pred, sample, target, w, ratio):
    return depth_bootstrap_loss(pred["inverse_depths"], sample, target, w)


def _loss_mask_bootstrap(pred, sample, target, w, ratio):
    return mask_bootstrap_loss(pred["mask"], pred["aux_mask"], ratio, ignore_mask(pred, "aux_ignore", w))


def _loss_mask_refinement(pred, sample, target, w, ratio):
    return mask_refinement_loss(pred["inverse_depths"], pred["static"], pred["mask"], sample, target, w, ratio)


def _loss_depth_refinement(pred, sample, target, w, ratio):
    return depth_refinement_loss(pred["inverse_depths"], pred["static"], pred["mask"], sample, target, w)


STAGES: dict[str, TrainingStage] = {
    spec.name: spec
    for spec in (
        TrainingStage(
            "depth_bootstrap",
            Mode.DEPTH,
            trains="depth",
            needs_masks=False,
            needs_stereo=False,
            photometric=True,
            requires_init=(),
            official_loss="depth_loss",
            predict=predict_depth_bootstrap,
            loss=_loss_depth_bootstrap,
        ),
        TrainingStage(
            "mask_bootstrap",
            Mode.FULL,
            trains="mask",
            needs_masks=True,
            needs_stereo=False,
            photometric=False,
            requires_init=(),
            official_loss="mask_loss",
            predict=predict_mask_bootstrap,
            loss=_loss_mask_bootstrap,
        ),
        TrainingStage(
            "mask_refinement",
            Mode.FULL,
            trains="mask",
            needs_masks=True,
            needs_stereo=True,
            photometric=True,
            requires_init=("depth", "mask"),
            official_loss="mask_refinement_loss",
            predict=predict_mask_refinement,
            loss=_loss_mask_refinement,
        ),
        TrainingStage(
            "depth_refinement",
            Mode.FULL,
            trains="depth",
            needs_masks=False,
            needs_stereo=True,
            photometric=True,
            requires_init=("depth", "mask"),
            official_loss="depth_refinement_loss",
            predict=predict_depth_refinement,
            loss=_loss_depth_refinement,
        ),
    )
}
