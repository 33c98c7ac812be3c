"""Command-line options shared by ``datagen build-masks`` and ``datagen build-shards``.

The commands call :func:`add_cluster_options` on their parser, then
:func:`cluster_from_args` and :func:`run_options_from_args` to get the typed
options :func:`workflows.run_stages` takes. Only this module knows argparse.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional

from workflows.cluster import LOCALHOST, ClusterError, ClusterOptions, TLSFiles
from workflows.engine import RunOptions


def _non_negative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def add_cluster_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers/--scheduler/--listen/--insecure-listen/--tls-*/--fail-fast/--force``."""
    g = parser.add_argument_group("where and how the stages run (docs/scaling.md)")
    where = g.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_non_negative,
        default=None,
        metavar="N",
        help="worker processes of a local dask cluster (default: one per CPU core, or per GPU with "
        "--device cuda); 0 runs everything in this process without dask (debugging)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run on an existing dask scheduler, tcp://HOST:PORT or tls://HOST:PORT; the dataset and "
        "--out must be on a filesystem every worker sees",
    )
    g.add_argument(
        "--listen",
        default=LOCALHOST,
        metavar="HOST",
        help=f"interface the local cluster's scheduler, workers and dashboard bind to (default {LOCALHOST}); "
        "an address other machines reach needs --tls-* files (your certificates) or --insecure-listen",
    )
    g.add_argument(
        "--insecure-listen",
        action="store_true",
        help="run the local cluster without TLS (plain TCP): anyone who reaches --listen can run code in its "
        "workers; by default it speaks TLS with a certificate made for the run",
    )
    g.add_argument(
        "--tls-ca-file",
        type=Path,
        default=None,
        metavar="PEM",
        help="CA certificate for a tls:// scheduler, or of the local cluster's own certificates",
    )
    g.add_argument(
        "--tls-cert",
        type=Path,
        default=None,
        metavar="PEM",
        help="client certificate for a tls:// scheduler, or the local cluster's (every role's)",
    )
    g.add_argument("--tls-key", type=Path, default=None, metavar="PEM", help="private key of --tls-cert")
    g.add_argument("--fail-fast", action="store_true", help="stop at the first task that still fails after its retries")
    g.add_argument(
        "--force",
        action="append",
        default=[],
        metavar="STAGE",
        help="recompute STAGE and every stage after it even if cached (repeatable)",
    )


def cluster_from_args(args: argparse.Namespace, device: str = "cpu") -> ClusterOptions:
    """The :class:`ClusterOptions` the parsed flags describe.

    Args:
        args: parsed arguments of a parser given :func:`add_cluster_options`.
        device: the resolved device (``cpu`` or ``cuda``; the command resolves ``auto``).

    Raises:
        workflows.cluster.ClusterError: inconsistent flags (exit code 2 in the CLI).
    """
    tls_parts = (args.tls_ca_file, args.tls_cert, args.tls_key)
    tls: Optional[TLSFiles] = None
    if any(p is not None for p in tls_parts):
        if not all(p is not None for p in tls_parts):
            raise ClusterError("--tls-ca-file, --tls-cert and --tls-key go together")
        tls = TLSFiles(str(args.tls_ca_file), str(args.tls_cert), str(args.tls_key))
    return ClusterOptions(
        workers=args.workers,
        scheduler=args.scheduler,
        listen=args.listen,
        tls=tls,
        device=device,
        insecure_listen=args.insecure_listen,
    )


def run_options_from_args(args: argparse.Namespace, retries: int, work_dir: Optional[str] = None) -> RunOptions:
    """The :class:`RunOptions` of the flags plus the ``workflow`` config section.

    Args:
        args: parsed arguments.
        retries: ``workflow.retries``.
        work_dir: ``workflow.work_dir`` (None = ``<out>/.work``).
    """
    work = Path(work_dir) if work_dir is not None else None
    return RunOptions(work_dir=work, retries=retries, fail_fast=args.fail_fast, force=tuple(args.force))
