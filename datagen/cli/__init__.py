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
from datagen.cli.common import BAD_INPUT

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


def build_parser(only: Optional[str] = None) -> argparse.ArgumentParser:
    """The ``datagen`` parser with every subcommand (or only ``only``)."""
    parser = argparse.ArgumentParser(
        prog="datagen",
        description="Auxiliary moving-object masks and training data for MonoRec.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"datagen.cli.{module}").register(sub)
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
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return run_guarded(args.func, args, bad_input=BAD_INPUT)


if __name__ == "__main__":
    sys.exit(main())
