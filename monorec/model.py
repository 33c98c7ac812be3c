"""MonoRecModel: cost volume, ResNet-18 features, MaskModule and DepthModule.

Drop-in for the official ``MonoRecModel``: same constructor options and
defaults, same state-dict names (``_feature_extractor.*``, ``att_module.*``,
``depth_module.*``) and the same output keys.
"""

from __future__ import annotations

import enum
import os
from typing import Iterable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from monorec import checkpoints
from monorec.augmentation import make_augmentation
from monorec.cost_volume import CostVolume, CostVolumeModule, cost_volume_depths
from monorec.depth_module import DepthModule, to_inverse_depth
from monorec.mask_module import MaskModule
from monorec.resnet_encoder import ResnetEncoder

# Constructor arguments that name checkpoint files (official configs keep them).
CHECKPOINT_LOCATION_ARGS = ("checkpoint_location", "mask_cp_loc", "depth_cp_loc")


class Mode(enum.IntEnum):
    """What the model runs (the official ``pretrain_mode`` values)."""

    FULL = 0  # MaskModule masks the cost volume, DepthModule predicts depth
    DEPTH = 1  # DepthModule only, on the unmasked cost volume (no att_module)
    MASK = 2  # MaskModule only; "result" is the mask (no depth_module)
    DEPTH_AUX_MASK = 3  # DepthModule only, cost volume masked by sample["mvobj_mask"]

    @classmethod
    def parse(cls, value: "Mode | int | bool | str") -> "Mode":
        """A :class:`Mode` from itself, its int value (or bool) or its name (any case)."""
        return cls[value.upper()] if isinstance(value, str) else cls(int(value))


class MonoRecModel(nn.Module):
    """The MonoRec network (Wimbauer et al., CVPR 2021).

    Args mirror the official ones; the differences are noted:
        inv_depth_min_max: (largest, smallest) inverse depth, 1/m.
        cv_depth_steps: Depth steps D of the cost volume.
        pretrain_mode: :class:`Mode` (or its int / name).
        pretrain_dropout, pretrain_dropout_mode: Cost-volume dropout while
            training in Mode.DEPTH (0 = patches of 8x8 pixels, 1 = whole image).
        augmentation: None, "depth" or "mask": training-time augmentation
            (:mod:`monorec.augmentation`).
        use_mono, use_stereo, use_ssim, sfcv_mult_mask, cv_patch_size: cost volume.
        simple_mask: Must be False (the official SimpleMaskModule is unused).
        mask_use_cv, mask_use_feats: MaskModule ablations.
        depth_large_model: The wider DepthModule.
        no_cv: Feed an all-zero cost volume.
        freeze_resnet: No gradients for the ResNet (official default).
        freeze_module: Names ("depth", "att") of modules to freeze.
        checkpoint_location, mask_cp_loc, depth_cp_loc: Checkpoint paths (or lists)
            loaded as the official constructor does (non-strict), through
            :mod:`monorec.checkpoints`: tensors, plain data and the inert
            stand-ins of :data:`~monorec.checkpoints.OFFICIAL_CONFIG_GLOBALS`
            only, unless ``trust_checkpoints``.
        alpha: Sharpness of the multi-frame weights (new; official 10).
        pretrained_resnet: ImageNet ResNet-18 weights: False (default, random),
            True (torch hub cache) or a path. Never downloaded.
        trust_checkpoints: Allow the constructor's checkpoints to unpickle
            arbitrary objects (new; default False).
    """

    def __init__(
        self,
        inv_depth_min_max: Sequence[float] = (0.33, 0.0025),
        cv_depth_steps: int = 32,
        pretrain_mode: "Mode | int | bool | str" = 0,
        pretrain_dropout: float = 0.0,
        pretrain_dropout_mode: int = 0,
        augmentation: str | None = None,
        use_mono: bool = True,
        use_stereo: bool = False,
        use_ssim: "bool | int" = True,
        sfcv_mult_mask: bool = True,
        simple_mask: bool = False,
        mask_use_cv: bool = True,
        mask_use_feats: bool = True,
        cv_patch_size: int = 3,
        depth_large_model: bool = False,
        no_cv: bool = False,
        freeze_resnet: bool = True,
        freeze_module: Sequence[str] = (),
        checkpoint_location=None,
        mask_cp_loc=None,
        depth_cp_loc=None,
        *,
        alpha: float = 10.0,
        pretrained_resnet: bool | str | os.PathLike = False,
        trust_checkpoints: bool = False,
    ) -> None:
        super().__init__()
        if simple_mask:
            raise NotImplementedError("simple_mask=True (official SimpleMaskModule) is not supported")
        self.augmenter = make_augmentation(augmentation)
        self.mode = Mode.parse(pretrain_mode)
        self.inv_depth_min_max = tuple(inv_depth_min_max)
        self.cv_depth_steps = cv_depth_steps
        self.pretrain_dropout, self.pretrain_dropout_mode = pretrain_dropout, pretrain_dropout_mode
        self.no_cv = no_cv
        self._feature_extractor = ResnetEncoder(pretrained=pretrained_resnet)
        if freeze_resnet:
            self._feature_extractor.requires_grad_(False)
        self.cv_module = CostVolumeModule(
            use_mono=use_mono,
            use_stereo=use_stereo,
            use_ssim=use_ssim,
            patch_size=cv_patch_size,
            alpha=alpha,
            sfcv_mult_mask=sfcv_mult_mask,
        )
        features = self._feature_extractor.num_ch_enc
        if self.mode in (Mode.FULL, Mode.MASK):
            self.att_module = MaskModule(cv_depth_steps, features, use_cv=mask_use_cv, use_features=mask_use_feats)
        if self.mode != Mode.MASK:
            self.depth_module = DepthModule(cv_depth_steps, features, large_model=depth_large_model)
        for part, locations in (("all", checkpoint_location), ("mask", mask_cp_loc), ("depth", depth_cp_loc)):
            for location in [] if locations is None else locations if isinstance(locations, list) else [locations]:
                checkpoints.load_into(
                    self,
                    location,
                    part=part,
                    strict=False,
                    trust=trust_checkpoints,
                    allowed_globals=checkpoints.OFFICIAL_CONFIG_GLOBALS,
                )
        for name in freeze_module:
            getattr(self, f"{name}_module").eval().requires_grad_(False)

    @property
    def pretrain_mode(self) -> int:
        """The official ``pretrain_mode`` int of :attr:`mode`."""
        return int(self.mode)

    def depths(self, device: torch.device | str | None = None) -> torch.Tensor:
        """(D,) cost-volume depths in metres, farthest first."""
        return cost_volume_depths(self.inv_depth_min_max, self.cv_depth_steps, device=device)

    def compute_cost_volume(
        self, sample: dict, use_mono: bool | None = None, use_stereo: bool | None = None
    ) -> CostVolume:
        """Cost volume of a sample dict with this model's settings.

        ``use_mono=False, use_stereo=True`` gives the stereo volume C^S.
        """
        return self.cv_module(sample, self.depths(sample["keyframe"].device), use_mono, use_stereo)

    def image_features(self, keyframe: torch.Tensor) -> list[torch.Tensor]:
        """The five ResNet-18 maps of a (B, 3, H, W) keyframe in [-0.5, 0.5]."""
        return self._feature_extractor(keyframe + 0.5)

    def predict_inverse_depths(
        self,
        keyframe: torch.Tensor,
        cost_volume: torch.Tensor,
        cv_mask: torch.Tensor | None = None,
        image_features: Sequence[torch.Tensor] | None = None,
    ) -> list[torch.Tensor]:
        """Run the DepthModule on a given cost volume.

        Args:
            keyframe: (B, 3, H, W) in [-0.5, 0.5].
            cost_volume: (B, D, H, W), e.g. ``compute_cost_volume(...).cost_volume``.
            cv_mask: Optional (B, 1, H, W); the volume is multiplied by (1 - cv_mask).
            image_features: Precomputed :meth:`image_features`, if at hand.

        Returns:
            Four (B, 1, H/s, W/s) inverse depths (1/m), s = 1, 2, 4, 8.
        """
        if cv_mask is not None:
            cost_volume = (1 - cv_mask) * cost_volume
        features = self.image_features(keyframe) if image_features is None else image_features
        p = self.depth_module(cost_volume, keyframe, features, channels_last=self.training)
        return [to_inverse_depth(x, self.inv_depth_min_max) for x in p]

    def predict_mask(
        self,
        keyframe: torch.Tensor,
        single_frame_cvs: Sequence[torch.Tensor],
        image_features: Sequence[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Run the MaskModule: (B, 1, H, W) moving-object probability."""
        features = self.image_features(keyframe) if image_features is None else image_features
        return self.att_module(single_frame_cvs, features, channels_last=self.training)

    def forward(self, sample: dict) -> dict:
        """Official forward pass.

        Args:
            sample: Dict with ``keyframe``, ``keyframe_pose``, ``keyframe_intrinsics``,
                ``frames``, ``poses``, ``intrinsics`` (and the ``stereoframe*`` keys
                with use_stereo, ``mvobj_mask`` in Mode.DEPTH_AUX_MASK).

        Returns:
            A new dict: the sample's entries plus ``cost_volume`` (B, D, H, W; masked
            by ``1 - cv_mask`` except in Mode.MASK), ``single_frame_cvs``, ``image_features``,
            ``cv_mask`` (B, 1, H, W), ``predicted_inverse_depths`` (finest first) and
            ``mask`` unless Mode.MASK, and ``result`` (inverse depth at full
            resolution, or the mask in Mode.MASK).
        """
        out = dict(sample)
        keyframe = sample["keyframe"]
        if self.no_cv:
            cost_volume = keyframe.new_zeros(keyframe.shape[0], self.cv_depth_steps, *keyframe.shape[2:])
            out.update(
                cost_volume=cost_volume, single_frame_cvs=[torch.zeros_like(cost_volume) for _ in sample["poses"]]
            )
        else:
            cv = self.compute_cost_volume(sample)
            out.update(cost_volume=cv.cost_volume, single_frame_cvs=cv.single_frame_cvs)
        out.update(
            inv_depth_min=keyframe.new_tensor([self.inv_depth_min_max[0]]),
            inv_depth_max=keyframe.new_tensor([self.inv_depth_min_max[1]]),
            cv_depth_steps=keyframe.new_tensor([self.cv_depth_steps], dtype=torch.int32),
        )
        augment = self.augmenter is not None and self.training
        if augment:
            self.augmenter.apply(out)
        out["image_features"] = self.image_features(out["keyframe"])
        out["cv_mask"] = self._cv_mask(out)
        if self.mode != Mode.MASK:
            out["cost_volume"] = (1 - out["cv_mask"]) * out["cost_volume"]
            p = self.depth_module(
                out["cost_volume"], out["keyframe"], out["image_features"], channels_last=self.training
            )
            out["predicted_inverse_depths"] = [to_inverse_depth(x, self.inv_depth_min_max) for x in p]
        if augment:
            self.augmenter.revert(out)
        if self.mode == Mode.MASK:
            out["result"] = out["cv_mask"]
        else:
            out.update(result=out["predicted_inverse_depths"][0], mask=out["cv_mask"])
        return out

    def _cv_mask(self, out: dict) -> torch.Tensor:
        keyframe = out["keyframe"]
        b, _, h, w = keyframe.shape
        if self.mode in (Mode.FULL, Mode.MASK):
            return self.att_module(out["single_frame_cvs"], out["image_features"], channels_last=self.training)
        if self.mode == Mode.DEPTH_AUX_MASK:
            return out["mvobj_mask"].clone().detach()
        if not self.training:
            return keyframe.new_zeros(b, 1, h, w)
        # NOTE: official training-time cost-volume dropout, kept as it is: a
        # dropout with p = 1 - pretrain_dropout on ones, so a kept cell is
        # 1 / pretrain_dropout (not 1), and pretrain_dropout = 0 masks nothing.
        if self.pretrain_dropout_mode == 0:
            cells = F.dropout(keyframe.new_ones(b, 1, h // 8, w // 8), p=1 - self.pretrain_dropout)
            return F.interpolate(cells, size=(h, w), mode="nearest")
        return F.dropout(keyframe.new_ones(b, 1, 1, 1), p=1 - self.pretrain_dropout).expand(-1, -1, h, w)


def model_from_checkpoint(
    path: str | os.PathLike, *, allowed_globals: Iterable = (), trust: bool = False, **overrides
) -> MonoRecModel:
    """Build a :class:`MonoRecModel` with a checkpoint's arch args and load its weights strictly.

    ``overrides`` replace arch args of the stored config.

    Checkpoint-location arguments of the stored config are ignored: the
    weights come from this file.
    """
    checkpoint = checkpoints.load_checkpoint(path, allowed_globals=allowed_globals, trust=trust)
    args = {k: v for k, v in checkpoints.model_arch_args(checkpoint).items() if k not in CHECKPOINT_LOCATION_ARGS}
    args.update(overrides)
    model = MonoRecModel(**args)
    checkpoints.load_into(model, checkpoint, strict=True)
    return model
