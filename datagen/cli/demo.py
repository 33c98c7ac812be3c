"""``datagen demo``: the main job on the embedded default, a fresh synthetic scene.

It renders a synthetic sequence (the ``demo`` config section), checks that it
loads, makes its auxiliary masks (build-masks), evaluates them against the
ground truth, and packs training shards, printing where each output is and
the figures.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from base import CommandError
from datagen.cli import check, demo_masks, demo_shards, synth
from datagen.cli.common import config_from_args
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``datagen demo``: render a synthetic sequence, check it, build its masks and shards.

    Returns:
        0 when every step succeeded.

    Raises:
        CommandError: the ``--config`` file does not exist.
    """
    if not args.config.is_file():
        raise CommandError(f"config not found: {args.config} (pass --config configs/demo.yaml from the repository)")
    cfg = config_from_args(args)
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
    masks = demo_masks.run_step(3, dataset, args.out, args.config, args.overrides, demo.sequence)
    demo_shards.run_step(5, dataset, args.out, cfg, demo.sequence, masks=masks)
    print(f"done in {time.monotonic() - start:.1f} s; outputs under {args.out}")
    return 0
