"""Shared fixtures: the real KITTI example (skipped when absent), tiny fake datasets, a fake clock."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.fakes import write_kitti
from helpers.shared_data import KITTI_EXAMPLE, REFERENCE

import base.progress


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
