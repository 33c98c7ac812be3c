"""Synthetic shards and small configs for the training tests (importable: tests/ is on the path).

Shards come from the real commands: ``datagen synth`` renders a tiny street
scene, its ground-truth moving masks stand in for auxiliary masks, and
``datagen build-shards`` packs them.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Sequence

import numpy as np

from helpers.shard_fakes import record_masks
from monorec.training.config import TrainConfig, load_train_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SIZE = (64, 128)
# Settings that make a stage config a few-second smoke run on the CPU.
SMOKE = (
    "data.num_workers=0",
    "data.batch_size=2",
    "data.val_batch_size=2",
    "trainer.tensorboard=false",
    "trainer.progress=false",
    "runtime.device=cpu",
)


def _datagen(argv: Sequence[str]) -> None:
    from datagen.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = main(list(argv))
    assert code == 0, f"datagen {' '.join(argv)} exited {code}"


def synth(root: Path, frames: int = 8, seed: int = 0, size=SIZE) -> Path:
    _datagen(
        ["synth", "--out", str(root), "--frames", str(frames), "--seed", str(seed), "--size", f"{size[0]}x{size[1]}"]
    )
    return root


def gt_masks(dataset: Path, out: Path, sequence: str = "00") -> Path:
    """The synthetic scene's ground-truth moving masks in the official auxiliary-mask layout.

    They are recorded in ``out/record.json`` as a build-masks run's, so build-shards packs them.
    """
    from datagen.out import mask_files

    flags, written = {}, {}
    for path in sorted((dataset / "gt" / sequence / "moving").glob("*.npy")):
        mask = np.load(path)
        written[("export", sequence, int(path.stem))] = mask_files.write_mask(out, sequence, int(path.stem), mask)
        flags[int(path.stem)] = bool(mask.any())
    written[("index", sequence, None)] = mask_files.write_index_mask(out, sequence, flags)
    record_masks(out, written)
    return out


def build_shards(dataset: Path, out: Path, masks: Path | None = None, size=SIZE) -> Path:
    mask_args = ["--masks", str(masks)] if masks is not None else ["--no-masks"]
    _datagen(
        [
            "build-shards",
            "--config",
            str(CONFIGS / "demo.yaml"),
            "--set",
            f"data.target_size=[{size[0]},{size[1]}]",
            "--dataset",
            str(dataset),
            "--sequences",
            "00",
            "--out",
            str(out),
            *mask_args,
            "--workers",
            "0",
        ]
    )
    return out


def stage_config(stage: str, *overrides: str) -> TrainConfig:
    """``configs/train/<stage>.yaml`` with the smoke settings and ``overrides``."""
    return load_train_config(CONFIGS / "train" / f"{stage}.yaml", [*SMOKE, "init_from=null", *overrides])
