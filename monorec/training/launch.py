r"""``monorec train --nproc N``: start the ranks of a training run with torchrun's launcher.

It runs ``torch.distributed.run`` (torchrun) in this process with
``--nproc-per-node N -m monorec.cli train ...``, the same as typing::

    torchrun --standalone --nproc-per-node N -m monorec.cli train ...
    torchrun --nnodes M --nproc-per-node N --rdzv-backend c10d --rdzv-endpoint HOST:PORT \
        --rdzv-id ID -m monorec.cli train ...        # on each of M machines

torchrun watches the ranks: when one fails (an exception, a kill) it stops
the others (SIGTERM, then SIGKILL) and this command exits non-zero with a
line naming the rank that failed first. Every rank runs
:func:`monorec.training.run.train`, which joins the process group. When this
process dies without stopping them (SIGKILL), the ranks die with it
(:func:`monorec.training.distributed.follow_the_launcher`).
"""

from __future__ import annotations

import os
import socket
import sys
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

from base import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, PARENT_PID_ENV

WORKER_MODULE = "monorec.cli"  # what each rank runs: ``python -m monorec.cli train ...``
RANK_EXIT_CODES = (EXIT_BAD_INPUT, EXIT_INTERRUPTED)  # a rank's that become the run's; others are EXIT_FAILED


@dataclass(frozen=True)
class Launch:
    """Where the ranks of a run go.

    Attributes:
        nproc: processes on this machine (one per GPU).
        nnodes: machines; more than one needs ``rdzv_endpoint``.
        rdzv_endpoint: ``HOST:PORT`` of the c10d rendezvous, the same on every
            machine (a port that is free on HOST); None = this machine alone.
        rdzv_id: the run's name at the rendezvous, the same on every machine.
    """

    nproc: int
    nnodes: int = 1
    rdzv_endpoint: Optional[str] = None
    rdzv_id: str = "monorec-train"

    @property
    def world_size(self) -> int:
        """The ranks of the whole run."""
        return self.nproc * self.nnodes

    def torchrun_args(self, worker_argv: Sequence[str]) -> list[str]:
        """The command line of torchrun (without ``torchrun``) that runs ``monorec <worker_argv>`` on every rank."""
        if self.rdzv_endpoint is None:
            place = ["--standalone"]  # a c10d rendezvous on a free port of this machine
        else:
            place = ["--rdzv-backend", "c10d", "--rdzv-endpoint", self.rdzv_endpoint, "--rdzv-id", self.rdzv_id]
        nodes = ["--nnodes", str(self.nnodes), "--nproc-per-node", str(self.nproc)]
        return [*nodes, *place, "--max-restarts", "0", "-m", WORKER_MODULE, *worker_argv]


def cpu_threads(nproc: int) -> int:
    """Torch threads per rank on the CPU: this machine's CPUs shared by its ranks (torchrun's default is 1)."""
    from monorec.data import default_loader_workers

    return max(1, default_loader_workers(limit=1 << 20) // nproc)  # the CPUs this process may use, shared


def launch(
    place: Launch, worker_argv: Sequence[str], log: Callable[[str], None] = lambda text: print(text, file=sys.stderr)
) -> int:
    """Run ``monorec <worker_argv>`` on ``place.nproc`` ranks of this machine through torchrun.

    Returns:
        0 when every rank finished; else the first failed rank's exit code
        when it is bad input (2) or an interruption (130), otherwise
        ``EXIT_FAILED``, after a line naming that rank.
    """
    from torch.distributed.elastic.multiprocessing.api import SignalException
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.run import get_args_parser, run

    if place.nnodes > 1 and place.rdzv_endpoint is None:
        raise ValueError("a run on several machines needs a rendezvous endpoint (--rdzv-endpoint HOST:PORT)")
    os.environ.setdefault("OMP_NUM_THREADS", str(cpu_threads(place.nproc)))
    os.environ[PARENT_PID_ENV] = str(os.getpid())  # the ranks die with this process (follow_the_launcher)
    try:
        run(get_args_parser().parse_args(place.torchrun_args(worker_argv)))
    except ChildFailedError as exc:
        rank, failure = exc.get_first_failure()
        how = f"was killed by {failure.signal_name()}" if failure.exitcode < 0 else f"exited with {failure.exitcode}"
        log(
            f"error: rank {rank} (local rank {failure.local_rank} on {socket.gethostname()}, pid {failure.pid}) {how}, "
            "the first rank to fail; torchrun stopped the other ranks of this machine (the rank's own message, "
            "if it wrote one, is above)"
        )
        return failure.exitcode if failure.exitcode in RANK_EXIT_CODES else EXIT_FAILED
    except SignalException as exc:  # torchrun stopped the ranks and passes the signal on
        log(f"interrupted ({exc.sigval.name}): torchrun stopped the ranks")
        return EXIT_INTERRUPTED
    return 0
