"""``monorec evaluate``: the paper's depth metrics (and mask metrics) of a checkpoint on shards."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Optional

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


def missing_target(manifest: dict, target: str) -> Optional[str]:
    """Why the shards of ``manifest`` hold nothing to evaluate against with ``--target``, or None when they do.

    A monocular dataset without depth (TUM-Mono) or a sequence without GT
    depth PNGs gives shards without the target's dataset: every target pixel
    would be 0 and every metric NaN.
    """
    from monorec.data import GT_DEPTH, SPARSE_DEPTH

    datasets = manifest["layout"]["datasets"]
    name, what = (GT_DEPTH, "GT depth (LiDAR / GT)") if target == "gt" else (SPARSE_DEPTH, "DVSO sparse depth")
    if name in datasets:
        return None
    counts = manifest.get("targets", {})
    other = SPARSE_DEPTH if target == "gt" else GT_DEPTH
    hint = (
        f"; --target {'sparse' if target == 'gt' else 'gt'} evaluates against the depth they hold"
        if other in datasets
        else ""
    )
    return (
        f"these shards have no depth targets to evaluate against: no {what} (dataset '{name}', --target {target}; "
        f"{counts.get('gt_depth_samples', 0)} samples with GT depth, {counts.get('sparse_depth_samples', 0)} with "
        f"sparse depth of {counts.get('samples', '?')}): they were built from a dataset without it{hint}"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``monorec evaluate``: depth (and mask) metrics over the shards, printed and optionally as JSON; returns 0.

    Raises:
        CommandError: the shards hold no depth target of ``--target``, or no
            sample has a target pixel within the depth cap (metrics would be NaN).
    """
    from monorec.data import MVOBJ_MASK, ShardDataset, load_manifest
    from monorec.evaluation import evaluate_model
    from monorec.metrics import MAX_DEPTH

    manifest = load_manifest(args.shards)
    why = missing_target(manifest, args.target)
    if why is not None:
        raise CommandError(f"{args.shards}: {why}")
    model = load_model(args)
    masks = MVOBJ_MASK in manifest["layout"]["datasets"]
    dataset = ShardDataset(
        args.shards, return_stereo=False, return_mvobj_mask=masks, target=args.target, images="uint8"
    )
    result = evaluate_model(model, dataset, args.batch_size, loader_workers(args))
    if any(math.isnan(v) for v in result.depth.values()):
        raise CommandError(
            f"{args.shards}: these shards have no depth targets to measure: none of the {result.samples} samples "
            f"has a --target {args.target} pixel with depth in (0, {MAX_DEPTH:g}] m, so every depth metric is undefined"
        )
    print(format_table(result))
    if args.json is not None:
        doc = {
            "checkpoint": str(args.checkpoint),
            "shards": str(args.shards),
            "target": args.target,
            **result.as_dict(),
        }
        write_json_atomic(args.json, doc)  # strict JSON (base.files: the one JSON writer)
    return 0
