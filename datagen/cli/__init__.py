"""The ``datagen`` command line: one module per subcommand.

Each subcommand parses its options, loads the config (the only place that
reads config files) and calls library code with typed arguments.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from datagen.cli import build_masks, build_shards, check, demo, evaluate, pointcloud, report, synth, verify
from datagen.cli.common import run_guarded


def build_parser() -> argparse.ArgumentParser:
    """The ``datagen`` argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="datagen",
        description="Auxiliary moving-object masks and training data for MonoRec.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check.register(sub)
    synth.register(sub)
    build_masks.register(sub)
    evaluate.register(sub)
    build_shards.register(sub)
    verify.register(sub)
    pointcloud.register(sub)
    report.register(sub)
    demo.register(sub)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``datagen`` command line.

    Args:
        argv: arguments without the program name; None reads ``sys.argv``.

    Returns:
        The process exit code (2 and the help text when no command is given).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return run_guarded(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
