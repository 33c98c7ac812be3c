"""Options and error handling shared by the ``datagen`` subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional

from datagen.config import PipelineConfig, load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers.sequence_sets import describe_sequence_sets, expand_sequence_sets
from workflows import WorkflowError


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
    parser.add_argument(
        "--sequences",
        nargs="+",
        required=required,
        action=SequenceNames,
        metavar="SEQ",
        help=f"sequence names, e.g. 00 07, or sets: {describe_sequence_sets()}",
    )


class SequenceNames(argparse.Action):
    """``--sequences``: the names given, each set name (``official-train``) replaced by its sequences."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        """Store the expanded names; a sequence named twice is a usage error (exit 2)."""
        try:
            setattr(namespace, self.dest, expand_sequence_sets(values))
        except ValueError as exc:
            parser.error(f"{option_string}: {exc}")


def config_from_args(args: argparse.Namespace) -> PipelineConfig:
    """The pipeline config named by ``--config`` with the ``--set`` overrides applied."""
    return load_pipeline_config(args.config, args.overrides)


# Bad input (exit 2) beside base.cli's own: a dataset problem, and the workflow engine's
# WorkflowError family (bad cluster options or an unreachable scheduler, a work folder
# another command holds, an unknown --force stage).
BAD_INPUT = (DatasetError, WorkflowError)
