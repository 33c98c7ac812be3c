"""Training checkpoints in the official MonoRec format, written atomically, and resume state.

A checkpoint is the official dict ``{"arch", "epoch", "state_dict",
"optimizer", "monitor_best", "config"}`` (so the official trainer can load
and resume it: ``config["arch"]`` rebuilds the model, ``config["optimizer"]
["type"]`` gates the optimizer state) plus the keys this trainer needs to
resume exactly: ``scheduler``, ``step``, ``batch_in_epoch``, ``rng`` and
``grad_scaler``. Everything is tensors or plain data, so
:func:`monorec.checkpoints.load_checkpoint` reads it with ``weights_only``.

``epoch`` counts completed epochs (official: the next run starts at epoch + 1);
a checkpoint written in the middle of an epoch has ``batch_in_epoch`` > 0.
"""

from __future__ import annotations

import random
import shutil
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
from torch import nn

from base import atomic_path, to_plain
from monorec import checkpoints
from monorec.checkpoints import PART_PREFIX
from monorec.metrics import MAX_DEPTH
from monorec.training.config import TrainConfig
from monorec.training.stages import STAGES

RESUME_KEYS = ("scheduler", "step", "batch_in_epoch", "rng", "grad_scaler")
OFFICIAL_MODULE = {"depth": "depth", "mask": "att"}  # freeze_module names of the official model


class CheckpointError(ValueError):
    """A checkpoint cannot start or resume this stage; the message names the file."""


def arch_args(cfg: TrainConfig) -> dict:
    """The official ``MonoRecModel`` constructor arguments of this stage's model."""
    spec = STAGES[cfg.stage]
    m = cfg.model
    return {
        "pretrain_mode": int(spec.mode),
        "inv_depth_min_max": list(m.inv_depth_min_max),
        "cv_depth_steps": m.cv_depth_steps,
        "augmentation": None if m.augmentation == "none" else m.augmentation,
        "use_mono": True,
        "use_stereo": False,
        "depth_large_model": m.depth_large_model,
        "freeze_resnet": m.freeze_resnet,
        "freeze_module": [OFFICIAL_MODULE[name] for name in m.freeze],
    }


def official_config(cfg: TrainConfig) -> dict:
    """The checkpoint's ``config``: the official JSON config layout, plus this project's config."""
    spec, t, o = STAGES[cfg.stage], cfg.trainer, cfg.optimizer
    return {
        "name": f"monorec_{cfg.stage}",
        "arch": {"type": "MonoRecModel", "args": arch_args(cfg)},
        "loss": spec.official_loss,
        "optimizer": {"type": o.type, "args": {"lr": o.lr, "weight_decay": o.weight_decay, "amsgrad": o.amsgrad}},
        "lr_scheduler": {"type": "StepLR", "args": {"step_size": o.lr_step_epochs, "gamma": o.lr_decay}},
        "trainer": {
            "epochs": t.epochs,
            "len_epoch": t.steps_per_epoch,
            "save_period": t.save_period,
            "monitor": f"{t.monitor_mode} {t.monitor}",
            "max_distance": MAX_DEPTH,
        },
        "monorec_train": to_plain(cfg),
    }


def rng_state() -> dict:
    """Every random generator's state (torch, CUDA, numpy, Python) as tensors and plain data."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    state = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": _plain(random.getstate()),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict) -> None:
    """Undo :func:`rng_state`."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        (n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, (tuple, list)) else value


def save(
    path: Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    *,
    epoch: int,
    monitor_best: float,
    config: dict,
    extra: dict,
) -> Path:
    """Write one checkpoint atomically: the official layout plus the resume state ``extra``.

    Raises:
        OSError: the write failed (e.g. disk full), naming ``path``; no temporary file is left.
    """
    return checkpoints.save_checkpoint(
        path, model, epoch=epoch, optimizer=optimizer, monitor_best=monitor_best, config=config, extra=extra
    )


def copy(source: Path, target: Path) -> Path:
    """Copy a checkpoint file atomically (``model_best.pth`` from the epoch's checkpoint)."""
    with atomic_path(target) as tmp:
        shutil.copyfile(source, tmp)
    return Path(target)


def load_init(model: nn.Module, path: Path, required: tuple[str, ...], trust: bool = False) -> list[str]:
    """Load a previous stage's (or an official) checkpoint into every module it has.

    Args:
        model: the stage's model.
        path: the checkpoint.
        required: modules ("depth", "mask") the checkpoint must supply.
        trust: allow arbitrary pickled objects (official checkpoints are readable without).

    Returns:
        The modules that were loaded, e.g. ``["resnet", "depth", "mask"]``.

    Raises:
        CheckpointError: unreadable, a required module missing, or shapes that do not fit.
    """
    try:
        ckpt = checkpoints.load_checkpoint(path, allowed_globals=checkpoints.OFFICIAL_CONFIG_GLOBALS, trust=trust)
        report = checkpoints.load_into(model, ckpt, strict=False)
    except (OSError, RuntimeError, KeyError, checkpoints.UnsafeCheckpointError) as exc:
        raise CheckpointError(f"{path}: cannot start from this checkpoint: {exc}") from None
    missing = set(report.missing_keys)
    for part in required:
        prefix = PART_PREFIX[part]
        if any(k.startswith(prefix) for k in missing):
            raise CheckpointError(f"{path}: has no {part} module weights ({prefix}*), which this stage starts from")
    loaded = {"resnet": checkpoints.RESNET_PREFIX, **PART_PREFIX}
    return [
        name
        for name, prefix in loaded.items()
        if any(k.startswith(prefix) for k in model.state_dict()) and not any(k.startswith(prefix) for k in missing)
    ]


def load_resume(path: Path) -> dict:
    """Read a checkpoint written by this trainer for ``--resume``.

    Raises:
        CheckpointError: unreadable, or not written by this trainer (no resume state).
    """
    try:
        ckpt = checkpoints.load_checkpoint(path)
    except (OSError, RuntimeError, checkpoints.UnsafeCheckpointError) as exc:
        raise CheckpointError(f"{path}: cannot resume from this checkpoint: {exc}") from None
    lacking = [k for k in RESUME_KEYS if k not in ckpt]
    if lacking:
        raise CheckpointError(
            f"{path}: not a checkpoint of `monorec train` (no {', '.join(lacking)}); "
            "use --init to start a new run from it"
        )
    return ckpt


def stored_stage(ckpt: dict) -> Optional[str]:
    """The stage a checkpoint of this trainer was written by."""
    try:
        return ckpt["config"]["monorec_train"]["stage"]
    except (KeyError, TypeError):
        return None
