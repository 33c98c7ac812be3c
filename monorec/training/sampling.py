"""Which samples each step of an epoch reads: a pure function of (seed, epoch).

Because the order does not depend on any generator's running state, a run
resumed in the middle of an epoch reads exactly the batches the uninterrupted
run would have read next. A distributed run (docs/training.md, several
devices) reads the same global batches whatever its number of ranks: each
rank reads its slice of every step's batch (:func:`rank_batches`).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np


def steps_in_epoch(samples: int, batch_size: int, steps_per_epoch: Optional[int]) -> int:
    """``steps_per_epoch``, or one pass over the samples (the last batch may be smaller)."""
    return steps_per_epoch if steps_per_epoch is not None else math.ceil(samples / batch_size)


LOADER_STREAM = 1  # separates the DataLoader's generator from the sample order's
STEP_STREAM = 2  # separates a distributed run's per-step seeds from the others


def loader_seed(seed: int, epoch: int) -> int:
    """Seed of an epoch's DataLoader generator (worker seeds), independent of global generators."""
    return int(np.random.SeedSequence([seed, epoch, LOADER_STREAM]).generate_state(1)[0])


def step_seed(seed: int, epoch: int, step: int, rank: int) -> int:
    """Seed of one rank's generators for one step of a distributed run (flips, crops, dropout)."""
    return int(np.random.SeedSequence([seed, epoch, step, rank, STEP_STREAM]).generate_state(1)[0])


def epoch_batches(
    samples: int, batch_size: int, steps_per_epoch: Optional[int], seed: int, epoch: int, shuffle: bool = True
) -> list[list[int]]:
    """The sample indices of every step of one epoch.

    Args:
        samples: dataset size (> 0).
        batch_size: samples per step.
        steps_per_epoch: None = one pass (the last batch holds the remainder);
            otherwise that many full batches, drawing a fresh permutation per
            pass (the official ``len_epoch`` over an endless loader).
        seed: run seed.
        epoch: 1-based epoch number.
        shuffle: False keeps the dataset order.
    """
    rng = np.random.default_rng([seed, epoch])
    draw = lambda: (rng.permutation(samples) if shuffle else np.arange(samples)).tolist()
    if steps_per_epoch is None:
        order = draw()
        return [order[i : i + batch_size] for i in range(0, samples, batch_size)]
    order: list[int] = []
    while len(order) < steps_per_epoch * batch_size:
        order.extend(draw())
    return [order[i * batch_size : (i + 1) * batch_size] for i in range(steps_per_epoch)]


def rank_batches(batches: list[list[int]], rank: int, world_size: int) -> list[list[int]]:
    """Rank ``rank``'s share of every global batch: slice ``rank`` of ``world_size`` equal slices.

    Rank r reads samples ``[r n, (r + 1) n)`` of a global batch of ``world_size n``
    samples, so the ranks' shares are disjoint and, in rank order, are the
    global batch. A batch that does not divide (only a one-pass epoch's last,
    smaller batch can: ``data.batch_size`` is a multiple of ``world_size``) is
    cut to the largest multiple of ``world_size``, at most ``world_size - 1``
    samples fewer, and dropped when that leaves nothing: every rank runs the
    same steps on shares of one size, and one rank returns its batches unchanged.

    Args:
        batches: the global batches of an epoch (:func:`epoch_batches`).
        rank: this process's rank, 0 <= rank < world_size.
        world_size: the number of ranks.
    """
    shares = []
    for batch in batches:
        share = len(batch) // world_size
        if share:
            shares.append(batch[rank * share : (rank + 1) * share])
    return shares


def validation_batches(samples: int, batch_size: int, rank: int = 0, world_size: int = 1) -> list[list[int]]:
    """Rank ``rank``'s validation batches: batches ``rank, rank + world_size, ...`` of the samples in order.

    The batches are those of one process (``batch_size`` samples in dataset
    order, the last one smaller), dealt out whole, so metrics summed over the
    ranks' batches are those of one process.
    """
    batches = [list(range(i, min(i + batch_size, samples))) for i in range(0, samples, batch_size)]
    return batches[rank::world_size]
