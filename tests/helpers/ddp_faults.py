"""``python -m helpers.ddp_faults train ...``: ``monorec`` with test switches, for the distributed tests.

Run like ``python -m monorec.cli``; as the launcher (``--nproc``) it starts
every rank with this module instead of ``monorec.cli``. Environment switches:

* ``MONOREC_FAULT=kill:R:S`` / ``raise:R:S`` / ``stall:R:S``: rank R
  SIGKILLs itself, raises, or stops answering (sleeps), as its step S
  (1-based) starts.
* ``MONOREC_ENCODER_EVAL=1``: the ResNet's batch-norm layers use their
  running statistics in training (no batch statistics), so that the steps
  of 2 ranks x B/2 samples are those of 1 process x B.
"""

from __future__ import annotations

import os
import signal
import sys
import time

from monorec.cli import main
from monorec.training import launch, loop

FAULT = "MONOREC_FAULT"
ENCODER_EVAL = "MONOREC_ENCODER_EVAL"


def _install_fault(spec: str) -> None:
    kind, rank, step = spec.split(":")
    forward = loop.Trainer._forward

    def faulty(self, sample, target, train=False):
        if train and self.ranks.rank == int(rank) and self.state.step + 1 == int(step):
            if kind == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            if kind == "stall":
                time.sleep(3600)
            raise RuntimeError(f"injected fault in rank {rank} at step {step}")
        return forward(self, sample, target, train)

    loop.Trainer._forward = faulty


def with_encoder_eval(train_mode):
    """``Trainer._train_mode`` that also puts the ResNet in eval mode (its batch norm on running statistics)."""

    def train_mode_encoder_eval(self):
        train_mode(self)
        self.model._feature_extractor.eval()

    return train_mode_encoder_eval


if __name__ == "__main__":
    launch.WORKER_MODULE = "helpers.ddp_faults"
    if os.environ.get(FAULT) and "RANK" in os.environ:
        _install_fault(os.environ[FAULT])
    if os.environ.get(ENCODER_EVAL):
        loop.Trainer._train_mode = with_encoder_eval(loop.Trainer._train_mode)
    sys.exit(main(sys.argv[1:]))
