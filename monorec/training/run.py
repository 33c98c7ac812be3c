"""Train one MonoRec stage on HDF5 shards: :func:`train` (``monorec train`` calls it).

It builds the stage's model, starts it from the previous stage's checkpoint
(``init``) or resumes an interrupted run (``resume``), and runs
:class:`monorec.training.loop.Trainer`. Everything it writes goes to ``out``:
``checkpoint-epoch<N>.pth``, ``model_best.pth``, ``checkpoint-step<N>.pth``
(a capped run), ``metrics.csv``, ``steps.csv``, ``config.yaml`` and, when
installed, ``tensorboard/``.

Under torchrun (``monorec train --nproc N``, docs/training.md) each process
runs :func:`train`: it joins the process group, reads its share of every
global batch and trains through DDP; rank 0 alone writes into ``out``.
"""

from __future__ import annotations

import dataclasses
import math
import random
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Union

import numpy as np
import torch
from torch.utils.data import Subset

from base import dump_yaml, write_text_atomic
from monorec.data import (
    MVOBJ_IGNORE,
    MVOBJ_MASK,
    ShardDataset,
    check_shard_sizes,
    default_loader_workers,
    load_manifest,
)
from monorec.mask_counts import MASK_METRICS
from monorec.metrics import DEPTH_METRICS
from monorec.model import Mode, MonoRecModel
from monorec.training import checkpointing, distributed
from monorec.training.checkpointing import CheckpointError
from monorec.training.config import TrainConfig
from monorec.training.distributed import RankInfo
from monorec.training.logs import RunLogs
from monorec.training.loop import Trainer, TrainResult, TrainState
from monorec.training.pretrained import encoder_weights
from monorec.training.schedule import build_optimizer, build_scheduler
from monorec.training.stages import STAGES, TrainingStage

PathLike = Union[str, Path]
CONFIG_NAME = "config.yaml"


class TrainError(ValueError):
    """The run cannot start (bad shards, checkpoint or combination of options)."""


def resolve_device(requested: str) -> torch.device:
    """``auto`` -> CUDA when available, else the CPU; ``cuda`` without a GPU is an error."""
    if requested == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if requested == "cuda" and not torch.cuda.is_available():
        raise TrainError("runtime.device is cuda but torch sees no GPU")
    return torch.device(requested)


def rank_device(device: torch.device, ranks: RankInfo) -> torch.device:
    """This rank's device: GPU ``LOCAL_RANK`` (made current) in a CUDA run of several ranks, else ``device``."""
    if device.type != "cuda" or not ranks.distributed:
        return device
    gpus = torch.cuda.device_count()
    if ranks.local_rank >= gpus:
        raise TrainError(
            f"rank {ranks.rank} is process {ranks.local_rank} of its node, which has {gpus} GPU(s): "
            f"start at most one process per GPU (--nproc {gpus})"
        )
    device = torch.device("cuda", ranks.local_rank)
    torch.cuda.set_device(device)
    return device


def check_global_batch(batch_size: int, world_size: int) -> None:
    """Refuse a global batch (``data.batch_size``) that the ranks cannot share equally."""
    if batch_size % world_size:
        below, above = batch_size // world_size * world_size, (batch_size // world_size + 1) * world_size
        raise TrainError(
            f"data.batch_size is {batch_size}, the global batch of all {world_size} ranks: it must be a multiple "
            f"of {world_size} (each rank reads batch_size / {world_size} samples per step), "
            f"e.g. {' or '.join(str(b) for b in (below, above) if b)}"
        )


def loader_workers(cfg: TrainConfig, ranks: RankInfo) -> int:
    """``data.num_workers``, else the CPUs (at most 4) shared by this node's ranks, at least 1 each."""
    if cfg.data.num_workers is not None:
        return cfg.data.num_workers
    return max(1, min(default_loader_workers(), default_loader_workers(limit=1 << 20) // ranks.local_world_size))


def seed_everything(seed: int) -> None:
    """Seed torch, NumPy and Python's ``random`` with ``seed``."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


def build_model(cfg: TrainConfig, log: Optional[Callable[[str], None]] = None) -> MonoRecModel:
    """The stage's MonoRecModel with its modules frozen, its encoder from ``model.pretrained_resnet``.

    Args:
        cfg: the run's configuration.
        log: where the random-encoder warning (``none``) goes; None = nowhere.

    Raises:
        WeightsError: the ImageNet ResNet-18 is missing offline or cannot be fetched (:mod:`monorec.weights`).
    """
    spec = STAGES[cfg.stage]
    m = cfg.model
    args = checkpointing.arch_args(cfg)
    # Freezing a module the mode does not build (the MaskModule in Mode.DEPTH) means nothing.
    present = {"depth": spec.mode != Mode.MASK, "mask": spec.mode in (Mode.FULL, Mode.MASK)}
    args["freeze_module"] = [checkpointing.OFFICIAL_MODULE[n] for n in m.freeze if present[n]]
    return MonoRecModel(**args, pretrained_resnet=encoder_weights(cfg, log))


def _has_masks(path: PathLike) -> bool:
    return MVOBJ_MASK in load_manifest(path)["layout"]["datasets"]


def check_targets(cfg: TrainConfig, spec: TrainingStage, train_set: ShardDataset, shards: PathLike) -> None:
    """Refuse a stage whose loss uses the sparse target on shards without any DVSO depth (all-zero targets)."""
    if spec.predicts_depth and cfg.data.target == "sparse" and train_set.sparse_depth_samples == 0:
        raise TrainError(
            f"{shards}: the shards hold no DVSO sparse depth, so every data.target=sparse target is all zeros "
            "(the sparse target is DVSO only: the paper trains without LiDAR). Build the shards from a dataset "
            "with image_depth_sparse/, or train on LiDAR / GT on purpose with --set data.target=gt"
        )


def _ignore_option(cfg: TrainConfig, spec: TrainingStage, shards: PathLike) -> bool:
    """Whether the training set returns ``mvobj_ignore`` (``loss.ignore_undecided`` in a mask stage)."""
    if not (cfg.loss.ignore_undecided and spec.uses_mask_loss):
        return False
    if MVOBJ_IGNORE not in load_manifest(shards)["layout"]["datasets"]:
        raise TrainError(
            f"{shards}: loss.ignore_undecided needs shards with mvobj_ignore: build the masks with "
            "--set export.ignore_mask=true, then the shards"
        )
    return True


def open_datasets(cfg: TrainConfig, spec: TrainingStage, shards: PathLike, val_shards: Optional[PathLike]):
    """Training and validation :class:`ShardDataset` of a stage (uint8 images: :func:`monorec.data.to_network`).

    Returns:
        ``(train_set, val_set or None, masks)``: ``masks`` is True when the set
        the monitored values come from (validation, else training) carries
        auxiliary masks and the stage predicts a mask, i.e. mask metrics exist.
    """
    d = cfg.data
    stereo = spec.uses_stereo(cfg.loss)
    train_set = ShardDataset(
        shards,
        frame_count=d.frame_count,
        return_stereo=stereo,
        return_mvobj_mask=spec.needs_masks,
        only_moving=d.only_moving,
        target=d.target,
        color_augmentation=d.color_augmentation,
        images="uint8",
        return_mvobj_ignore=_ignore_option(cfg, spec, shards),
    )
    if len(train_set) == 0:
        raise TrainError(
            f"{shards}: no training samples" + (" with a moving object (data.only_moving)" if d.only_moving else "")
        )
    check_targets(cfg, spec, train_set, shards)
    predicts_mask = spec.mode != Mode.DEPTH
    if val_shards is None:
        return train_set, None, predicts_mask and spec.needs_masks
    # Masks are read for validation whenever the stage predicts one and the shards have them.
    masks = spec.needs_masks or (predicts_mask and _has_masks(val_shards))
    val_set = ShardDataset(
        val_shards,
        frame_count=d.frame_count,
        return_stereo=stereo,
        return_mvobj_mask=masks,
        target=d.val_target,
        images="uint8",
        return_mvobj_ignore=_ignore_option(cfg, spec, val_shards) if masks else False,
    )
    if d.max_val_samples is not None and len(val_set) > d.max_val_samples:
        val_set = Subset(val_set, range(d.max_val_samples))
    return train_set, val_set, predicts_mask and masks


def moving_pixel_ratio(cfg: TrainConfig, spec: TrainingStage, train_set: ShardDataset) -> Optional[float]:
    """The mask loss's moving-pixel ratio: the config's, else the training shards' (manifest)."""
    if not spec.uses_mask_loss:
        return None
    ratio = cfg.loss.moving_pixel_ratio if cfg.loss.moving_pixel_ratio is not None else train_set.moving_pixel_ratio
    if not 0 < ratio < 1:
        raise TrainError(
            f"the training shards' moving-pixel ratio is {ratio}: the mask loss needs masks with moving "
            "pixels (shards built with `--masks` from `datagen build-masks`), or set loss.moving_pixel_ratio"
        )
    return ratio


def check_monitor(cfg: TrainConfig, spec: TrainingStage, mask_metrics: bool) -> None:
    """Refuse a monitored value the stage never produces."""
    name = cfg.trainer.monitor
    depth, mask = name in DEPTH_METRICS, name in MASK_METRICS
    if (depth and not spec.predicts_depth) or (mask and not mask_metrics):
        raise TrainError(
            f"trainer.monitor is {name!r} but stage {cfg.stage} does not produce it "
            "(mask stages monitor 'loss'; mask values need shards with masks)"
        )


@dataclass(frozen=True)
class RunInputs:
    """What a run reads besides its config: shards, the checkpoint it starts from, the shard check."""

    shards: PathLike
    val_shards: Optional[PathLike]
    init: Optional[PathLike]
    resume: Optional[PathLike]
    verify: bool


def train(
    cfg: TrainConfig,
    out: PathLike,
    *,
    shards: Optional[PathLike] = None,
    val_shards: Optional[PathLike] = None,
    init: Optional[PathLike] = None,
    resume: Optional[PathLike] = None,
    verify: bool = True,
    log: Callable[[str], None] = lambda text: print(text, file=sys.stderr),
) -> TrainResult:
    """Train one stage (in this process, or as one rank of a torchrun launch).

    Args:
        cfg: the stage's configuration (``configs/train/<stage>.yaml``).
        out: the run folder (created).
        shards: training shards (default ``cfg.data.shards``).
        val_shards: validation shards (default ``cfg.data.val_shards``; none = no validation).
        init: the previous stage's checkpoint (default ``cfg.init_from``).
        resume: a checkpoint of this run to continue from (model, optimizer,
            schedule, epoch, step, generator states); ``init`` is then ignored.
        verify: check before starting that every shard has the size its
            manifest records (``--no-verify`` skips it); reads are checked
            anyway (per-chunk checksums).
        log: where one-line messages go (rank 0's only, in a distributed run).

    Raises:
        TrainError, CheckpointError, monorec.data.ShardError: the run cannot start.
        OSError: writing into ``out`` failed (e.g. disk full), naming the file.
    """
    shards = shards if shards is not None else cfg.data.shards
    if shards is None:
        raise TrainError("no training shards: pass --shards or set data.shards")
    val_shards = val_shards if val_shards is not None else cfg.data.val_shards
    start = init if init is not None else cfg.init_from
    inputs = RunInputs(shards, val_shards, start if resume is None else None, resume, verify)  # resume loads it all
    distributed.follow_the_launcher()  # a rank of torchrun ends with it, even when it is SIGKILLed
    ranks = distributed.from_environment()
    check_global_batch(cfg.data.batch_size, ranks.world_size)
    device = rank_device(resolve_device(cfg.runtime.device), ranks)
    with distributed.process_group(ranks, device, cfg.trainer.collective_timeout_s):
        return _run(cfg, Path(out), inputs, ranks, device, log if ranks.main else lambda text: None)


def _run(
    cfg: TrainConfig, out: Path, inputs: RunInputs, ranks: RankInfo, device: torch.device, log: Callable[[str], None]
) -> TrainResult:
    """Set up the stage's run on this rank (see :func:`train`) and train it."""
    spec = STAGES[cfg.stage]
    seed_everything(cfg.runtime.seed)
    if inputs.verify:
        for folder in (inputs.shards, inputs.val_shards):
            if folder is not None:
                check_shard_sizes(folder)
    train_set, val_set, mask_metrics = open_datasets(cfg, spec, inputs.shards, inputs.val_shards)
    ratio = moving_pixel_ratio(cfg, spec, train_set)
    check_monitor(cfg, spec, mask_metrics)
    model = _initial_model(cfg, spec, inputs.init, device, log)
    optimizer, scheduler, scaler = _optimization(model, cfg, device, log)
    state = TrainState(monitor_best=math.inf if cfg.trainer.monitor_mode == "min" else -math.inf)
    if inputs.resume is not None:
        state = _resume(Path(inputs.resume), cfg, model, optimizer, scheduler, scaler, ranks.world_size, log)
    out.mkdir(parents=True, exist_ok=True)  # only now: a run that cannot start (a bad checkpoint) creates no folder
    logs = RunLogs(out, cfg.trainer.tensorboard, enabled=ranks.main)
    if inputs.resume is not None:
        logs.resume_at(state.epoch, state.step)
        log(f"resumed from {inputs.resume}: epoch {state.epoch} done, step {state.step}")
    if ranks.main:
        write_text_atomic(out / CONFIG_NAME, dump_yaml(cfg))
    if ranks.distributed:
        log(
            f"{ranks.world_size} ranks ({distributed.backend(device)}, {ranks.local_world_size} on this node): "
            f"global batch {cfg.data.batch_size} (data.batch_size) = {ranks.world_size} x "
            f"{cfg.data.batch_size // ranks.world_size} per rank; rank 0 writes {out}"
        )
    trainer = Trainer(
        model=model,
        spec=spec,
        weights=cfg.loss,
        moving_pixel_ratio=ratio,
        optimizer=optimizer,
        scheduler=scheduler,
        scaler=scaler,
        train_set=train_set,
        val_set=val_set,
        data=dataclasses.replace(cfg.data, num_workers=loader_workers(cfg, ranks)),
        trainer=cfg.trainer,
        seed=cfg.runtime.seed,
        device=device,
        out=out,
        config=checkpointing.official_config(cfg),
        frozen=cfg.model.freeze,
        logs=logs,
        state=state,
        log=log,
        ranks=ranks,
        network=distributed.wrap(model, spec.predict, device) if ranks.distributed else None,
    )
    return trainer.run()


def _initial_model(
    cfg: TrainConfig, spec: TrainingStage, init: Optional[PathLike], device: torch.device, log: Callable[[str], None]
) -> MonoRecModel:
    """The stage's model on ``device``, started from the checkpoint ``init`` when one is given.

    Args:
        cfg: the run's configuration.
        spec: the stage (which modules ``init`` must provide).
        init: the previous stage's checkpoint; None starts from ``build_model``'s weights.
        device: where the model goes.
        log: where the one-line message goes.
    """
    model = build_model(cfg, log)
    if init is not None:
        loaded = checkpointing.load_init(model, Path(init), spec.requires_init)
        log(f"started from {init} ({', '.join(loaded) or 'nothing'} loaded)")
    return model.to(device)


def _optimization(model: MonoRecModel, cfg: TrainConfig, device: torch.device, log: Callable[[str], None]):
    """``(optimizer, scheduler, grad scaler)`` of the run; mixed precision only on CUDA."""
    optimizer = build_optimizer(model, cfg.optimizer)
    scheduler = build_scheduler(optimizer, cfg.optimizer)
    amp = cfg.trainer.amp and device.type == "cuda"
    if cfg.trainer.amp and not amp:
        log("note: trainer.amp needs CUDA; training in float32")
    return optimizer, scheduler, torch.amp.GradScaler(device.type, enabled=amp)


def _resume(path: Path, cfg: TrainConfig, model, optimizer, scheduler, scaler, world_size: int, log) -> TrainState:
    ckpt = checkpointing.load_resume(path)
    stage = checkpointing.stored_stage(ckpt)
    if stage != cfg.stage:
        raise CheckpointError(f"{path}: written by stage {stage}, this run is {cfg.stage}")
    try:
        model.load_state_dict(ckpt["state_dict"])
        optimizer.load_state_dict(ckpt["optimizer"])
    except (RuntimeError, ValueError) as exc:
        raise CheckpointError(f"{path}: does not fit this stage's model or optimizer: {exc}") from None
    scheduler.load_state_dict(ckpt["scheduler"])
    if scaler.is_enabled() and ckpt["grad_scaler"]:
        scaler.load_state_dict(ckpt["grad_scaler"])
    checkpointing.restore_rng(ckpt["rng"])
    written_by = int(ckpt.get("world_size", 1))
    if written_by != world_size:
        log(
            f"note: {path} was written by a run of {written_by} rank(s), this one has {world_size}: "
            "the global batches are the same, the random flips and dropout are not"
        )
    return TrainState(
        epoch=int(ckpt["epoch"]),
        step=int(ckpt["step"]),
        batch_in_epoch=int(ckpt["batch_in_epoch"]),
        monitor_best=float(ckpt["monitor_best"]),
        epoch_totals=ckpt.get("epoch_totals"),
    )
