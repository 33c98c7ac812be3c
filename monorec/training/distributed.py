"""One training run on several processes: torch.distributed, one process (rank) per device.

The processes are started by torchrun (``torch.distributed.run``, directly or
through ``monorec train --nproc``: :mod:`monorec.training.launch`), which sets
``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``LOCAL_WORLD_SIZE`` and the
rendezvous address in each one's environment. This module reads them, joins
the process group (gloo on the CPU, nccl on CUDA), wraps the stage's forward
passes in ``DistributedDataParallel`` and reduces values over the ranks.

Gradients: DDP averages them over the ranks, so a step of N ranks with B/N
samples each follows the gradient of the mean of the N shares' losses. Only
parameters with ``requires_grad`` take part (frozen modules are left out by
DDP); no stage leaves a trainable parameter unused (measured for every stage
config), and ``static_graph`` also covers a config that does.

BatchNorm: the frozen ResNet's batch-norm layers run in training mode with
each rank's batch statistics; their running statistics are rank 0's
(``forward_sync_buffers``, and :func:`share_buffers` before validation), as
with the official ``DataParallel`` (device 0's).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import timedelta
from typing import Callable, Iterator, Mapping

import torch
import torch.distributed as dist
from torch import nn

from base import die_with_parent, parent_pid_from_env
from monorec.training.sampling import step_seed

LAUNCHED_BY_TORCHRUN = "LOCAL_RANK"  # set in every rank's environment by torchrun


@dataclass(frozen=True)
class RankInfo:
    """Where this process stands in a run: its rank among ``world_size``, on its node."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    local_world_size: int = 1

    @property
    def distributed(self) -> bool:
        """Whether the run has more than one process."""
        return self.world_size > 1

    @property
    def main(self) -> bool:
        """Whether this is rank 0, the one that writes checkpoints, logs and messages."""
        return self.rank == 0


def from_environment(env: Mapping[str, str] = os.environ) -> RankInfo:
    """The :class:`RankInfo` torchrun put into the environment (one process when it did not)."""
    world = int(env.get("WORLD_SIZE", 1))
    local_world = int(env.get("LOCAL_WORLD_SIZE", world))
    return RankInfo(int(env.get("RANK", 0)), world, int(env.get("LOCAL_RANK", 0)), local_world)


def follow_the_launcher(env: Mapping[str, str] = os.environ) -> bool:
    """In a rank started by torchrun: die with the launcher (its agent), even a SIGKILLed one.

    torchrun stops the ranks when it exits in an orderly way, but a SIGKILLed
    agent stops nothing. The agent starts the ranks from its main thread, so
    PDEATHSIG can follow it (:func:`base.die_with_parent`); the launcher's
    pid comes from ``PARENT_PID_ENV`` (``monorec train --nproc`` sets it),
    else this process's parent.

    Returns:
        Whether this process is such a rank.
    """
    if LAUNCHED_BY_TORCHRUN not in env:
        return False
    die_with_parent(parent_pid_from_env(env))
    return True


def backend(device: torch.device) -> str:
    """The process group's backend for ``device``: nccl on CUDA, gloo on the CPU."""
    return "nccl" if device.type == "cuda" else "gloo"


@contextmanager
def process_group(ranks: RankInfo, device: torch.device, timeout_s: float) -> Iterator[None]:
    """Join the run's process group for the duration of the block (nothing for one process).

    Every collective waits at most ``timeout_s`` for the other ranks, then
    fails (gloo raises; nccl's watchdog ends the process), so a rank that
    stops answering cannot hang the others for longer. A group a caller
    already joined is used as it is. When the block raises, the group is
    left as it is: the process ends, and torchrun stops the other ranks.
    """
    if not ranks.distributed or dist.is_initialized():
        yield
        return
    dist.init_process_group(
        backend(device),
        timeout=timedelta(seconds=timeout_s),
        device_id=device if device.type == "cuda" else None,
    )
    yield
    dist.destroy_process_group()


class StageNetwork(nn.Module):
    """A stage's forward passes as one module's ``forward``, which DDP needs to see.

    Args:
        model: the MonoRecModel (its parameters are this module's, under ``model.``).
        predict: ``(model, sample) -> outputs``, the stage's forward passes.
    """

    def __init__(self, model: nn.Module, predict: Callable[[nn.Module, dict], dict]):
        super().__init__()
        self.model = model
        self.predict = predict

    def forward(self, sample: dict) -> dict:
        """The stage's outputs for a batch ``sample`` (see :mod:`monorec.training.stages`)."""
        return self.predict(self.model, sample)


def wrap(model: nn.Module, predict: Callable[[nn.Module, dict], dict], device: torch.device) -> nn.Module:
    """``DistributedDataParallel`` around the stage's forward passes; checkpoints keep using ``model``.

    Building it broadcasts rank 0's parameters and buffers to every rank.
    """
    return nn.parallel.DistributedDataParallel(
        StageNetwork(model, predict),
        device_ids=[device.index] if device.type == "cuda" else None,
        forward_sync_buffers=True,  # rank 0's batch-norm statistics at every step (DataParallel's)
        static_graph=True,
    )


def seed_step(seed: int, epoch: int, step: int, rank: int, device: torch.device) -> None:
    """Seed this rank's torch generators (CPU, and its GPU) for one step: flips, crops, dropout.

    Derived from (seed, epoch, step, rank), so a run resumed from any
    checkpoint draws what the uninterrupted run drew, and no two ranks draw alike.
    """
    value = step_seed(seed, epoch, step, rank)
    torch.default_generator.manual_seed(value)
    if device.type == "cuda":
        torch.cuda.manual_seed(value)


def mean_over_ranks(values: dict[str, float], device: torch.device) -> dict[str, float]:
    """Each value's mean over the ranks where it is a number (NaN where it is on none).

    Every rank passes the same names in the same order (one step's loss terms and metrics).
    """
    names = list(values)
    local = torch.tensor([values[k] for k in names], dtype=torch.float64, device=device)
    known = ~torch.isnan(local)
    both = torch.stack([torch.where(known, local, torch.zeros_like(local)), known.to(torch.float64)])
    dist.all_reduce(both)  # on the device: nccl reduces no CPU tensors
    return dict(zip(names, (both[0] / both[1]).tolist()))


def sum_over_ranks(sums: dict[str, float], counts: dict[str, int], device: torch.device) -> tuple[dict, dict]:
    """``(sums, counts)`` of named values added over the ranks (ranks may lack some names)."""
    gathered: list = [None] * dist.get_world_size()
    dist.all_gather_object(gathered, sorted(sums))
    names = sorted(set().union(*gathered))
    both = torch.tensor(
        [[sums.get(k, 0.0) for k in names], [counts.get(k, 0) for k in names]], dtype=torch.float64, device=device
    )
    dist.all_reduce(both)
    total_sums, total_counts = both[0].tolist(), both[1].tolist()
    kept = [i for i, n in enumerate(total_counts) if n > 0]
    return {names[i]: total_sums[i] for i in kept}, {names[i]: int(total_counts[i]) for i in kept}


def share_buffers(model: nn.Module) -> None:
    """Give every rank rank 0's buffers (batch-norm running statistics), as the checkpoint holds them."""
    for buffer in model.buffers():
        dist.broadcast(buffer, 0)


def wait_for_all(device: torch.device) -> None:
    """Return when every rank got here (the end of a run: rank 0 has written its last checkpoint)."""
    dist.barrier(device_ids=[device.index] if device.type == "cuda" else None)
