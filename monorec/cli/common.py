"""Options and error handling shared by the ``monorec`` subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import CommandError

DEVICES = ("auto", "cpu", "cuda")


def add_checkpoint_options(parser: argparse.ArgumentParser) -> None:
    """Add the options of a command that runs a checkpoint on shards (checkpoint, shards, batch, workers, device)."""
    parser.add_argument(
        "--checkpoint", type=Path, required=True, help="MonoRec checkpoint (this project's or official)"
    )
    parser.add_argument("--shards", type=Path, required=True, help="shard folder (manifest.json and shard-*.h5)")
    parser.add_argument("--batch-size", type=int, default=2, help="samples per forward pass (default 2, official)")
    parser.add_argument(
        "--workers", type=int, default=None, help="loader worker processes (default: the CPUs, at most 4)"
    )
    parser.add_argument("--device", choices=DEVICES, default="auto", help="where the model runs (default auto)")
    parser.add_argument(
        "--trust-checkpoint",
        action="store_true",
        help="allow arbitrary pickled objects in the checkpoint (only for files you trust)",
    )


def loader_workers(args: argparse.Namespace) -> int:
    """``--workers``, or by default the CPUs this process may use, at most 4."""
    from monorec.data import default_loader_workers

    return args.workers if args.workers is not None else default_loader_workers()


def load_model(args: argparse.Namespace):
    """The checkpoint's MonoRecModel, in eval mode on the requested device."""
    from monorec import checkpoints
    from monorec.model import model_from_checkpoint
    from monorec.training.run import resolve_device

    if not args.checkpoint.is_file():
        raise CommandError(f"{args.checkpoint}: no such checkpoint")
    try:
        model = model_from_checkpoint(
            args.checkpoint, allowed_globals=checkpoints.OFFICIAL_CONFIG_GLOBALS, trust=args.trust_checkpoint
        )
    except (OSError, RuntimeError, TypeError, KeyError, checkpoints.UnsafeCheckpointError) as exc:
        raise CommandError(f"{args.checkpoint}: cannot load the model: {exc}") from None
    return model.eval().to(resolve_device(args.device))


def bad_input_errors() -> tuple[type, ...]:
    """The library's exceptions that ``monorec`` reports as bad input (exit 2), beside the shared ones.

    Imported on call: they live in modules that load torch, which ``monorec --help`` must not.
    """
    from monorec.data import ShardError
    from monorec.training.checkpointing import CheckpointError
    from monorec.training.run import TrainError

    # A missing input file is bad input; other OS errors are exit 1 (base.cli.run_guarded).
    return (ShardError, TrainError, CheckpointError, FileNotFoundError)
