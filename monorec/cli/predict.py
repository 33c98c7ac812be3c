"""``monorec predict``: depth (and mask) of every shard sample as .npy and PNG."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from base import CommandError
from monorec.cli.common import add_checkpoint_options, load_model, loader_workers

DEPTH_NPY, DEPTH_PNG = "{frame:06d}_depth.npy", "{frame:06d}_depth.png"
MASK_NPY, MASK_PNG = "{frame:06d}_mask.npy", "{frame:06d}_mask.png"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``predict`` subcommand to ``sub``."""
    p = sub.add_parser(
        "predict",
        help="write each sample's predicted depth (and mask) as .npy and PNG",
        description="Runs the checkpoint's model on every shard sample and writes OUT/<seq>/<frame>_depth.npy "
        "(H x W float32, metres), <frame>_depth.png (colour-mapped inverse depth) and, for full models, "
        "<frame>_mask.npy (moving-object probability) and <frame>_mask.png. Monocular shards (no stereo frame) "
        "and shards without depth targets work: predictions need neither.",
    )
    add_checkpoint_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``monorec predict``: write each sample's depth (metres) and mask as .npy and PNG; returns 0.

    Raises:
        CommandError: the checkpoint's model cannot run on the shards.
    """
    import numpy as np

    from monorec.cli.images import colorize_depth, mask_image, write_png
    from monorec.data import ShardDataset
    from monorec.evaluation import predict

    model = load_model(args)
    with warnings.catch_warnings():  # predictions read no target: shards without depth (TUM-Mono) are fine here
        warnings.filterwarnings("ignore", message=".*the shards hold no .*depth", category=UserWarning)
        dataset = ShardDataset(args.shards, return_stereo=False, return_mvobj_mask=False, target="gt", images="uint8")
    written = 0
    try:
        for p in predict(model, dataset, args.batch_size, loader_workers(args)):
            folder = args.out / p.sequence
            folder.mkdir(parents=True, exist_ok=True)
            np.save(folder / DEPTH_NPY.format(frame=p.frame_id), p.depth)
            write_png(folder / DEPTH_PNG.format(frame=p.frame_id), colorize_depth(p.depth))
            if p.mask is not None:
                np.save(folder / MASK_NPY.format(frame=p.frame_id), p.mask)
                write_png(folder / MASK_PNG.format(frame=p.frame_id), mask_image(p.mask))
            written += 1
    except ValueError as exc:
        raise CommandError(f"{args.checkpoint}: {exc}") from None
    masks = "depth and mask" if written and p.mask is not None else "depth"
    print(f"predictions   {written} samples ({masks}) in {args.out}", file=sys.stdout)
    return 0
