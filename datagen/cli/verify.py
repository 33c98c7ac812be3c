"""``datagen verify``: check HDF5 shards against their manifest (exit 1 if any is bad)."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import EXIT_FAILED, CommandError, Progress
from datagen.shards import VerifyReport, verify_shards
from monorec import ShardError

MAX_LISTED = 50  # bad samples printed; the rest are counted


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``verify`` subcommand to ``sub``."""
    p = sub.add_parser(
        "verify",
        help="verify HDF5 shards against their manifest",
        description="Check the manifest, every shard's SHA-256 and every sample's checksum and shapes. "
        "Exit code 0: all fine; 1: some shard or sample is bad (listed); 2: no readable manifest.",
    )
    p.add_argument("shards", type=Path, metavar="SHARDS", help="shard folder (holding manifest.json)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``datagen verify``: check every shard and print the report.

    Returns:
        0 when nothing is bad, ``EXIT_FAILED`` when some shard or sample is.

    Raises:
        CommandError: the folder has no readable manifest.
    """
    try:
        with Progress("verify", 0) as bar:
            report = verify_shards(args.shards, progress=lambda done, total: bar.update(done, total))
    except (FileNotFoundError, ShardError) as exc:
        raise CommandError(str(exc)) from None
    print(format_report(report))
    return 0 if report.ok else EXIT_FAILED


def format_report(r: VerifyReport) -> str:
    """The report as printed by ``datagen verify``: bad shards and samples (at most ``MAX_LISTED``), then a verdict."""
    lines = []
    for b in r.bad_shards:
        lines.append(f"corrupt shard  {b.file}: {b.reason}")
    for b in r.bad_samples[:MAX_LISTED]:
        lines.append(f"corrupt sample {b.file}[{b.index}] (sequence {b.sequence}, frame {b.frame_id}): {b.reason}")
    if len(r.bad_samples) > MAX_LISTED:
        lines.append(f"... and {len(r.bad_samples) - MAX_LISTED} more corrupt samples")
    for name in r.unlisted:
        lines.append(f"note: {name} is not in the manifest (ignored)")
    if r.ok:
        lines.append(f"ok: {r.shards} shards, {r.samples} samples verified in {r.folder}")
    else:
        bad = len({b.file for b in r.bad_shards} | {b.file for b in r.bad_samples})
        lines.append(f"FAILED: {bad} of {r.shards} shards and {len(r.bad_samples)} of {r.samples} samples are bad")
    return "\n".join(lines)
