"""Shared fixtures: an offline torch cache, the real KITTI example (skipped when absent), tiny fake datasets, a clock.

The suite runs without a network: for the whole session ``TORCH_HOME`` is a
test-made hub cache and ``MONOREC_OFFLINE=1`` (child processes inherit both),
so nothing is ever downloaded; a test of the download itself unsets it and
serves a file on 127.0.0.1 (tests/monorec/test_weights.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.fakes import write_kitti
from helpers.shared_data import KITTI_EXAMPLE, REFERENCE

import base.progress

# The seed of the stand-in "ImageNet" ResNet-18 in the test cache (random weights of the right shapes).
FAKE_IMAGENET_SEED = 21


@pytest.fixture(scope="session", autouse=True)
def torch_cache(tmp_path_factory) -> Path:
    """``TORCH_HOME`` for the session: a hub cache holding torchvision's ResNet-18 file, downloads off.

    The file (``resnet18-f37072fd.pth``, torchvision's name) holds seeded random
    weights of ResNet-18's shapes, so every training config (``model.pretrained_resnet:
    imagenet``) finds its encoder offline. Returns the cache folder
    (``TORCH_HOME/hub/checkpoints``).
    """
    import torch
    from torchvision.models import resnet18

    from monorec.weights import OFFLINE_ENV, RESNET18_IMAGENET

    home = tmp_path_factory.mktemp("torch_home")
    cache = home / "hub" / "checkpoints"
    cache.mkdir(parents=True)
    with torch.random.fork_rng(devices=[]):  # the tests' own random streams stay as they were
        torch.manual_seed(FAKE_IMAGENET_SEED)
        torch.save(resnet18(weights=None).state_dict(), cache / RESNET18_IMAGENET.file_name)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("TORCH_HOME", str(home))
        patch.setenv(OFFLINE_ENV, "1")
        yield cache


@pytest.fixture
def kitti_example() -> Path:
    if not (KITTI_EXAMPLE / "sequences" / "07").is_dir():
        pytest.skip("../shared/data/kitti_example is absent")
    return KITTI_EXAMPLE


@pytest.fixture
def reference_dir() -> Path:
    if not (REFERENCE / "official_small.npz").is_file():
        pytest.skip("../shared/reference is absent")
    return REFERENCE


@pytest.fixture
def tiny_kitti(tmp_path) -> Path:
    return write_kitti(tmp_path / "ds")


class FakeClock:
    """Stands in for the ``time`` module of :mod:`base.progress`: ``monotonic`` is what a test sets."""

    def __init__(self, now: float = 100.0):
        self.now = now

    def monotonic(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch) -> FakeClock:
    """The progress displays' clock, moved by hand (``clock.now += 2``): exact rates and ETAs."""
    fake = FakeClock()
    monkeypatch.setattr(base.progress, "time", fake)
    return fake
