"""``monorec evaluate``: the paper's depth metrics (and mask metrics) of a checkpoint on shards."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from base import CommandError, write_json_atomic
from monorec.cli.common import add_checkpoint_options, load_model, loader_workers


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``evaluate`` subcommand to ``sub``."""
    p = sub.add_parser(
        "evaluate",
        help="depth metrics (abs_rel ... a3, 80 m cap) and, with masks, mask precision/recall/IoU",
        description="Evaluates the checkpoint's model on every shard sample against the GT inverse depth "
        "(docs/metrics.md); prints a table, optionally writes JSON.",
    )
    add_checkpoint_options(p)
    p.add_argument("--target", choices=("gt", "sparse"), default="gt", help="depth target (default gt: LiDAR / GT)")
    p.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    p.set_defaults(func=run)


def format_table(result) -> str:
    """The paper's columns in one row, then the mask metrics."""
    from monorec.mask_counts import MASK_METRICS
    from monorec.metrics import DEPTH_METRICS

    fmt = lambda v: "nan" if math.isnan(v) else f"{v:.4f}"
    lines = []
    if result.depth:
        lines += [
            "  ".join(f"{k:>8}" for k in DEPTH_METRICS),
            "  ".join(f"{fmt(result.depth[k]):>8}" for k in DEPTH_METRICS),
        ]
    if result.mask is not None:
        lines += [
            "",
            "  ".join(f"{k:>9}" for k in MASK_METRICS),
            "  ".join(f"{fmt(result.mask[k]):>9}" for k in MASK_METRICS),
        ]
    lines.append(f"({result.samples} samples)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``monorec evaluate``: depth (and mask) metrics over the shards, printed and optionally as JSON; returns 0.

    Raises:
        CommandError: no sample has a depth target pixel (every metric would be NaN).
    """
    from monorec.data import MVOBJ_MASK, ShardDataset, load_manifest
    from monorec.evaluation import evaluate_model

    model = load_model(args)
    masks = MVOBJ_MASK in load_manifest(args.shards)["layout"]["datasets"]
    dataset = ShardDataset(
        args.shards, return_stereo=False, return_mvobj_mask=masks, target=args.target, images="uint8"
    )
    result = evaluate_model(model, dataset, args.batch_size, loader_workers(args))
    check_measured(result, args.shards, args.target)
    print(format_table(result))
    if args.json is not None:
        doc = {
            "checkpoint": str(args.checkpoint),
            "shards": str(args.shards),
            "target": args.target,
            **result.as_dict(),
        }
        write_json_atomic(args.json, doc)  # strict JSON: never a bare NaN
    return 0


def check_measured(result, shards: Path, target: str) -> None:
    """Refuse results with nothing measured: no target pixel anywhere makes every depth metric NaN.

    Raises:
        CommandError: naming the shards, the target and the depth cap (exit code 2).
    """
    from monorec.metrics import MAX_DEPTH

    if any(math.isnan(v) for v in result.depth.values()):
        raise CommandError(
            f"{shards}: these shards have no depth targets to measure: none of the {result.samples} samples "
            f"has a --target {target} pixel with depth in (0, {MAX_DEPTH:g}] m, so every depth metric is undefined"
        )
