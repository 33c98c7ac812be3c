"""``datagen evaluate``: masks of a ``build-masks`` run against ground truth (docs/evaluation.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import CommandError
from datagen.cli.common import SequenceNames
from datagen.masks.evaluation import GroundTruthError, evaluate_masks, format_table
from datagen.out.evaluation_file import write_evaluation
from datagen.out.names import EVALUATION_NAME
from datagen.out.owned import check_output_path
from datagen.out.record import OutputRecord
from datagen.readers.sequence_sets import describe_sequence_sets


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``evaluate`` subcommand to ``sub``."""
    p = sub.add_parser(
        "evaluate",
        help="evaluate masks against ground truth",
        description="Pixel precision, recall and IoU (pooled over frames), moving-instance recall (>= 50% of an "
        "instance-frame covered) and parked rejection (>= 90% not covered), per sequence and overall, and the "
        "instance-frames the run left undecided with how many of them the ground truth calls moving, against "
        "ground truth in the layout `datagen synth` writes (docs/evaluation.md).",
    )
    p.add_argument("--pred", type=Path, required=True, help="output folder of datagen build-masks")
    p.add_argument(
        "--gt", type=Path, required=True, help="ground-truth root (gt/<seq>/..., sequences/<seq>/instances/)"
    )
    p.add_argument(
        "--sequences",
        nargs="+",
        default=None,
        action=SequenceNames,
        metavar="SEQ",
        help=f"sequences or sets: {describe_sequence_sets()} (default: all predicted)",
    )
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    p.add_argument(
        "--min-pixels",
        type=int,
        default=1,
        metavar="N",
        help="leave instance-frames smaller than N pixels out of the instance figures "
        "(the figures over all sizes are reported too); default 1: all",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``datagen evaluate``: print the mask figures, optionally write them as JSON.

    Raises:
        CommandError: the ground truth or the predictions cannot be read.
    """
    if args.json is not None:  # before any work: never over one of OUT's own files (evaluation.json is this format)
        check_output_path(args.pred, args.json, "--json", OutputRecord.load(args.pred).files, allowed=[EVALUATION_NAME])
    try:
        result = evaluate_masks(args.pred, args.gt, args.sequences, args.min_pixels)
    except (GroundTruthError, FileNotFoundError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    print(format_table(result))
    if args.json is not None:
        write_evaluation(args.json, result.to_json())
        print(f"figures written to {args.json}")
    return 0
