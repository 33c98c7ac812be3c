"""Options and error handling shared by the ``datagen`` subcommands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

from datagen.config import PipelineConfig, load_pipeline_config
from datagen.errors import DatasetError
from monorec.cli.common import CommandError  # noqa: F401  (one usage-error type for both CLIs)
from monorec.config import ConfigError
from workflows.errors import WorkflowError

EXIT_OK = 0
EXIT_FAILED = 1  # the command ran, but some work failed
EXIT_BAD_INPUT = 2  # bad config, dataset or arguments: nothing was written


def add_config_options(parser: argparse.ArgumentParser, default: Optional[str] = None) -> None:
    """Add ``--config`` (YAML file, default ``default``) and repeatable ``--set SECTION.KEY=VALUE``."""
    parser.add_argument("--config", type=Path, default=default, help="YAML config (defaults: the paper's values)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set moving.depth_ratio_threshold=1.6",
    )


def add_dataset_options(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """Add ``--dataset`` (root folder) and ``--sequences`` (names), required unless ``required`` is False."""
    parser.add_argument("--dataset", type=Path, required=required, help="dataset root folder")
    parser.add_argument("--sequences", nargs="+", required=required, metavar="SEQ", help="sequence names, e.g. 00 07")


def config_from_args(args: argparse.Namespace) -> PipelineConfig:
    """The pipeline config named by ``--config`` with the ``--set`` overrides applied."""
    return load_pipeline_config(args.config, args.overrides)


def run_guarded(func, args: argparse.Namespace) -> int:
    """Run a subcommand, turning expected errors into a message and exit code 2.

    Expected errors: bad config or dataset, usage problems, and the workflow
    engine's :class:`~workflows.errors.WorkflowError` family (bad cluster
    options or an unreachable scheduler, a work folder another command holds,
    an unknown ``--force`` stage).
    """
    try:
        return int(func(args) or 0)
    except (ConfigError, DatasetError, CommandError, WorkflowError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
