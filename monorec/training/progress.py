"""Training progress: the shared bar (:mod:`base.progress`) with the loss and samples/s."""

from __future__ import annotations

from typing import Optional

from base import Progress


class EpochProgress(Progress):
    """Progress of one epoch, in steps, with the latest loss and the throughput.

    ``epoch 3/70     [#####-----] 12/30  loss 0.4123  5.10 samples/s  ETA 6s``

    Args:
        label: e.g. ``"epoch 3/70"``.
        total: steps in the epoch.
        **options: those of :class:`base.progress.Progress`; ``done`` is
            the steps already done (a resumed epoch), and the ETA goes by the
            steps of this session only, which started further on.
    """

    label_width = 14  # room for "epoch 100/100": longer than a task name
    bar_width = 20  # narrower than the default: the loss and samples/s need the room

    def __init__(self, label: str, total: int, **options):
        super().__init__(label, total, **options)
        self.samples = 0
        self.loss: Optional[float] = None

    def step(self, steps: int, samples: int, loss: float) -> None:
        """Count ``steps`` more steps of ``samples`` samples; ``loss`` is the latest step's."""
        self.samples += samples
        self.loss = loss
        self.advance(steps)

    def stats(self, elapsed: float) -> str:
        """``loss 0.4123  5.10 samples/s`` (``loss -`` before the first step)."""
        loss = f"loss {self.loss:.4f}" if self.loss is not None else "loss -"
        return f"{loss}  {self.samples / elapsed:.2f} samples/s"
