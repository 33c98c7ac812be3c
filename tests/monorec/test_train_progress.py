"""Epoch progress: the shared bar with the loss and samples/s, a resumed epoch's ETA."""

from __future__ import annotations

import io

from monorec.training.progress import EpochProgress


def test_line_has_loss_samples_per_s_and_eta(clock):
    p = EpochProgress("epoch 3/70", 4, stream=io.StringIO())
    assert p.line() == "epoch 3/70     [--------------------] 0/4  loss -  0.00 samples/s  ETA ?"
    clock.now += 2.0
    p.step(1, 8, 0.41234)
    assert p.line() == "epoch 3/70     [#####---------------] 1/4  loss 0.4123  4.00 samples/s  ETA 6s"


def test_resumed_epoch_counts_on_and_eta_goes_by_this_session(clock):
    stream = io.StringIO()  # not a TTY: the last step is logged at once
    p = EpochProgress("epoch 1/2", 20, done=17, stream=stream)
    assert p.line().endswith("17/20  loss -  0.00 samples/s  ETA ?")
    clock.now += 3.0
    p.step(1, 4, 1.0)
    # 1 step of this session in 3 s, 2 left: 6 s (not 20 steps' worth of time).
    assert p.line().endswith("18/20  loss 1.0000  1.33 samples/s  ETA 6s")
    clock.now += 3.0
    p.step(2, 8, 0.5)
    p.close()
    assert stream.getvalue() == "epoch 1/2      [####################] 20/20  loss 0.5000  2.00 samples/s  6.0s\n"
