"""The toy pipeline's own dataset, reader and config schema: nothing of datagen.

Layout of a toy dataset::

    DS/sequences/<seq>/left/<frame:06d>.npy    (H, W, 3) uint8
    DS/sequences/<seq>/right/<frame:06d>.npy   (H, W, 3) uint8
    DS/poses/<seq>.txt                         one row-major 3 x 4 camera-to-world pose per frame

The reader is what the engine's resource hook opens once per process; its
``opened_from`` files make its fingerprint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from base.config import load_config, section, setting
from workflows.context import Resource, RunContext

TOY_SIZE = (32, 64)  # H, W of the toy images
READER = "reader"


# ------------------------------------------------------------------ config


@dataclass(frozen=True)
class ToyData:
    frame_count: int = setting(2, "temporal frames around a keyframe")
    dilation: int = setting(1, "frame-id step of temporal offsets", ge=1)


@dataclass(frozen=True)
class ToyDepth:
    smoothing: int = setting(1, "smoothing passes of the toy depth", ge=1)


@dataclass(frozen=True)
class ToyMoving:
    depth_ratio_threshold: float = setting(1.5, "toy depth ratio above which a pixel moves", gt=1)


@dataclass(frozen=True)
class ToyModel:
    score_threshold: float = setting(0.5, "a value that changes the toy model", ge=0, le=1)


@dataclass(frozen=True)
class ToyInstances:
    threshold: float = setting(0.5, "grey level above which a pixel belongs to an instance")
    model: ToyModel = section(ToyModel)


@dataclass(frozen=True)
class ToyMatch:
    moving_ratio_threshold: float = setting(0.4, "share of moving neighbours that accepts a pixel", ge=0, le=1)


@dataclass(frozen=True)
class ToyExport:
    pretty: bool = setting(False, "indent index_mask.json")


@dataclass(frozen=True)
class ToyWorkflow:
    retries: int = setting(2, "per-task retries", ge=0)
    work_dir: Optional[str] = setting(None, "stage cache; null = <out>/.work")


@dataclass(frozen=True)
class ToyUnused:
    samples_per_shard: int = setting(256, "a section no toy stage reads", ge=1)


@dataclass(frozen=True)
class ToyConfig:
    data: ToyData = section(ToyData)
    instances: ToyInstances = section(ToyInstances)
    depth: ToyDepth = section(ToyDepth)
    moving: ToyMoving = section(ToyMoving)
    match: ToyMatch = section(ToyMatch)
    export: ToyExport = section(ToyExport)
    workflow: ToyWorkflow = section(ToyWorkflow)
    unused: ToyUnused = section(ToyUnused)


def toy_config(overrides: Sequence[str] = ()) -> ToyConfig:
    return load_config(ToyConfig, None, overrides)


# ----------------------------------------------------------------- dataset


def write_toy_dataset(
    root: Path, seq: str = "00", frames: Sequence[int] = tuple(range(8)), size=TOY_SIZE, seed: int = 0
) -> Path:
    """Random stereo images and straight-line poses."""
    rng = np.random.default_rng(seed)
    for side in ("left", "right"):
        folder = root / "sequences" / seq / side
        folder.mkdir(parents=True, exist_ok=True)
        for f in frames:
            np.save(folder / f"{f:06d}.npy", rng.integers(0, 255, size=(*size, 3), dtype=np.uint8))
    (root / "poses").mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(max(frames) + 1):
        pose = np.eye(4)[:3]
        pose[2, 3] = float(i)
        rows.append(" ".join(f"{v:e}" for v in pose.ravel()))
    (root / "poses" / f"{seq}.txt").write_text("\n".join(rows) + "\n")
    return root


class ToyReader:
    """Reads one sequence of a toy dataset."""

    def __init__(self, root: Path, name: str):
        self.name = name
        self.folder = Path(root) / "sequences" / name
        self.poses_file = Path(root) / "poses" / f"{name}.txt"
        self.frame_ids = tuple(sorted(int(p.stem) for p in (self.folder / "left").glob("*.npy")))
        rows = [np.array([float(v) for v in line.split()]) for line in self.poses_file.read_text().splitlines() if line]
        self._poses = [np.vstack([r.reshape(3, 4), [0.0, 0.0, 0.0, 1.0]]) for r in rows]
        self.opened_from = (self.poses_file, self.folder / "left", self.folder / "right")

    def image_path(self, frame: int, right: bool = False) -> Path:
        return self.folder / ("right" if right else "left") / f"{frame:06d}.npy"

    def read_image(self, frame: int, right: bool = False) -> np.ndarray:
        return np.load(self.image_path(frame, right))

    def pose(self, frame: int) -> np.ndarray:
        return self._poses[frame]

    def temporal_ids(self, frame: int, count: int, dilation: int) -> list[int]:
        half = count // 2
        wanted = [frame + k * dilation for k in range(-half, half + 1) if k]
        return [f for f in wanted if f in self.frame_ids]


def open_toy_reader(context: RunContext, sequence: str) -> ToyReader:
    return ToyReader(Path(context.dataset), sequence)


def toy_reader_files(reader: ToyReader) -> tuple[Path, ...]:
    return reader.opened_from


TOY_RESOURCES = {READER: Resource(open_toy_reader, toy_reader_files, ("data",))}


def toy_context(dataset: Path, sequences: Sequence[str], config, out: Path, device: str = "cpu") -> RunContext:
    return RunContext(Path(dataset), tuple(sequences), config, Path(out), device, TOY_RESOURCES)
