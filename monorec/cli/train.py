"""``monorec train``: one training stage on shards (docs/training.md)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand to ``sub``."""
    p = sub.add_parser(
        "train",
        help="train one stage (depth_bootstrap, mask_bootstrap, mask_refinement, depth_refinement)",
        description="Train the stage named in --config on HDF5 shards; writes checkpoint-epoch<N>.pth, "
        "model_best.pth, metrics.csv, steps.csv and config.yaml to --out.",
    )
    p.add_argument("--config", type=Path, required=True, help="stage config, e.g. configs/train/depth_bootstrap.yaml")
    p.add_argument("--shards", type=Path, default=None, help="training shards (default: the config's data.shards)")
    p.add_argument("--val-shards", type=Path, default=None, help="validation shards (default: data.val_shards)")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--init", type=Path, default=None, help="previous stage's checkpoint (overrides init_from)")
    start.add_argument("--resume", type=Path, default=None, help="continue this run from one of its checkpoints")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set trainer.max_steps=10",
    )
    p.add_argument(
        "--offline",
        action="store_true",
        help="never download the ImageNet ResNet-18 (runtime.offline): missing from torch's hub cache, exit 2",
    )
    p.add_argument(
        "--no-verify",
        action="store_true",
        help="skip the start-up check that every shard has the size its manifest records",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``monorec train``: train the configured stage and print where its checkpoints and logs are; returns 0."""
    from monorec.training.config import load_train_config
    from monorec.training.pretrained import encoder_weights
    from monorec.training.run import train

    cfg = load_train_config(args.config, [*args.overrides, *(["runtime.offline=true"] if args.offline else [])])
    encoder = encoder_weights(cfg)  # before anything is written: missing offline = exit 2; a download happens now
    result = train(
        cfg,
        args.out,
        shards=args.shards,
        val_shards=args.val_shards,
        init=args.init,
        resume=args.resume,
        verify=not args.no_verify,
    )
    print(f"stage         {cfg.stage}: {result.state.epoch} epochs, {result.state.step} steps")
    print(f"best          {result.best if result.best else 'none (no monitored value yet)'}")
    print(f"last          {result.last if result.last else 'none written'}")
    print(f"logs          {Path(args.out) / 'metrics.csv'}, {Path(args.out) / 'steps.csv'}")
    if encoder is False:  # repeated after the run: the start-up warning may have scrolled away
        print("WARNING       random encoder (model.pretrained_resnet: none): the paper used ImageNet weights")
    return 0
