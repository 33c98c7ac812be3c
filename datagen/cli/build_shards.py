"""``datagen build-shards``: pack training samples into HDF5 shards (docs/shards.md).

Checks everything first (config, sequence names, dataset metadata and image
headers, depth-PNG headers, masks against their folder's record, cluster
flags: exit code 2, nothing written), then runs one workflow-engine task per
shard (:mod:`datagen.shards.build`): in this process with ``--workers 0``,
else on dask. It holds the mask folder's shared lock from the checks until
the manifest is written (a build-masks writing there: exit code 2). Shards
that still fail after their retries are listed, with the reason (a file that
fails to decode, ``[Errno 28] No space left on device`` naming the shard),
and the exit code is 1; the finished shards stay for the rerun. Exit 130 on
Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from base import EXIT_FAILED, CommandError, describe_os_error
from datagen.cli.common import add_config_options, add_dataset_options, config_from_args
from datagen.shards import BuildSummary, ShardBuildError, plan_build, run_plan
from datagen.shards.masks import reading_masks
from datagen.shards.pipeline import STAGE
from workflows import REPORT_NAME, add_cluster_options, check_cluster, cluster_from_args

BYTES_PER_MB = 1e6


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``build-shards`` to the ``datagen`` parser."""
    p = sub.add_parser(
        "build-shards",
        help="pack training samples into HDF5 shards",
        description="Pack every keyframe that has all its temporal frames (images, poses, intrinsics, depth "
        "targets, auxiliary mask) into HDF5 shards with a manifest. Resumable: a rerun rebuilds only "
        "missing or invalid shards.",
    )
    add_dataset_options(p)
    add_config_options(p)
    masks = p.add_mutually_exclusive_group(required=True)
    masks.add_argument("--masks", type=Path, help="mask folder written by `datagen build-masks` (official layout)")
    masks.add_argument("--no-masks", action="store_true", help="build without auxiliary masks")
    p.add_argument(
        "--unrecorded-masks",
        action="store_true",
        help="--masks has no build-masks record (masks made by another tool, official layout): pack them as they "
        "are (a folder with a record is still checked against it)",
    )
    p.add_argument("--out", type=Path, required=True, help="shard folder (manifest.json and shard-*.h5)")
    p.add_argument(
        "--samples-per-shard", type=int, metavar="N", help="samples per HDF5 file (config shards.samples_per_shard)"
    )
    add_cluster_options(p)
    p.set_defaults(func=run)


# ------------------------------------------------------------------------ run

SHARD_STAGE = STAGE  # the one stage name --force accepts here


def run(args: argparse.Namespace) -> int:
    """Run ``build-shards``; exit code 0, 1 (some shards failed, or an OS error while writing) or 2 (bad input)."""
    if args.samples_per_shard is not None:
        args.overrides = list(args.overrides) + [f"shards.samples_per_shard={args.samples_per_shard}"]
    cfg = config_from_args(args)
    masks = None if args.no_masks else args.masks
    # Check the inputs before a cluster starts: bad input fails in a second, nothing written (exit code 2).
    unknown = [stage for stage in args.force if stage != SHARD_STAGE]
    if unknown:
        raise CommandError(f"--force {unknown[0]}: build-shards has one stage, '{SHARD_STAGE}' (rebuild every shard)")
    with reading_masks(masks):  # the masks' shared lock: a build-masks writing into them is refused (exit code 2)
        plan = plan_build(args.dataset, args.sequences, cfg, args.out, masks, unrecorded_masks=args.unrecorded_masks)
        cluster = cluster_from_args(args, device="cpu")  # packing shards is CPU and disk work; bad flags: exit code 2
        check_cluster(cluster)  # a --listen address not of this machine, a scheduler that does not answer: exit 2
        try:
            summary = run_plan(plan, cluster, force=SHARD_STAGE in args.force, fail_fast=args.fail_fast)
        except ShardBuildError as exc:
            print(format_failures(exc, plan.out), file=sys.stderr)
            return EXIT_FAILED
        except OSError as exc:  # the folder, its lock, the run report or the manifest (e.g. a full disk)
            print(f"error: cannot write {describe_os_error(exc)}; nothing was lost: rerun to resume", file=sys.stderr)
            return EXIT_FAILED
    print(format_summary(summary))
    return 0


def format_failures(exc: ShardBuildError, out: Path) -> str:
    """The failed-shard list: one line per shard not in place, and where the tracebacks are."""
    lines = [
        f"error: {len(exc.failures)} of {exc.total} shards failed after their retries; the finished ones stay in "
        f"{out}, no manifest was written (tracebacks in {out / REPORT_NAME}); rerun to resume:"
    ]
    lines += [f"  {file}: {why}" for file, why in exc.failures]
    return "\n".join(lines)


def format_summary(s: BuildSummary) -> str:
    """The lines ``build-shards`` and ``demo`` print."""
    layout = s.layout
    parts = [
        f"shards        {s.shards} in {s.out} ({len(s.rebuilt)} written, {len(s.reused)} kept)",
        f"samples       {s.samples} ({s.moving_samples} with a moving object)"
        + ("" if layout.masks else "; built without masks"),
        f"views         {', '.join(layout.views)}" + ("" if layout.stereo else " (monocular: no stereo frame)"),
        f"targets       {s.target_note}",
        f"size          {s.bytes / BYTES_PER_MB:.1f} MB "
        f"({s.bytes / max(s.samples, 1) / BYTES_PER_MB:.2f} MB per sample)",
        f"time          {s.seconds:.1f} s",
        f"manifest      {s.manifest}",
    ]
    return "\n".join(parts)
