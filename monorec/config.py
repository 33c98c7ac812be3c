"""The project's one configuration module: YAML files into frozen, typed objects.

Both command-line tools (``datagen`` and ``monorec``) load their configuration
here; everything below the CLIs takes the typed objects (or plain keyword
arguments), never dicts of strings.

* Files are read with ``yaml.safe_load``. A file may give any subset of the
  keys: the rest keep the defaults below, which are the paper's values.
* Unknown keys, wrong types and out-of-range values are rejected with a
  :class:`ConfigError` whose message names the key and the file (or the
  ``--set`` override) it came from.
* ``extends: other.yaml`` at the top of a file loads that file first (path
  relative to the file) and lets this one override it.
* ``--set section.key=value`` overrides any value; the value is parsed as YAML
  (``12``, ``0.4``, ``[256, 512]``, ``null``, ``true``).

The schema is a tree of frozen dataclasses. A field's ``metadata`` may hold
``ge``/``gt``/``le``/``lt`` bounds; a class may define ``check()`` returning
``[(key, message), ...]`` for rules that involve several fields.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional, Sequence, Union

import yaml

CONFIG_SCHEMA_VERSION = 1


class ConfigError(ValueError):
    """A configuration value was rejected; the message names key and source."""


def _bounds(doc: str = "", **bounds: float) -> dict:
    return {"doc": doc, **bounds}


def _f(default: Any, doc: str = "", **bounds: float) -> Any:
    """A scalar field with a default, a doc string and optional bounds."""
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata=_bounds(doc, **bounds))
    return field(default=default, metadata=_bounds(doc, **bounds))


def _section(cls: type) -> Any:
    return field(default_factory=cls)


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class CustomLayoutConfig:
    """File names of the custom dataset layout (see docs/custom-datasets.md)."""

    left_dir: str = _f("left", "folder of left images inside each sequence")
    right_dir: str = _f("right", "folder of right images; absent = monocular")
    camera_file: str = _f("camera.yaml", "intrinsics and baseline of the source images")
    poses_file: str = _f("poses.txt", "camera-to-world poses of the left camera")
    pose_format: Literal["auto", "kitti", "tum"] = _f("auto", "kitti: 12 floats per line; tum: t tx ty tz qx qy qz qw")
    times_file: str = _f("times.txt", "optional timestamps, one per image, when names are not timestamps")
    max_time_difference: float = _f(0.02, "seconds allowed between an image and its TUM pose", gt=0)
    sparse_depth_dir: str = _f("depth_sparse", "optional DVSO-encoded sparse depth PNGs")
    gt_depth_dir: str = _f("depth_gt", "optional KITTI-encoded (depth*256) GT depth PNGs")


@dataclass(frozen=True)
class DataConfig:
    """Which dataset layout to read and how frames become samples."""

    layout: Literal["kitti", "custom"] = _f("kitti", "dataset folder layout")
    target_size: tuple[int, int] = _f((256, 512), "H, W of every image the pipeline sees (multiples of 32)")
    left_dir: str = _f("image_2", "KITTI: left colour images")
    right_dir: str = _f("image_3", "KITTI: right colour images")
    poses: str = _f("poses", "KITTI: folder under the dataset root with <seq>.txt (e.g. poses_dvso)")
    sparse_depth_dir: str = _f("image_depth_sparse", "KITTI: DVSO sparse depth (optional)")
    gt_depth_dir: str = _f("image_depth_annotated", "KITTI: annotated LiDAR depth (optional)")
    frame_count: int = _f(2, "temporal frames around a keyframe (t-1, t+1 for 2)", ge=1, le=8)
    dilation: int = _f(1, "frame-id step between the keyframe and its temporal frames", ge=1)
    dvso_baseline_constant: float = _f(0.54, "the 0.54 of the DVSO depth encoding (metres)", gt=0)
    custom: CustomLayoutConfig = _section(CustomLayoutConfig)

    def check(self) -> list[tuple[str, str]]:
        h, w = self.target_size
        errors = []
        if h <= 0 or w <= 0 or h % 32 or w % 32:
            errors.append(("target_size", f"must be positive multiples of 32, got {list(self.target_size)}"))
        if self.frame_count % 2:
            errors.append(("frame_count", f"must be even (frames before and after the keyframe), got {self.frame_count}"))
        return errors


@dataclass(frozen=True)
class CostVolumeConfig:
    """The cost volume of the paper (eq. 2-4)."""

    inv_depth_min_max: tuple[float, float] = _f((0.33, 0.0025), "inverse depth range (1/m): nearest, farthest")
    depth_steps: int = _f(32, "depth samples, uniform in inverse depth", ge=2, le=256)
    alpha: float = _f(10.0, "sharpness of the multi-frame weights w_t' (eq. 4)", gt=0)
    patch_size: int = _f(3, "SSIM patch size", ge=3, le=3)

    def check(self) -> list[tuple[str, str]]:
        near, far = self.inv_depth_min_max
        if not (near > far > 0):
            return [("inv_depth_min_max", f"needs near > far > 0 (inverse depths), got {list(self.inv_depth_min_max)}")]
        return []


# --------------------------------------------------------------------- instances

COCO_MOVABLE = ("person", "bicycle", "car", "motorcycle", "bus", "train", "truck")


@dataclass(frozen=True)
class MaskRCNNConfig:
    weights: Optional[str] = _f(None, "COCO weights file; null = torch's hub cache")
    classes: tuple[str, ...] = _f(COCO_MOVABLE, "movable COCO class names kept")
    score_threshold: float = _f(0.5, "minimum detection score", ge=0, le=1)
    mask_threshold: float = _f(0.5, "mask probability above which a pixel belongs to the instance", ge=0, le=1)
    batch_size: int = _f(4, "keyframes per forward pass", ge=1)
    min_size: int = _f(800, "torchvision's internal resize (shorter side)", ge=32)
    max_size: int = _f(1333, "torchvision's internal resize (longer side)", ge=32)
    detections_per_image: int = _f(100, "detections kept per image (all classes, best first) before the class filter", ge=1)
    random_weights: bool = _f(False, "TESTS AND BENCHMARKS ONLY: randomly initialised weights, no file (meaningless detections; a warning is printed)")


@dataclass(frozen=True)
class InstanceFilesConfig:
    dir: str = _f("instances", "folder of each sequence with <frame:06d>.png (class_id*1000 + instance_id)")
    class_map: dict[int, str] = _f({1: "car", 2: "pedestrian"}, "class id -> name (KITTI-MOTS)")


@dataclass(frozen=True)
class InstancesConfig:
    backend: Literal["maskrcnn", "files"] = _f("maskrcnn", "where instance masks come from")
    min_pixels: int = _f(1, "instances with fewer pixels at the target size are dropped", ge=1)
    maskrcnn: MaskRCNNConfig = _section(MaskRCNNConfig)
    files: InstanceFilesConfig = _section(InstanceFilesConfig)


# ------------------------------------------------------------------------- depth


@dataclass(frozen=True)
class MonoRecDepthConfig:
    checkpoint: Optional[str] = _f(None, "DepthModule checkpoint (official or this project's)")
    trust_checkpoint: bool = _f(False, "allow arbitrary pickled objects in the checkpoint")


@dataclass(frozen=True)
class SGBMConfig:
    num_disparities: int = _f(128, "disparity search range in pixels of the target size (multiple of 16)", ge=16)
    block_size: int = _f(5, "matching block size (odd)", ge=1, le=15)
    uniqueness_ratio: int = _f(10, "OpenCV uniqueness ratio (%)", ge=0, le=100)
    speckle_window_size: int = _f(100, "OpenCV speckle filter window (0 = off)", ge=0)
    speckle_range: int = _f(2, "OpenCV speckle filter range", ge=0)
    disp12_max_diff: int = _f(1, "left-right consistency check tolerance in pixels (-1 = off)", ge=-1)
    pad_left: bool = _f(True, "pad the left band so its pixels get a disparity too")
    cover_depth_range: bool = _f(True, "raise num_disparities to reach the cost volume's nearest depth (fx * baseline * inv_depth_min_max[0])")
    p1: int = _f(8, "OpenCV P1 per channel and block pixel (smoothness penalty for +-1 disparity)", ge=0)
    p2: int = _f(32, "OpenCV P2 per channel and block pixel (larger jumps); must exceed p1", ge=1)
    mode: Literal["sgbm", "sgbm_3way", "hh", "hh4"] = _f("sgbm", "OpenCV StereoSGBM mode (sgbm: 5 paths; hh: 8 paths, slower)")

    def check(self) -> list[tuple[str, str]]:
        errors = []
        if self.num_disparities % 16:
            errors.append(("num_disparities", f"must be a multiple of 16, got {self.num_disparities}"))
        if self.block_size % 2 == 0:
            errors.append(("block_size", f"must be odd, got {self.block_size}"))
        if self.p2 <= self.p1:
            errors.append(("p2", f"must exceed p1 ({self.p1}), got {self.p2}"))
        return errors


@dataclass(frozen=True)
class ClassicalDepthConfig:
    stereo: Literal["sgbm", "cost_volume"] = _f("sgbm", "how D_t^S is computed")
    subpixel: bool = _f(True, "parabola refinement of the best cost-volume step")
    aggregation: Literal["box", "guided"] = _f("box", "cost aggregation before the best step: box filter, or edge-aware guided filter on the keyframe")
    guided_eps: float = _f(0.001, "guided filter regularisation (grey levels in [0, 1], squared); larger is closer to a box", gt=0)
    aggregation_window: int = _f(1, "box window (pixels, odd) over which cost-volume scores are averaged before the best step (1 = none)", ge=1, le=31)
    temporal_cost: Literal["weighted", "min"] = _f("weighted", "D_t from the paper's weighted volume C, or per step the best (min-error) temporal frame (occlusion-robust)")
    min_cost_margin: float = _f(0.0, "best step must beat the volume's mean by this much to be valid", ge=0)
    sgbm: SGBMConfig = _section(SGBMConfig)

    def check(self) -> list[tuple[str, str]]:
        if self.aggregation_window % 2 == 0:
            return [("aggregation_window", f"must be odd, got {self.aggregation_window}")]
        return []


@dataclass(frozen=True)
class DepthConfig:
    backend: Literal["monorec", "classical"] = _f("monorec", "how D_t and D_t^S are computed")
    monorec: MonoRecDepthConfig = _section(MonoRecDepthConfig)
    classical: ClassicalDepthConfig = _section(ClassicalDepthConfig)


# -------------------------------------------------------------------- perceptual


@dataclass(frozen=True)
class VGGConfig:
    weights: Optional[str] = _f(None, "ImageNet VGG-16 weights file; null = torch's hub cache")
    layers: int = _f(9, "use vgg16().features[:layers]", ge=1, le=31)
    random_weights: bool = _f(False, "TESTS AND BENCHMARKS ONLY: randomly initialised weights, no file (meaningless errors; a warning is printed)")
    stereo_threshold: float = _f(12.0, "t1: pe_stereo(x, D_t) above this is evidence", ge=0)
    temporal_threshold: float = _f(8.0, "t2: mean pe_t'(x, D_t^S) above this is evidence", ge=0)


@dataclass(frozen=True)
class SSIMErrorConfig:
    stereo_threshold: float = _f(0.2, "t1 for the weight-free error (1-SSIM)/2", ge=0, le=1)
    temporal_threshold: float = _f(0.2, "t2 for the weight-free error (1-SSIM)/2", ge=0, le=1)


@dataclass(frozen=True)
class PerceptualConfig:
    backend: Literal["vgg16", "ssim"] = _f("vgg16", "perceptual error between keyframe and warped frames")
    vgg16: VGGConfig = _section(VGGConfig)
    ssim: SSIMErrorConfig = _section(SSIMErrorConfig)


# ------------------------------------------------------------- moving and match


@dataclass(frozen=True)
class MovingConfig:
    depth_ratio_threshold: float = _f(1.5, "t3: max(D_t/D_t^S, D_t^S/D_t) above this is evidence", gt=1)
    min_votes: int = _f(2, "a pixel is moving when at least this many of the 3 criteria hold", ge=1, le=3)
    temporal_reduction: Literal["mean", "min"] = _f("mean", "combine pe_t' over temporal frames (paper: mean)")
    min_evidence_pixels: int = _f(20, "instances with fewer pixels of valid evidence are undecided", ge=1)
    min_valid_criteria: int = _f(2, "valid criteria a pixel needs to be decided (paper: 2); below min_votes, all valid ones must hold", ge=1, le=3)
    occlusion: Literal["none", "static_depth"] = _f("none", "drop a temporal frame at pixels hidden there by a nearer surface of its own static depth (paper: none)")
    occlusion_tolerance: float = _f(0.1, "relative depth margin of the occlusion test", ge=0)
    depth_test: Literal["ratio", "inverse_difference"] = _f("ratio", "criterion 3: max(D_t/D_t^S, D_t^S/D_t) > t3 (paper), or |1/D_t - 1/D_t^S| > inverse_depth_threshold (cost-volume noise is uniform in inverse depth)")
    inverse_depth_threshold: float = _f(0.012, "criterion 3 with depth_test inverse_difference, 1/m", gt=0)
    min_texture: float = _f(0.0, "errors e1, e2 count only where the keyframe's 3x3 grey standard deviation (0..1) reaches this (0 = everywhere, paper)", ge=0, le=0.5)
    pooling: Literal["pixel", "instance"] = _f("pixel", "apply the rule per pixel (paper) or to each instance's mean errors and median depth ratio")
    pool_min_pixels: int = _f(5, "instance pooling: valid pixels a criterion needs within an instance", ge=1)
    silhouette: bool = _f(False, "instance pooling: a further criterion, the share of an instance's pixels that the camera motion alone (at D_t^S) moves off its outline in t' (texture-free; paper: off)")
    silhouette_threshold: float = _f(0.2, "silhouette criterion: largest leave share over the temporal frames above this is evidence", ge=0, le=1)
    silhouette_erosion: int = _f(1, "silhouette criterion: pixels removed from each mask outline first (mask uncertainty)", ge=0, le=16)
    silhouette_disparity_tolerance: float = _f(1.0, "silhouette criterion: a pixel leaves only if it does for every static depth within this stereo disparity (pixels) of D_t^S", ge=0)
    silhouette_min_pixels: int = _f(20, "silhouette criterion: counted pixels a temporal frame needs to give a share", ge=1)

    def check(self) -> list[tuple[str, str]]:
        if self.silhouette and self.pooling != "instance":
            return [("silhouette", "needs pooling: instance (it is a criterion on whole instances)")]
        return []


@dataclass(frozen=True)
class MatchConfig:
    iou_threshold: float = _f(0.25, "minimum IoU with a same-class instance of t-1 / t+1", ge=0, le=1)
    moving_ratio_threshold: float = _f(0.4, "accept when the mean moving-pixel ratio exceeds this", ge=0, le=1)


@dataclass(frozen=True)
class ExportConfig:
    previews: bool = _f(True, "write aux/<frame>.png previews")


# --------------------------------------------------------- workflow and shards


@dataclass(frozen=True)
class WorkflowConfig:
    retries: int = _f(2, "per-task retries before a frame is recorded as failed", ge=0)
    work_dir: Optional[str] = _f(None, "stage cache; null = <out>/.work")
    threads: int = _f(1, "torch and OpenCV CPU threads inside one stage task, the same in-process and on dask workers (results are bit-identical across runs with the same value)", ge=1)


@dataclass(frozen=True)
class ShardsConfig:
    samples_per_shard: int = _f(256, "training samples per HDF5 file", ge=1)
    compression: Literal["none", "lzf", "gzip"] = _f("none", "HDF5 filter for images (none: fastest random reads, docs/shards.md)")
    target_compression: Literal["none", "lzf", "gzip"] = _f("gzip", "HDF5 filter for depth targets and masks (mostly zeros)")
    compression_level: int = _f(1, "gzip level of either filter", ge=0, le=9)


@dataclass(frozen=True)
class DemoConfig:
    frames: int = _f(30, "frames of the synthetic sequence", ge=3)
    seed: int = _f(0, "scene seed", ge=0)
    size: tuple[int, int] = _f((256, 512), "rendered H, W")
    sequence: str = _f("00", "sequence name")


@dataclass(frozen=True)
class RuntimeConfig:
    device: Literal["auto", "cpu", "cuda"] = _f("auto", "auto = cuda when available")
    seed: int = _f(0, "seed for anything random", ge=0)


@dataclass(frozen=True)
class PipelineConfig:
    """Everything ``datagen`` needs; one section per stage."""

    data: DataConfig = _section(DataConfig)
    cost_volume: CostVolumeConfig = _section(CostVolumeConfig)
    instances: InstancesConfig = _section(InstancesConfig)
    depth: DepthConfig = _section(DepthConfig)
    perceptual: PerceptualConfig = _section(PerceptualConfig)
    moving: MovingConfig = _section(MovingConfig)
    match: MatchConfig = _section(MatchConfig)
    export: ExportConfig = _section(ExportConfig)
    workflow: WorkflowConfig = _section(WorkflowConfig)
    shards: ShardsConfig = _section(ShardsConfig)
    demo: DemoConfig = _section(DemoConfig)
    runtime: RuntimeConfig = _section(RuntimeConfig)


# ------------------------------------------------------ training (monorec train)

# The four training stages of the paper (section 3.4), in the order they run.
TRAIN_STAGES = ("depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement")
TrainStage = Literal["depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement"]
MONITORED = Literal["loss", "abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3", "precision", "recall", "iou"]


@dataclass(frozen=True)
class TrainModelConfig:
    """The MonoRecModel being trained (official constructor options)."""

    inv_depth_min_max: tuple[float, float] = _f((0.33, 0.0025), "inverse depth range (1/m) of the cost volume and outputs: nearest, farthest")
    cv_depth_steps: int = _f(32, "cost-volume depth steps", ge=2, le=256)
    depth_large_model: bool = _f(False, "the official wider DepthModule")
    augmentation: Literal["none", "depth", "mask"] = _f("depth", "training-time augmentation: depth = random flips (undone on the outputs), mask = resized crop + flip (mask_bootstrap only)")
    freeze: tuple[Literal["depth", "mask"], ...] = _f((), "modules kept fixed in this stage (no gradients, eval mode): depth = DepthModule, mask = MaskModule")
    freeze_resnet: bool = _f(True, "keep the ResNet-18 feature extractor fixed (official default)")
    pretrained_resnet: Optional[str] = _f(None, "ImageNet ResNet-18 weights: null = random (never downloaded), 'hub' = torch's hub cache, else a file (the paper used ImageNet weights)")

    def check(self) -> list[tuple[str, str]]:
        near, far = self.inv_depth_min_max
        if not (near > far > 0):
            return [("inv_depth_min_max", f"needs near > far > 0 (inverse depths), got {list(self.inv_depth_min_max)}")]
        return []


@dataclass(frozen=True)
class TrainDataConfig:
    """Training and validation samples (HDF5 shards, docs/shards.md)."""

    shards: Optional[str] = _f(None, "training shard folder (--shards overrides)")
    val_shards: Optional[str] = _f(None, "validation shard folder (--val-shards overrides); null = no validation")
    frame_count: int = _f(2, "temporal frames per sample", ge=2, le=8)
    target: Literal["sparse", "gt"] = _f("sparse", "training depth target: sparse = DVSO where known, else GT (official); gt = GT only")
    val_target: Literal["sparse", "gt"] = _f("gt", "validation depth target (official: annotated LiDAR)")
    only_moving: bool = _f(False, "train only on samples whose auxiliary mask is non-empty (official index masks, mask stages)")
    color_augmentation: bool = _f(True, "official colour jitter on training samples")
    batch_size: int = _f(8, "training samples per step", ge=1)
    val_batch_size: int = _f(8, "validation samples per batch", ge=1)
    max_val_samples: Optional[int] = _f(None, "validate on the first N validation samples only; null = all", ge=1)
    num_workers: int = _f(4, "DataLoader worker processes (0 = in the training process)", ge=0)


@dataclass(frozen=True)
class LossConfig:
    """Loss weights and options (paper section 3.4; defaults are the paper's)."""

    ssim_weight: float = _f(0.85, "lambda: photometric error = lambda (1 - SSIM)/2 + (1 - lambda) L1", ge=0, le=1)
    sparse_weight: float = _f(4.0, "alpha: weight of the sparse (DVSO) inverse-depth L1 loss", ge=0)
    smoothness_weight: float = _f(1e-3, "beta at scale 0: edge-aware smoothness weight; scale s uses beta * 2^-s", ge=0)
    stereo_prior_weight: float = _f(4.0, "gamma: weight of the static-stereo prior L1(D_t, D_t^S) inside the mask (depth refinement, eq. 9)", ge=0)
    mask_weight: float = _f(1.0, "weight of the mask BCE L_mask in the mask refinement loss (eq. 8)", ge=0)
    use_stereo_frame: bool = _f(True, "the stereo frame is one of the frames of the per-pixel minimum in L_self (outside the mask)")
    automask: bool = _f(True, "official auto-masking: drop a frame at pixels where its unwarped error is lower than the warped one")
    stereo_border: int = _f(3, "pixels at the stereo frame's border that do not count (refinement stages' static stereo terms)", ge=0)
    mask_threshold: float = _f(0.5, "mask probability above which a pixel is moving (depth refinement regions)", gt=0, lt=1)
    upsample: Literal["nearest", "bilinear"] = _f("nearest", "how coarse predictions are upsampled to full size for the losses (official: nearest)")
    moving_pixel_ratio: Optional[float] = _f(None, "moving-pixel ratio for the mask BCE class weights; null = from the training shards' manifest", gt=0, lt=1)


@dataclass(frozen=True)
class OptimizerConfig:
    """Adam with a step learning-rate schedule (official optimizer and StepLR)."""

    type: Literal["Adam"] = _f("Adam", "optimizer (written to the checkpoint as optimizer.type)")
    lr: float = _f(1e-4, "initial learning rate", gt=0)
    weight_decay: float = _f(0.0, "Adam weight decay", ge=0)
    amsgrad: bool = _f(True, "AMSGrad variant (official)")
    lr_step_epochs: int = _f(65, "multiply the learning rate by lr_decay every this many epochs (StepLR step_size)", ge=1)
    lr_decay: float = _f(0.1, "StepLR gamma", gt=0, le=1)


@dataclass(frozen=True)
class TrainerConfig:
    """Epochs, checkpoints, monitoring and logging."""

    epochs: int = _f(70, "epochs to train", ge=1)
    steps_per_epoch: Optional[int] = _f(None, "optimisation steps per epoch; null = one pass over the training shards", ge=1)
    max_steps: Optional[int] = _f(None, "stop after this many steps in total (smoke runs); a checkpoint is written where it stops", ge=1)
    monitor: MONITORED = _f("abs_rel", "validation value that picks model_best.pth (training value without validation)")
    monitor_mode: Literal["min", "max"] = _f("min", "whether lower or higher monitored values are better")
    save_period: int = _f(1, "write checkpoint-epoch<N>.pth every this many epochs", ge=1)
    amp: bool = _f(False, "mixed precision (CUDA only; ignored with a note on the CPU)")
    tensorboard: bool = _f(True, "also log to TensorBoard in <out>/tensorboard when the package is installed")
    progress: bool = _f(True, "progress bar with loss and throughput on stderr")


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``monorec train`` needs; one file per stage in configs/train/."""

    stage: TrainStage = _f("depth_bootstrap", "which training stage this is")
    init_from: Optional[str] = _f(None, "checkpoint of the previous stage to start from (--init overrides); null = fresh weights")
    model: TrainModelConfig = _section(TrainModelConfig)
    data: TrainDataConfig = _section(TrainDataConfig)
    loss: LossConfig = _section(LossConfig)
    optimizer: OptimizerConfig = _section(OptimizerConfig)
    trainer: TrainerConfig = _section(TrainerConfig)
    runtime: RuntimeConfig = _section(RuntimeConfig)

    def check(self) -> list[tuple[str, str]]:
        errors = []
        trained = {"depth_bootstrap": "depth", "mask_bootstrap": "mask", "mask_refinement": "mask",
                   "depth_refinement": "depth"}[self.stage]
        if trained in self.model.freeze:
            errors.append(("model.freeze", f"stage {self.stage} trains the {trained} module; it cannot be frozen"))
        if self.model.augmentation == "mask" and self.stage != "mask_bootstrap":
            errors.append(("model.augmentation", f"'mask' (resized crops) is only for mask_bootstrap; {self.stage} needs 'depth' or 'none'"))
        return errors


# ----------------------------------------------------------------- the loader


def load_config(
    path: Union[str, Path, None] = None,
    overrides: Sequence[str] = (),
    schema: type = PipelineConfig,
) -> Any:
    """Load a YAML file (or only defaults) and ``--set`` overrides into ``schema``.

    Args:
        path: YAML file; ``None`` gives the defaults.
        overrides: ``"section.key=value"`` strings, applied in order after the file.
        schema: the root dataclass (``PipelineConfig`` or a training config).

    Raises:
        ConfigError: a missing or malformed file, an unknown key, a wrong type or
            an out-of-range value; the message names the key and its source.
    """
    raw: dict = {}
    origin: dict[str, str] = {}
    if path is not None:
        path = Path(path)
        raw = _read_with_extends(path, origin, seen=())
    for item in overrides:
        key, value = parse_override(item)
        _set_dotted(raw, key, value, item)
        parts = key.split(".")
        for i in range(1, len(parts)):
            origin.setdefault(".".join(parts[:i]), f"--set {item}")
        origin[key] = f"--set {item}"
    return _build(schema, raw, "", origin, str(path) if path else "defaults")


def _read_with_extends(path: Path, origin: dict[str, str], seen: tuple) -> dict:
    """Read a YAML file; ``extends: other.yaml`` (relative to it) loads a base first."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'extends' forms a cycle")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file: {exc.strerror or exc}") from None
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, got {type(loaded).__name__}")
    base: dict = {}
    parent = loaded.pop("extends", None)
    if parent is not None:
        if not isinstance(parent, str):
            raise ConfigError(f"{path}: extends: expected a file name, got {parent!r}")
        base = _read_with_extends(path.parent / parent, origin, seen + (path.resolve(),))
    _record_origin(loaded, "", str(path), origin)
    return _merge(base, loaded)


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``"a.b=value"`` into the key and the YAML-parsed value."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set {item}: expected section.key=value")
    try:
        value = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {item}: the value is not valid YAML: {exc}") from None
    return key, value


def _record_origin(raw: Any, prefix: str, source: str, origin: dict[str, str]) -> None:
    if isinstance(raw, dict):
        for key, value in raw.items():
            dotted = f"{prefix}{key}"
            origin[dotted] = source
            _record_origin(value, dotted + ".", source, origin)


def _set_dotted(raw: dict, key: str, value: Any, item: str) -> None:
    node = raw
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"--set {item}: '{part}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def _source_of(key: str, origin: Mapping[str, str], default: str) -> str:
    while key:
        if key in origin:
            return origin[key]
        key = key.rpartition(".")[0]
    return default


def _build(cls: type, raw: Any, prefix: str, origin: Mapping[str, str], default_source: str) -> Any:
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(raw, dict):
        src = _source_of(prefix.rstrip("."), origin, default_source)
        raise ConfigError(f"{src}: {where}: expected a mapping (section), got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in raw:
        if key not in names:
            dotted = f"{prefix}{key}"
            known = ", ".join(sorted(names))
            raise ConfigError(f"{_source_of(dotted, origin, default_source)}: unknown key '{dotted}' (known in {where}: {known})")
    values = {}
    for name, f in names.items():
        dotted = f"{prefix}{name}"
        if name not in raw:
            continue
        typ = hints[name]
        if dataclasses.is_dataclass(typ):
            values[name] = _build(typ, raw[name], dotted + ".", origin, default_source)
            continue
        src = _source_of(dotted, origin, default_source)
        value = _convert(raw[name], typ, dotted, src)
        _check_bounds(value, f, dotted, src)
        values[name] = value
    obj = cls(**values)
    check = getattr(obj, "check", None)
    for key, message in (check() if check else []):
        dotted = f"{prefix}{key}"
        raise ConfigError(f"{_source_of(dotted, origin, default_source)}: {dotted}: {message}")
    return obj


def _type_name(typ: Any) -> str:
    """A readable annotation: ``int``, ``tuple[int, int]``, ``'a' | 'b'``, ``str | null``."""
    origin, args = typing.get_origin(typ), typing.get_args(typ)
    if origin is Literal:
        return " \\| ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in args)
    if origin in (tuple, dict):
        inner = ", ".join("..." if a is Ellipsis else _type_name(a) for a in args)
        return f"{origin.__name__}[{inner}]"
    return getattr(typ, "__name__", None) or str(typ).replace("typing.", "")


def _convert(value: Any, typ: Any, key: str, src: str) -> Any:
    """Check ``value`` against the annotation ``typ`` and convert lists to tuples."""

    def fail(expected: str) -> ConfigError:
        return ConfigError(f"{src}: {key}: expected {expected}, got {value!r}")

    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _convert(value, inner[0], key, src)
        raise TypeError(f"unsupported union {typ}")
    if origin is Literal:
        if value not in args:
            raise fail("one of " + ", ".join(repr(a) for a in args))
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise fail(f"a list ({_type_name(typ)})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]", src) for i, v in enumerate(value))
        if len(value) != len(args):
            raise fail(f"a list of {len(args)} values")
        return tuple(_convert(v, a, f"{key}[{i}]", src) for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise fail("a mapping")
        kt, vt = args
        return {_convert(k, kt, f"{key}.{k}", src): _convert(v, vt, f"{key}.{k}", src) for k, v in value.items()}
    if typ is bool:
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail("a number")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise fail("a string")
        return value
    raise TypeError(f"unsupported config type {typ} for {key}")


def _check_bounds(value: Any, f: dataclasses.Field, key: str, src: str) -> None:
    meta = f.metadata
    items = value if isinstance(value, tuple) else (value,)
    for v in items:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        for name, test, word in (
            ("ge", lambda a, b: a >= b, ">="),
            ("gt", lambda a, b: a > b, ">"),
            ("le", lambda a, b: a <= b, "<="),
            ("lt", lambda a, b: a < b, "<"),
        ):
            if name in meta and not test(v, meta[name]):
                raise ConfigError(f"{src}: {key}: must be {word} {meta[name]}, got {value!r}")


# ------------------------------------------------------------------- helpers


def to_plain(obj: Any) -> Any:
    """A config object as plain YAML/JSON data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


def config_hash(*sections: Any) -> str:
    """A short, stable hash of config sections (for cache keys)."""
    text = json.dumps([to_plain(s) for s in sections], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def dump_yaml(obj: Any) -> str:
    """The config as YAML text, keys in schema order."""
    return yaml.safe_dump(to_plain(obj), sort_keys=False)


def describe_schema(cls: type = PipelineConfig, prefix: str = "") -> list[tuple[str, str, Any, str]]:
    """``(key, type, default, doc)`` for every leaf of the schema (for docs)."""
    rows = []
    hints = typing.get_type_hints(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(typ):
            rows.extend(describe_schema(typ, key + "."))
        else:
            rows.append((key, _type_name(typ), to_plain(getattr(defaults, f.name)), f.metadata.get("doc", "")))
    return rows


def markdown_reference(cls: type = PipelineConfig) -> str:
    """The schema as a Markdown table (docs/configuration.md embeds it)."""
    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, typ, default, doc in describe_schema(cls):
        shown = json.dumps(default) if not isinstance(default, str) else default
        lines.append(f"| `{key}` | {typ} | `{shown}` | {doc} |")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m monorec.config [train] > table for docs/configuration.md (docs/training.md)
    import sys

    print(markdown_reference(TrainConfig if sys.argv[1:] == ["train"] else PipelineConfig))
