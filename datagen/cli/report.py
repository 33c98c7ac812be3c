"""``datagen report``: ``OUT/report.html``, one self-contained page showing a build-masks run (docs/report.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import CommandError
from datagen.masks.evaluation import GroundTruthError
from datagen.out import names
from datagen.out.lock import hold_out_lock
from datagen.out.record import record_written
from datagen.report.writer import write_report


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``datagen report`` to the subcommands."""
    p = sub.add_parser(
        "report",
        help=f"write OUT/{names.REPORT_PAGE_NAME}: the run at a glance",
        description=f"One self-contained HTML page (inline images, no script, no network) beside "
        f"OUT/{names.RUN_REPORT_NAME}: "
        "config and hash, per-stage tasks and times, instance decisions per class and sequence, up to 60 preview "
        "thumbnails linking to the full previews, the evaluation figures (with --gt, or an evaluate JSON saved in "
        "OUT) and the point-cloud preview of the last datagen pointcloud. build-masks writes it after every run.",
    )
    p.add_argument("out", type=Path, metavar="OUT", help="the output folder of build-masks")
    p.add_argument("--gt", type=Path, default=None, metavar="DIR", help="ground truth to evaluate the masks against")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the report; exit code 0 (bad input: CommandError, exit code 2)."""
    if not args.out.is_dir():
        raise CommandError(f"{args.out}: no such folder")
    with hold_out_lock(args.out):
        try:
            path = write_report(args.out, args.gt)
            record_written(args.out, "report-command", [path, names.evaluation_path(args.out)])
        except GroundTruthError as exc:
            raise CommandError(str(exc)) from None
    print(f"report        {path}")
    return 0
