"""The ranks of the gradient-equivalence test (tests/monorec/training/test_distributed.py).

Each rank joins a gloo group through :mod:`monorec.training.distributed`,
takes its half of a batch of 4, runs the stage's forward passes through the
trainer's DDP wrapper and saves its parameters' gradients after ``backward``
(DDP's averages over the ranks), in the first case also the gradients of its
half alone (no DDP), and what the value reductions return.

The depth bootstrap runs in float32 (the trainer's), the mask refinement in
float64: in float32 its forward pass over 4 samples rounds differently from
two over 2 (up to 2e-5 of a gradient's norm in the first MaskModule layer;
1e-14 in float64), which is no part of what DDP does.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from helpers.train_fakes import stage_config
from monorec.network_input import to_network
from monorec.shard_loader import ShardLoader
from monorec.training import checkpointing, distributed
from monorec.training.run import build_model, moving_pixel_ratio, open_datasets, seed_everything
from monorec.training.stages import STAGES

BATCH = 4
# No randomness and no batch statistics: then a batch's outputs are its samples' outputs.
EXACT = ("model.augmentation=none", "data.color_augmentation=false")
FROZEN = {"depth_bootstrap": (), "mask_refinement": ("model.freeze=[depth]",)}
CASES = (("depth_bootstrap", torch.float32), ("mask_refinement", torch.float64))


def take(value, rows: slice):
    """The ``rows`` of every tensor in a (nested) batch or prediction."""
    return _apply(value, lambda x: x[rows])


def _apply(value, change):
    if isinstance(value, torch.Tensor):
        return change(value)
    if isinstance(value, dict):
        return {k: _apply(v, change) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_apply(v, change) for v in value]
    return value


def stage_setup(stage: str, shards: Path, dtype: torch.dtype = torch.float32):
    """``(model, spec, cfg, sample, target, ratio)``: the stage's model in training mode
    (frozen modules and the ResNet in eval mode) and the shards' first 4 samples, in ``dtype``."""
    torch.set_num_threads(1)
    cfg = stage_config(stage, *EXACT, *FROZEN[stage])
    spec = STAGES[stage]
    seed_everything(0)
    model = build_model(cfg).train()
    for name in cfg.model.freeze:
        getattr(model, f"{checkpointing.OFFICIAL_MODULE[name]}_module").eval()
    model._feature_extractor.eval()  # batch-norm with running statistics: no coupling inside a batch
    if stage == "mask_refinement":
        model.att_module.eval()  # its dropout off (eval mode changes nothing else in the MaskModule)
    train_set, _, _ = open_datasets(cfg, spec, shards, None)
    sample, target = next(iter(ShardLoader(train_set, batch_size=BATCH)))
    to_dtype = lambda x: x.to(dtype) if x.is_floating_point() else x
    sample, target = _apply(to_network(sample), to_dtype), target.to(dtype)
    return model.to(dtype), spec, cfg, sample, target, moving_pixel_ratio(cfg, spec, train_set)


def gradients(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The trainable parameters' gradients, by name."""
    return {n: p.grad.detach().clone() for n, p in model.named_parameters() if p.requires_grad}


def rank_main(rank: int, world_size: int, port: int, shards: str, out: str) -> None:
    """One rank (``torch.multiprocessing.spawn``): save its DDP and local gradients per stage to ``out``."""
    os.environ.update(
        RANK=str(rank),
        WORLD_SIZE=str(world_size),
        LOCAL_RANK=str(rank),
        LOCAL_WORLD_SIZE=str(world_size),
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
    )
    ranks, cpu = distributed.from_environment(), torch.device("cpu")
    share = slice(rank * BATCH // world_size, (rank + 1) * BATCH // world_size)
    saved = {}
    with distributed.process_group(ranks, cpu, timeout_s=120):
        for stage, dtype in CASES:
            model, spec, cfg, sample, target, ratio = stage_setup(stage, Path(shards), dtype)
            mine, my_target = take(sample, share), target[share]
            local = None
            if (stage, dtype) == CASES[0]:
                spec.loss(spec.predict(model, mine), mine, my_target, cfg.loss, ratio)["loss"].backward()
                local = gradients(model)
                model.zero_grad(set_to_none=True)
            network = distributed.wrap(model, spec.predict, cpu)
            spec.loss(network(mine), mine, my_target, cfg.loss, ratio)["loss"].backward()
            saved[f"{stage} {dtype}"] = {"ddp": gradients(model), "local": local}
        saved["mean"] = distributed.mean_over_ranks({"a": float(rank), "b": math.nan if rank else 2.0}, cpu)
        names = {"x": 1.0, f"only{rank}": 3.0}
        saved["sum"] = distributed.sum_over_ranks(names, {k: 1 for k in names}, cpu)
    torch.save(saved, Path(out) / f"rank{rank}.pt")
