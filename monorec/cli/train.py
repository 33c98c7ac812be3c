"""``monorec train``: one training stage on shards (docs/training.md); ``--nproc N`` on N processes."""

from __future__ import annotations

import argparse
from pathlib import Path

LAUNCH_OPTIONS = ("nproc", "nnodes", "rdzv_endpoint", "rdzv_id")  # the launcher's, not passed on to the ranks


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand to ``sub``."""
    p = sub.add_parser(
        "train",
        help="train one stage (depth_bootstrap, mask_bootstrap, mask_refinement, depth_refinement)",
        description="Train the stage named in --config on HDF5 shards; writes checkpoint-epoch<N>.pth, "
        "model_best.pth, metrics.csv, steps.csv and config.yaml to --out.",
    )
    p.add_argument("--config", type=Path, required=True, help="stage config, e.g. configs/train/depth_bootstrap.yaml")
    p.add_argument("--shards", type=Path, default=None, help="training shards (default: the config's data.shards)")
    p.add_argument("--val-shards", type=Path, default=None, help="validation shards (default: data.val_shards)")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--init", type=Path, default=None, help="previous stage's checkpoint (overrides init_from)")
    start.add_argument("--resume", type=Path, default=None, help="continue this run from one of its checkpoints")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set trainer.max_steps=10",
    )
    p.add_argument(
        "--offline",
        action="store_true",
        help="never download the ImageNet ResNet-18 (runtime.offline): missing from torch's hub cache, exit 2",
    )
    p.add_argument(
        "--no-verify",
        action="store_true",
        help="skip the start-up check that every shard has the size its manifest records",
    )
    add_launch_options(p)
    p.set_defaults(func=run, parser=p)


def add_launch_options(p: argparse.ArgumentParser) -> None:
    """The options that start the run on several processes (torchrun, docs/training.md)."""
    group = p.add_argument_group("several devices (torchrun: one process per GPU, or CPU processes)")
    group.add_argument(
        "--nproc",
        type=int,
        default=None,
        metavar="N",
        help="train on N processes of this machine with DistributedDataParallel (one per GPU); "
        "data.batch_size is the global batch, divided among all ranks",
    )
    group.add_argument("--nnodes", type=int, default=1, metavar="M", help="machines of the run (each runs --nproc)")
    group.add_argument(
        "--rdzv-endpoint",
        default=None,
        metavar="HOST:PORT",
        help="c10d rendezvous of a run on several machines: the same free port of one machine, on every machine",
    )
    group.add_argument("--rdzv-id", default="monorec-train", help="the run's name at the rendezvous (same everywhere)")


def worker_argv(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[str]:
    """The ``monorec train ...`` command line of each rank: ``args`` without the launcher's options."""
    argv = ["train"]
    for action in parser._actions:
        if not action.option_strings or action.dest in (*LAUNCH_OPTIONS, "help"):
            continue
        value, option = getattr(args, action.dest), action.option_strings[-1]
        if isinstance(action, argparse._StoreTrueAction):
            argv += [option] if value else []
        elif isinstance(action, argparse._AppendAction):
            argv += [text for item in value or () for text in (option, str(item))]
        elif isinstance(action, argparse._StoreAction):
            argv += [option, str(value)] if value is not None else []
        else:  # a new kind of option must be passed on here
            raise TypeError(f"cannot pass {option} ({type(action).__name__}) on to the ranks")
    return argv


def run(args: argparse.Namespace) -> int:
    """Run ``monorec train``: train the configured stage and print where its checkpoints and logs are.

    Returns:
        0; with ``--nproc``, the launcher's exit code (:func:`monorec.training.launch.launch`).
    """
    from monorec.training.config import load_train_config
    from monorec.training.distributed import from_environment
    from monorec.training.pretrained import encoder_weights
    from monorec.training.run import train

    # Bad input stops here, before any rank starts; each rank gets --offline too (worker_argv).
    cfg = load_train_config(args.config, [*args.overrides, *(["runtime.offline=true"] if args.offline else [])])
    encoder = encoder_weights(cfg)  # before anything is written: missing offline = exit 2; a download happens now
    if args.nproc is not None or args.nnodes > 1:
        return _launch(args, cfg.data.batch_size)
    result = train(
        cfg,
        args.out,
        shards=args.shards,
        val_shards=args.val_shards,
        init=args.init,
        resume=args.resume,
        verify=not args.no_verify,
    )
    if not from_environment().main:
        return 0
    print(f"stage         {cfg.stage}: {result.state.epoch} epochs, {result.state.step} steps")
    print(f"best          {result.best if result.best else 'none (no monitored value yet)'}")
    print(f"last          {result.last if result.last else 'none written'}")
    print(f"logs          {Path(args.out) / 'metrics.csv'}, {Path(args.out) / 'steps.csv'}")
    if encoder is False:  # repeated after the run: the start-up warning may have scrolled away
        print("WARNING       random encoder (model.pretrained_resnet: none): the paper used ImageNet weights")
    return 0


def _launch(args: argparse.Namespace, batch_size: int) -> int:
    from base import CommandError
    from monorec.training.launch import Launch, launch
    from monorec.training.run import check_global_batch

    if args.nproc is not None and args.nproc < 1 or args.nnodes < 1:
        raise CommandError(f"--nproc and --nnodes need at least 1, got {args.nproc} and {args.nnodes}")
    if args.nnodes > 1 and args.rdzv_endpoint is None:
        raise CommandError("--nnodes > 1 needs --rdzv-endpoint HOST:PORT (the same on every machine)")
    place = Launch(args.nproc or 1, args.nnodes, args.rdzv_endpoint, args.rdzv_id)
    check_global_batch(batch_size, place.world_size)
    return launch(place, worker_argv(args.parser, args))
