"""The ``monorec`` command: train the four MonoRec stages on shards, predict, evaluate.

``monorec train --config configs/train/<stage>.yaml --shards SHARDS --out DIR``,
``monorec predict --checkpoint CKPT --shards SHARDS --out DIR``,
``monorec evaluate --checkpoint CKPT --shards SHARDS [--json FILE]``
(docs/training.md), ``monorec pointcloud --checkpoint CKPT --shards SHARDS --out cloud.ply``
(docs/pointcloud.md). Exit codes: 0 done, 1 a write failed (disk full, ...;
the message names the file and errno), 2 bad input (config, shards,
checkpoint; a message names it), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from base import refuse_non_utf8, run_guarded
from monorec.cli.common import bad_input_errors


def build_parser() -> argparse.ArgumentParser:
    """The ``monorec`` argument parser with every subcommand registered."""
    # Imported here: ``datagen`` imports monorec.cli.cloud_options and cloud_output, not the commands.
    from monorec.cli import evaluate, pointcloud, predict, train

    parser = argparse.ArgumentParser(prog="monorec", description="Train, run and evaluate MonoRec on HDF5 shards.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    train.register(sub)
    predict.register(sub)
    evaluate.register(sub)
    pointcloud.register(sub)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``monorec`` command line.

    Args:
        argv: arguments without the program name; None reads ``sys.argv``.

    Returns:
        The process exit code (2 and the help text when no command is given).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    refused = refuse_non_utf8(argv)  # a path or name that is not UTF-8: exit 2 before anything runs
    if refused is not None:
        return refused
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return run_guarded(args.func, args, bad_input=bad_input_errors())
