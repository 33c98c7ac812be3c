"""Fixtures of the monorec tests: synthetic shards with and without masks (64 x 128)."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import train_fakes


@pytest.fixture(scope="session")
def synth_dataset(tmp_path_factory) -> Path:
    return train_fakes.synth(tmp_path_factory.mktemp("synth") / "dataset")


@pytest.fixture(scope="session")
def mask_shards(synth_dataset, tmp_path_factory) -> Path:
    """6 samples with stereo, DVSO + GT depth and (ground-truth) auxiliary masks."""
    root = tmp_path_factory.mktemp("mask_shards")
    masks = train_fakes.gt_masks(synth_dataset, root / "masks")
    return train_fakes.build_shards(synth_dataset, root / "shards", masks)


@pytest.fixture(scope="session")
def plain_shards(synth_dataset, tmp_path_factory) -> Path:
    """The same samples without masks (``--no-masks``)."""
    return train_fakes.build_shards(synth_dataset, tmp_path_factory.mktemp("plain_shards") / "shards")


@pytest.fixture(scope="module")
def one_thread():
    """Run a training test on one CPU thread.

    The training tests are many small kernels; on a 2-core machine shared
    with other processes two OpenMP threads wait on each other and run about
    three times slower than one. Module-scoped, so module fixtures that
    train (and the tests comparing against them) use the same thread count:
    float reductions, hence losses, depend on it.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
