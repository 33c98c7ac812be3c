"""The ``datagen`` command line: one module per subcommand.

Each subcommand parses its options, loads the config (the only place that
reads config files) and calls library code with typed arguments.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from base import refuse_non_utf8, run_guarded
from datagen.out.names import REPORT_PAGE_NAME

# Subcommand -> its module, in help order. main() imports only the one it runs, so a
# command (and every dask worker process it starts, which imports this script) loads
# what that command needs, not torch for all of them.
COMMANDS = {
    "check": "check",
    "import-kitti-depth": "import_kitti_depth",
    "synth": "synth",
    "build-masks": "build_masks",
    "evaluate": "evaluate",
    "build-shards": "build_shards",
    "verify": "verify",
    "pointcloud": "pointcloud",
    "report": "report",
    "demo": "demo",
}
# Each subcommand's line in ``datagen --help``, as its module registers it: the top-level help is
# built from these without importing any command module (which would load numpy, OpenCV, h5py
# and torch). tests/datagen/cli/test_main.py checks that both give the same text.
SUMMARIES = {
    "check": "check that a dataset loads and summarise it",
    "import-kitti-depth": "copy KITTI's annotated depth into the odometry layout",
    "synth": "render a synthetic stereo sequence (KITTI layout) with ground truth",
    "build-masks": "make auxiliary moving-object masks (official MonoRec layout)",
    "evaluate": "evaluate masks against ground truth",
    "build-shards": "pack training samples into HDF5 shards",
    "verify": "verify HDF5 shards against their manifest",
    "pointcloud": "fuse a run's static depth into one world-frame point cloud, moving objects removed",
    "report": f"write OUT/{REPORT_PAGE_NAME}: the run at a glance",
    "demo": "run the whole pipeline on a fresh synthetic scene",
}
DESCRIPTION = "Auxiliary moving-object masks and training data for MonoRec."


def build_parser(only: Optional[str] = None) -> argparse.ArgumentParser:
    """The ``datagen`` parser with every subcommand (or only ``only``)."""
    parser = argparse.ArgumentParser(prog="datagen", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"datagen.cli.{module}").register(sub)
    return parser


def summary_parser() -> argparse.ArgumentParser:
    """The top-level parser of ``datagen --help``: every subcommand's name and summary, no command module imported."""
    parser = argparse.ArgumentParser(prog="datagen", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, summary in SUMMARIES.items():
        sub.add_parser(name, help=summary)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``datagen`` command line.

    Args:
        argv: arguments without the program name; None reads ``sys.argv``.

    Returns:
        The process exit code (2 and the help text when no command is given).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    refused = refuse_non_utf8(argv)  # a path or name that is not UTF-8: exit 2 before anything runs
    if refused is not None:
        return refused
    if argv and argv[0] in COMMANDS:
        parser = build_parser(argv[0])
    elif not argv or argv[0] in ("-h", "--help"):
        parser = summary_parser()  # help (or no command): nothing heavy is imported
    else:
        parser = build_parser()  # an unknown command: argparse's error names every command
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from datagen.cli.common import BAD_INPUT  # the readers: numpy, PIL

    return run_guarded(args.func, args, bad_input=BAD_INPUT)


if __name__ == "__main__":
    sys.exit(main())
