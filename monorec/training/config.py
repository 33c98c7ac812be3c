"""Training's configuration sections: what ``monorec train`` reads from configs/train/*.yaml."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional, Sequence, Union

from base import load_config, section, setting
from monorec.config import RuntimeConfig

# ------------------------------------------------------ training (monorec train)

# The four training stages of the paper (section 3.4), in the order they run.
TRAIN_STAGES = ("depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement")
TrainStage = Literal["depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement"]
# model.pretrained_resnet values beside a file path (monorec/training/pretrained.py reads them).
IMAGENET = "imagenet"  # torchvision's ImageNet ResNet-18 (the paper's): torch's hub cache, fetched when missing
RANDOM_ENCODER = "none"  # a random encoder on purpose (a warning says so)
DEPRECATED_HUB = "hub"  # the old name of imagenet: accepted with a deprecation note
NULL_ENCODER_REFUSED = (
    f"null is no longer accepted (it meant a random encoder): write {IMAGENET} (torchvision's ImageNet "
    f"weights, the paper's and the default) or {RANDOM_ENCODER} (a random encoder on purpose), or give a file"
)
MONITORED = Literal["loss", "abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3", "precision", "recall", "iou"]


@dataclass(frozen=True)
class TrainModelConfig:
    """The MonoRecModel being trained (official constructor options)."""

    inv_depth_min_max: tuple[float, float] = setting(
        (0.33, 0.0025), "inverse depth range (1/m) of the cost volume and outputs: nearest, farthest"
    )
    cv_depth_steps: int = setting(32, "cost-volume depth steps", ge=2, le=256)
    depth_large_model: bool = setting(False, "the official wider DepthModule")
    augmentation: Literal["none", "depth", "mask"] = setting(
        "depth",
        "training-time augmentation: depth = random flips (undone on the outputs), "
        "mask = resized crop + flip (mask_bootstrap only)",
    )
    freeze: tuple[Literal["depth", "mask"], ...] = setting(
        (), "modules kept fixed in this stage (no gradients, eval mode): depth = DepthModule, mask = MaskModule"
    )
    freeze_resnet: bool = setting(True, "keep the ResNet-18 feature extractor fixed (official default)")
    pretrained_resnet: Optional[str] = setting(
        IMAGENET,
        "encoder weights: imagenet = torchvision's ImageNet ResNet-18 (the paper's), from torch's hub cache, "
        "downloaded there when missing (not with runtime.offline); none = random on purpose (a warning); "
        "else a file. The old hub reads as imagenet (deprecated); the old null is refused",
    )

    def check(self) -> list[tuple[str, str]]:
        """Errors beyond the per-key bounds: ``(key, message)`` pairs, empty when the section is valid."""
        near, far = self.inv_depth_min_max
        if not (near > far > 0):
            return [("inv_depth_min_max", f"needs near > far > 0 (inverse depths), got {list(self.inv_depth_min_max)}")]
        if self.pretrained_resnet is None:
            # null was the old default, a silently random encoder: make the choice explicit.
            return [("pretrained_resnet", NULL_ENCODER_REFUSED)]
        return []


@dataclass(frozen=True)
class TrainDataConfig:
    """Training and validation samples (HDF5 shards, docs/shards.md)."""

    shards: Optional[str] = setting(None, "training shard folder (--shards overrides)")
    val_shards: Optional[str] = setting(None, "validation shard folder (--val-shards overrides); null = no validation")
    frame_count: int = setting(2, "temporal frames per sample", ge=2, le=8)
    target: Literal["sparse", "gt"] = setting(
        "sparse",
        "training depth target: sparse = DVSO only, 0 where DVSO has no value (the paper trains without LiDAR); "
        "gt = LiDAR / GT only",
    )
    val_target: Literal["sparse", "gt"] = setting("gt", "validation depth target (official: annotated LiDAR)")
    only_moving: bool = setting(
        False, "train only on samples whose auxiliary mask is non-empty (official index masks, mask stages)"
    )
    color_augmentation: bool = setting(True, "official colour jitter on training samples")
    batch_size: int = setting(
        8, "training samples per step: the global batch, divided among the ranks of a distributed run", ge=1
    )
    val_batch_size: int = setting(8, "validation samples per batch", ge=1)
    max_val_samples: Optional[int] = setting(None, "validate on the first N validation samples only; null = all", ge=1)
    num_workers: Optional[int] = setting(
        None,
        "loader worker processes (0 = in the training process); null = the CPUs (shared by a machine's ranks), "
        "at most 4",
        ge=0,
    )
    loader_timeout_s: float = setting(
        300.0,
        "seconds a loader worker may take for one batch before the run fails naming it (a stuck or stopped "
        "worker would hang the run); 0 = no limit",
        hashed=False,
        ge=0,
    )


@dataclass(frozen=True)
class LossConfig:
    """Loss weights and options (paper section 3.4; defaults are the paper's)."""

    ssim_weight: float = setting(0.85, "lambda: photometric error = lambda (1 - SSIM)/2 + (1 - lambda) L1", ge=0, le=1)
    sparse_weight: float = setting(4.0, "alpha: weight of the sparse (DVSO) inverse-depth L1 loss", ge=0)
    smoothness_weight: float = setting(
        1e-3, "beta at scale 0: edge-aware smoothness weight; scale s uses beta * 2^-s", ge=0
    )
    stereo_prior_weight: float = setting(
        4.0, "gamma: weight of the static-stereo prior L1(D_t, D_t^S) inside the mask (depth refinement, eq. 9)", ge=0
    )
    mask_weight: float = setting(1.0, "weight of the mask BCE L_mask in the mask refinement loss (eq. 8)", ge=0)
    use_stereo_frame: bool = setting(
        True, "the stereo frame is one of the frames of the per-pixel minimum in L_self (outside the mask)"
    )
    automask: bool = setting(
        True, "official auto-masking: drop a frame at pixels where its unwarped error is lower than the warped one"
    )
    stereo_border: int = setting(
        3, "pixels at the stereo frame's border that do not count (refinement stages' static stereo terms)", ge=0
    )
    mask_threshold: float = setting(
        0.5, "mask probability above which a pixel is moving (depth refinement regions)", gt=0, lt=1
    )
    upsample: Literal["nearest", "bilinear"] = setting(
        "nearest", "how coarse predictions are upsampled to full size for the losses (official: nearest)"
    )
    moving_pixel_ratio: Optional[float] = setting(
        None, "moving-pixel ratio for the mask BCE class weights; null = from the training shards' manifest", gt=0, lt=1
    )
    ignore_undecided: bool = setting(
        False,
        "the mask BCE leaves out the pixels of undecided instances (mvobj_ignore in the shards, "
        "build-masks export.ignore_mask); false = the official loss",
    )


@dataclass(frozen=True)
class OptimizerConfig:
    """Adam with a step learning-rate schedule (official optimizer and StepLR)."""

    type: Literal["Adam"] = setting("Adam", "optimizer (written to the checkpoint as optimizer.type)")
    lr: float = setting(1e-4, "initial learning rate", gt=0)
    weight_decay: float = setting(0.0, "Adam weight decay", ge=0)
    amsgrad: bool = setting(True, "AMSGrad variant (official)")
    lr_step_epochs: int = setting(
        65, "multiply the learning rate by lr_decay every this many epochs (StepLR step_size)", ge=1
    )
    lr_decay: float = setting(0.1, "StepLR gamma", gt=0, le=1)


@dataclass(frozen=True)
class TrainerConfig:
    """Epochs, checkpoints, monitoring and logging."""

    epochs: int = setting(70, "epochs to train", ge=1)
    steps_per_epoch: Optional[int] = setting(
        None, "optimisation steps per epoch; null = one pass over the training shards", ge=1
    )
    max_steps: Optional[int] = setting(
        None, "stop after this many steps in total (smoke runs); a checkpoint is written where it stops", ge=1
    )
    monitor: MONITORED = setting(
        "abs_rel", "validation value that picks model_best.pth (training value without validation)"
    )
    monitor_mode: Literal["min", "max"] = setting("min", "whether lower or higher monitored values are better")
    save_period: int = setting(1, "write checkpoint-epoch<N>.pth every this many epochs", ge=1)
    amp: bool = setting(False, "mixed precision (CUDA only; ignored with a note on the CPU)")
    tensorboard: bool = setting(True, "also log to TensorBoard in <out>/tensorboard when the package is installed")
    progress: bool = setting(True, "progress bar with loss and throughput on stderr")
    collective_timeout_s: float = setting(
        600.0,
        "runs of several processes (torchrun): seconds a rank waits for the others in one exchange "
        "(gradients, metrics, the end of the run) before the run fails",
        gt=0,
    )


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``monorec train`` needs; one file per stage in configs/train/."""

    stage: TrainStage = setting("depth_bootstrap", "which training stage this is")
    init_from: Optional[str] = setting(
        None, "checkpoint of the previous stage to start from (--init overrides); null = fresh weights"
    )
    model: TrainModelConfig = section(TrainModelConfig)
    data: TrainDataConfig = section(TrainDataConfig)
    loss: LossConfig = section(LossConfig)
    optimizer: OptimizerConfig = section(OptimizerConfig)
    trainer: TrainerConfig = section(TrainerConfig)
    runtime: RuntimeConfig = section(RuntimeConfig)

    def check(self) -> list[tuple[str, str]]:
        """Errors across sections (a frozen trained module, an augmentation for another stage); empty when valid."""
        errors = []
        trained = {
            "depth_bootstrap": "depth",
            "mask_bootstrap": "mask",
            "mask_refinement": "mask",
            "depth_refinement": "depth",
        }[self.stage]
        if trained in self.model.freeze:
            errors.append(("model.freeze", f"stage {self.stage} trains the {trained} module; it cannot be frozen"))
        if self.model.augmentation == "mask" and self.stage != "mask_bootstrap":
            errors.append(
                (
                    "model.augmentation",
                    f"'mask' (resized crops) is only for mask_bootstrap; {self.stage} needs 'depth' or 'none'",
                )
            )
        return errors


def load_train_config(path: Union[str, Path, None] = None, overrides: Sequence[str] = ()) -> TrainConfig:
    """Load a training YAML file (or only defaults) and ``--set`` overrides (see :func:`base.config.load_config`)."""
    return load_config(TrainConfig, path, overrides)
