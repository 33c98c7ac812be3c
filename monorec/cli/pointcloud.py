"""``monorec pointcloud``: the static point cloud of a trained model on shards (docs/pointcloud.md)."""

from __future__ import annotations

import argparse

from base import CommandError
from monorec.cli.cloud_options import add_cloud_options, cloud_options_from_args
from monorec.cli.common import add_checkpoint_options, load_model
from monorec.pointcloud import OFFICIAL_DROP, OFFICIAL_MASK_BOX, OFFICIAL_MASK_THRESHOLD, OFFICIAL_MASK_WINDOW


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``monorec pointcloud`` to the subcommands."""
    p = sub.add_parser(
        "pointcloud",
        help="fuse a trained model's depth on shards into one world-frame point cloud, moving objects removed",
        description="Runs the checkpoint's model on one sequence of the shards and writes the kept pixels as a binary "
        "PLY (x, y, z float32 metres; red, green, blue uint8), as the official create_pointcloud.py: moving pixels "
        "are the predicted mask >= 0.1 dilated by a 33x33 box, kept only when static in all 5 frames of the window.",
    )
    add_checkpoint_options(p)
    add_cloud_options(p)
    p.add_argument("--sequence", default=None, help="the sequence (default: the only one in the shards)")
    p.add_argument(
        "--mask-threshold",
        type=float,
        default=OFFICIAL_MASK_THRESHOLD,
        metavar="P",
        help=f"predicted mask probability from which a pixel is moving (default {OFFICIAL_MASK_THRESHOLD})",
    )
    p.add_argument(
        "--mask-box",
        type=int,
        default=OFFICIAL_MASK_BOX,
        metavar="PX",
        help=f"odd side of the box moving pixels are dilated by (default {OFFICIAL_MASK_BOX}; 1: none)",
    )
    p.add_argument(
        "--mask-window",
        type=int,
        default=OFFICIAL_MASK_WINDOW,
        metavar="N",
        help=f"odd number of consecutive keyframes a pixel must be static in (default {OFFICIAL_MASK_WINDOW}; "
        "1: its own only)",
    )
    p.add_argument(
        "--drop",
        type=float,
        default=0.0,
        metavar="SHARE",
        help=f"drop this share of the points at random (default 0; the official tool drops {OFFICIAL_DROP})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random drop (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Fuse the cloud; exit code 0 (bad input: CommandError, exit code 2)."""
    from base import Progress
    from monorec.cli.cloud_output import cloud_lines, write_cloud_preview
    from monorec.cloud_fusion import fuse_cloud
    from monorec.data import ShardDataset
    from monorec.model_frames import MaskRule, ModelFrames

    try:
        options = cloud_options_from_args(args, drop=args.drop, seed=args.seed)
        rule = MaskRule(args.mask_threshold, args.mask_box, args.mask_window)
        if rule.box < 1 or rule.box % 2 == 0 or rule.window < 1 or rule.window % 2 == 0:
            raise ValueError(f"--mask-box and --mask-window must be odd and >= 1, got {rule.box} and {rule.window}")
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    model = load_model(args)
    dataset = ShardDataset(args.shards, return_stereo=False, return_mvobj_mask=False, target="gt")
    try:
        with Progress("pointcloud", len(dataset)) as bar:
            source = ModelFrames(
                model,
                dataset,
                options,
                rule,
                args.sequence,
                args.frames,
                args.every,
                args.batch_size,
                lambda done, total: bar.update(done, total),
            )
            result = fuse_cloud(source, args.out, options)
    except ValueError as exc:
        raise CommandError(f"{args.checkpoint}: {exc}") from None
    if not result.frames:
        print(f"note: no keyframe had a full window of {rule.window} frames: the cloud is empty")
    write_cloud_preview(result, args.out, args.preview)
    print("\n".join(cloud_lines(result, args.out, args.preview, source)))
    return 0
