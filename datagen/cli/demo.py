"""``datagen demo``: the main job on the embedded default, a fresh synthetic scene.

It renders a synthetic sequence (the ``demo`` config section), checks that it
loads, makes its auxiliary masks (build-masks), evaluates them against the
ground truth, and packs training shards, printing where each output is and
the figures; it ends with the ``monorec train`` command that trains on those
shards (:func:`train_command`).
"""

from __future__ import annotations

import argparse
import os
import shlex
import time
from pathlib import Path

from base import CommandError
from datagen.cli import check, demo_masks, demo_shards, synth
from datagen.cli.common import config_from_args
from datagen.masks.checks import check_models
from datagen.readers import open_sequences

REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand to ``sub``."""
    p = sub.add_parser(
        "demo",
        help="run the whole pipeline on a fresh synthetic scene",
        description="Render a synthetic stereo sequence, check it, and run the pipeline on it.",
    )
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    p.add_argument("--config", type=Path, default=REPO_CONFIGS / "demo.yaml", help="config (default configs/demo.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.add_argument(
        "--offline",
        action="store_true",
        help="never download pretrained weights (runtime.offline; configs/demo.yaml needs none, "
        "configs/paper.yaml does); also added to the printed monorec train command",
    )
    p.set_defaults(func=run)


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it (shorter to read and copy), else as is."""
    relative = os.path.relpath(path.absolute())
    return relative if not relative.startswith("..") else str(path)


def train_command(shards: Path, out: Path, offline: bool = False) -> str:
    """The ``monorec train`` command of the first stage (depth bootstrap) on the demo's shards: two steps.

    It reads ``configs/train/depth_bootstrap.yaml``: ImageNet encoder weights
    (fetched into torch's hub cache on first use unless ``offline``).
    """
    argv = ["monorec", "train", "--config", _shown(REPO_CONFIGS / "train" / "depth_bootstrap.yaml")]
    argv += ["--shards", _shown(shards), "--out", _shown(out / "train"), "--set", "trainer.max_steps=2"]
    return shlex.join(argv + (["--offline"] if offline else []))


def run(args: argparse.Namespace) -> int:
    """Run ``datagen demo``: render a synthetic sequence, check it, build its masks and shards.

    Returns:
        0 when every step succeeded.

    Raises:
        CommandError: the ``--config`` file does not exist.
    """
    if not args.config.is_file():
        raise CommandError(f"config not found: {args.config} (pass --config configs/demo.yaml from the repository)")
    overrides = [*args.overrides, *(["runtime.offline=true"] if args.offline else [])]
    cfg = config_from_args(argparse.Namespace(config=args.config, overrides=overrides))
    check_models(cfg)  # weights (fetched now, or exit 2 offline) and checkpoints before anything is rendered
    start = time.monotonic()
    dataset = args.out / "dataset"
    demo = cfg.demo
    print(f"[1] synth: {demo.frames} frames of {demo.size[1]}x{demo.size[0]}, seed {demo.seed}")
    result = synth.render(dataset, demo.frames, demo.seed, demo.size, demo.sequence)
    print(f"    {result.moving_instances} moving, {result.parked_instances} parked objects, {result.seconds:.1f} s")
    print(f"    dataset: {dataset}")
    print("[2] check")
    (reader,) = open_sequences(dataset, [demo.sequence], cfg.data)
    print(
        "    "
        + check.format_info(reader.info, cfg.data.sparse_depth_dir, cfg.data.gt_depth_dir).replace("\n", "\n    ")
    )
    masks = demo_masks.run_step(3, dataset, args.out, args.config, overrides, demo.sequence)
    shards = demo_shards.run_step(5, dataset, args.out, cfg, demo.sequence, masks=masks)
    print(f"done in {time.monotonic() - start:.1f} s; outputs under {args.out}")
    command = train_command(shards, args.out, args.offline)
    print(f"next: train on the shards (two steps of the depth bootstrap, docs/training.md):\n    {command}")
    return 0
