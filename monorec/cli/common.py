"""Options and error handling shared by the ``monorec`` subcommands."""

from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path

EXIT_FAILED = 1  # an OS error while writing (disk full, ...): the message names the file and errno
EXIT_BAD_INPUT = 2  # bad config, shards, checkpoint or arguments
EXIT_INTERRUPTED = 130
DEVICES = ("auto", "cpu", "cuda")


class CommandError(Exception):
    """A usage problem found after parsing (exit code 2)."""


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


def describe_os_error(exc: OSError) -> str:
    """``PATH: strerror (errno N, ENAME)`` for the message of a failed write."""
    name = errno.errorcode.get(exc.errno, "?") if exc.errno is not None else "?"
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc} (errno {exc.errno}, {name})"


def load_model(args: argparse.Namespace):
    """The checkpoint's MonoRecModel, in eval mode on the requested device."""
    from monorec import checkpoints
    from monorec.model import model_from_checkpoint
    from monorec.train import resolve_device

    if not args.checkpoint.is_file():
        raise CommandError(f"{args.checkpoint}: no such checkpoint")
    try:
        model = model_from_checkpoint(
            args.checkpoint, allowed_globals=checkpoints.OFFICIAL_CONFIG_GLOBALS, trust=args.trust_checkpoint
        )
    except (OSError, RuntimeError, TypeError, KeyError, checkpoints.UnsafeCheckpointError) as exc:
        raise CommandError(f"{args.checkpoint}: cannot load the model: {exc}") from None
    return model.eval().to(resolve_device(args.device))


def run_guarded(func, args: argparse.Namespace) -> int:
    """Run a subcommand, turning expected errors into a message and exit code 2."""
    from monorec.config import ConfigError
    from monorec.data import ShardError
    from monorec.train import TrainError
    from monorec.training.checkpointing import CheckpointError

    try:
        return int(func(args) or 0)
    except (ConfigError, ShardError, TrainError, CheckpointError, CommandError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # disk full, quota, read-only folder: nothing partial is left under a final name
        print(f"error: cannot write {describe_os_error(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def parse_frames(text: str) -> tuple[int, int]:
    """``"168:170"`` -> (168, 170): both ends included."""
    first, sep, last = text.partition(":")
    try:
        a, b = int(first), int(last)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST frame ids such as 168:170, got {text!r}") from None
    if not sep or a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST with 0 <= FIRST <= LAST, got {text!r}")
    return a, b
