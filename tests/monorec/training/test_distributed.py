"""Training on several processes: the rank split, DDP gradients, torchrun launches (2 gloo ranks on the CPU).

The end-to-end tests start real torchrun launches (``monorec train --nproc 2``
and two ``--nnodes 2`` launches on 127.0.0.1) through
:mod:`helpers.ddp_faults`, which is ``monorec`` plus fault switches.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from helpers import ddp_faults, ddp_grads
from helpers.train_fakes import CONFIGS, SMOKE, stage_config

from monorec.cli import build_parser, main
from monorec.cli.train import worker_argv
from monorec.model import MonoRecModel, model_from_checkpoint
from monorec.training import loop
from monorec.training.launch import Launch
from monorec.training.run import TrainError, check_global_batch, train
from monorec.training.sampling import epoch_batches, rank_batches, step_seed, validation_batches

ROOT = Path(__file__).resolve().parents[3]
LAUNCH_TIMEOUT_S = 600  # a launch that takes longer hangs (the runs take seconds to a minute)
# Two epochs of three steps of a global batch of 4, flips and colour jitter on, validated every epoch.
RESUME_RUN = ("trainer.epochs=2", "trainer.steps_per_epoch=3", "trainer.monitor=loss", "optimizer.lr=0.001")
# Three steps without random flips (the jitter is the same for any number of ranks).
WEIGHTS_RUN = ("trainer.epochs=1", "trainer.steps_per_epoch=3", "trainer.monitor=loss", "optimizer.lr=0.001")
TIMING = ("seconds", "samples_per_s")


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def train_argv(out: Path, shards: Path, *overrides: str, val_shards: Path | None = None) -> list[str]:
    """``monorec train`` arguments of a depth-bootstrap smoke run with a global batch of 4."""
    sets = [*SMOKE, "init_from=null", "data.batch_size=4", "trainer.collective_timeout_s=120", *overrides]
    argv = ["train", "--config", str(CONFIGS / "train" / "depth_bootstrap.yaml"), "--shards", str(shards)]
    argv += ["--out", str(out), "--no-verify", *(a for s in sets for a in ("--set", s))]
    return argv + (["--val-shards", str(val_shards)] if val_shards else [])


def start(argv: list[str], **switches: str) -> subprocess.Popen:
    """``python -m helpers.ddp_faults <argv>`` in its own session, one torch thread per rank."""
    path = os.pathsep.join([str(ROOT), str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1", **switches}
    command = [sys.executable, "-m", "helpers.ddp_faults", *argv]
    return subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, start_new_session=True
    )


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    """``(exit code, output)``; a launch past LAUNCH_TIMEOUT_S is killed and fails the test (a hang)."""
    try:
        output, _ = proc.communicate(timeout=LAUNCH_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        pytest.fail(f"the launch hung (killed after {LAUNCH_TIMEOUT_S} s):\n{output[-3000:]}")
    return proc.returncode, output


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def distance(a: dict, b: dict) -> float:
    """Euclidean distance between the DepthModules' weights (the trained module)."""
    return math.sqrt(sum(float((a[k].double() - b[k].double()).square().sum()) for k in a if "depth_module" in k))


# ------------------------------------------------------------------ the rank split


@pytest.mark.parametrize("samples, batch, steps", [(10, 4, None), (9, 4, None), (13, 4, None), (6, 4, 5), (8, 8, 2)])
def test_ranks_share_every_global_batch(samples, batch, steps):
    batches = epoch_batches(samples, batch, steps, seed=3, epoch=2)
    for world in (w for w in (1, 2, 4) if batch % w == 0):
        shares = [rank_batches(batches, rank, world) for rank in range(world)]
        counts = {len(s) for s in shares}
        assert len(counts) == 1  # the same steps on every rank
        kept = [b for b in batches if len(b) >= world]  # a last batch smaller than the ranks is dropped
        assert counts == {len(kept)}
        for step, batch_ in enumerate(kept):
            parts = [s[step] for s in shares]
            assert len({len(p) for p in parts}) == 1  # equal shares
            assert sum(parts, []) == batch_[: len(batch_) // world * world]  # in rank order: the global batch
        if world == 1:
            assert shares[0] == batches


def test_global_order_does_not_depend_on_the_ranks():
    batches = epoch_batches(24, 8, None, seed=5, epoch=1)
    for world in (1, 2, 4, 8):
        joined = [sum((rank_batches(batches, r, world)[i] for r in range(world)), []) for i in range(3)]
        assert joined == batches


def test_each_rank_and_step_has_its_own_seed():
    seeds = {step_seed(0, epoch, step, rank) for epoch in (1, 2) for step in range(4) for rank in range(4)}
    assert len(seeds) == 32
    assert step_seed(7, 2, 3, 1) == step_seed(7, 2, 3, 1)


def test_validation_batches_are_one_process_batches_dealt_out():
    one = validation_batches(11, 4)
    assert one == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10]]
    dealt = [validation_batches(11, 4, rank, 2) for rank in range(2)]
    assert dealt == [[one[0], one[2]], [one[1]]]
    assert validation_batches(3, 4, 1, 2) == []  # a rank may have none


def test_a_global_batch_the_ranks_cannot_share_is_refused(plain_shards, tmp_path, capsys):
    with pytest.raises(TrainError, match="data.batch_size is 6, the global batch of all 4 ranks.*multiple of 4"):
        check_global_batch(6, 4)
    check_global_batch(8, 4)
    argv = train_argv(tmp_path, plain_shards, "data.batch_size=5") + ["--nproc", "2"]
    assert main(argv) == 2  # refused before any rank starts
    assert "e.g. 4 or 6" in capsys.readouterr().err


def test_each_rank_gets_the_command_line_without_the_launcher_options():
    argv = ["train", "--config", "c.yaml", "--out", "o", "--set", "a.b=1", "--set", "c.d=x y", "--no-verify"]
    argv += ["--resume", "r.pth", "--nproc", "2", "--nnodes", "2", "--rdzv-endpoint", "h:1"]
    args = build_parser().parse_args(argv)
    passed = worker_argv(args.parser, args)
    assert "--nproc" not in passed and "--rdzv-endpoint" not in passed
    again = build_parser().parse_args(passed)
    for key, value in vars(args).items():
        if key not in ("nproc", "nnodes", "rdzv_endpoint", "func", "parser"):
            assert getattr(again, key) == value, key
    assert (again.nproc, again.nnodes, again.rdzv_endpoint) == (None, 1, None)


def test_launch_is_torchrun():
    from torch.distributed.run import get_args_parser

    alone = get_args_parser().parse_args(Launch(2).torchrun_args(["train", "--out", "o"]))
    assert alone.standalone and alone.nproc_per_node == "2" and alone.module
    assert (alone.training_script, alone.training_script_args) == ("monorec.cli", ["train", "--out", "o"])
    nodes = get_args_parser().parse_args(Launch(1, 2, "10.0.0.1:29400", "job").torchrun_args(["train"]))
    assert (nodes.rdzv_backend, nodes.rdzv_endpoint, nodes.rdzv_id, nodes.nnodes) == (
        "c10d",
        "10.0.0.1:29400",
        "job",
        "2",
    )


# ------------------------------------------------------------------ DDP gradients


def test_ddp_gradients_are_the_gradients_of_the_mean_loss(mask_shards, tmp_path):
    """2 ranks x 2 samples through DDP = 1 process x 4 samples whose loss is the mean of the halves' losses."""
    args = (2, free_port(), str(mask_shards), str(tmp_path))
    ranks_running = torch.multiprocessing.start_processes(ddp_grads.rank_main, args, nprocs=2, join=False)
    threads = torch.get_num_threads()
    try:
        references = {}
        for stage, dtype in ddp_grads.CASES:  # meanwhile, one process
            model, spec, cfg, sample, target, ratio = ddp_grads.stage_setup(stage, mask_shards, dtype)
            pred = spec.predict(model, sample)  # one forward pass over the 4 samples
            halves = [
                (ddp_grads.take(pred, h), ddp_grads.take(sample, h), target[h]) for h in (slice(0, 2), slice(2, 4))
            ]
            losses = [spec.loss(*half, cfg.loss, ratio)["loss"] for half in halves]
            ((losses[0] + losses[1]) / 2).backward()
            references[stage, dtype] = ddp_grads.gradients(model)
    finally:
        torch.set_num_threads(threads)
    while not ranks_running.join():
        pass
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(2)]
    for (stage, dtype), reference in references.items():
        got = [r[f"{stage} {dtype}"]["ddp"] for r in ranks]
        assert set(got[0]) == set(reference)  # the trainable parameters only
        worst = max(float((got[0][n] - g).norm() / g.norm()) for n, g in reference.items())
        print(f"{stage} {dtype}: largest |DDP - reference| / |reference| over {len(reference)} tensors: {worst:.2e}")
        for name, grad in reference.items():
            assert torch.equal(got[0][name], got[1][name]), name  # every rank steps alike
            assert float((got[0][name] - grad).norm()) <= 1e-5 * float(grad.norm()), name
        own = [r[f"{stage} {dtype}"]["local"] for r in ranks]
        if own[0] is not None:  # the mean of the ranks' own gradients, not one rank's
            assert all(torch.allclose(got[0][n], (own[0][n] + own[1][n]) / 2, rtol=1e-5, atol=1e-12) for n in own[0])
            assert not all(torch.allclose(got[0][n], own[0][n]) for n in own[0])
    for r in ranks:
        assert r["mean"] == {"a": 0.5, "b": 2.0}  # NaN counts on no rank
        assert r["sum"] == ({"only0": 3.0, "only1": 3.0, "x": 2.0}, {"only0": 1, "only1": 1, "x": 2})


# ------------------------------------------------------------------ torchrun launches


@pytest.fixture(scope="module")
def launches(plain_shards, tmp_path_factory):
    """An uninterrupted 2-rank run, one whose rank 1 is SIGKILLed at step 5 (epoch 2) then resumed,
    one whose rank 1 raises at its first step and one whose rank 1 stops answering at step 2 (rank 0
    waits 5 s for it), launched side by side."""
    root = tmp_path_factory.mktemp("launches")
    run = lambda name, **switches: start(
        train_argv(root / name, plain_shards, *RESUME_RUN, val_shards=plain_shards) + ["--nproc", "2"], **switches
    )
    procs = {
        "whole": run("whole"),
        "killed": run("killed", MONOREC_FAULT="kill:1:5"),
        "raised": run("raised", MONOREC_FAULT="raise:1:1"),
        "stalled": start(
            train_argv(root / "stalled", plain_shards, *RESUME_RUN, "trainer.collective_timeout_s=5")
            + ["--nproc", "2"],
            MONOREC_FAULT="stall:1:2",
        ),
    }
    started = time.monotonic()
    done = {name: finish(proc) for name, proc in procs.items()}
    resume = ["--resume", str(root / "killed" / "checkpoint-epoch1.pth")]
    done["resumed"] = finish(
        start(
            train_argv(root / "killed", plain_shards, *RESUME_RUN, val_shards=plain_shards) + ["--nproc", "2", *resume]
        )
    )
    print(f"5 launches of 2 ranks in {time.monotonic() - started:.0f} s")
    return root, done


@pytest.mark.slow
def test_a_run_of_two_ranks_writes_one_run_folder(launches):
    root, done = launches
    code, output = done["whole"]
    assert code == 0, output
    assert "2 ranks (gloo, 2 on this node): global batch 4 (data.batch_size) = 2 x 2 per rank" in output
    assert output.count("epoch 2:") == 1  # rank 0 alone speaks
    steps = rows(root / "whole" / "steps.csv")
    assert [int(r["step"]) for r in steps] == [1, 2, 3, 4, 5, 6]  # rank 0 alone writes
    epochs = rows(root / "whole" / "metrics.csv")
    assert [int(r["epoch"]) for r in epochs] == [1, 2] and all(float(r["val_loss"]) > 0 for r in epochs)


@pytest.mark.slow
def test_a_killed_rank_ends_the_run_and_the_resumed_run_has_the_same_losses(launches):
    root, done = launches
    code, output = done["killed"]
    assert code == 1, output
    assert "error: rank 1 (local rank 1" in output and "was killed by SIGKILL" in output
    code, output = done["resumed"]
    assert code == 0, output
    assert rows(root / "killed" / "steps.csv") == rows(root / "whole" / "steps.csv")  # flips, jitter, per rank
    strip = lambda rs: [{k: v for k, v in r.items() if k not in TIMING} for r in rs]
    assert strip(rows(root / "killed" / "metrics.csv")) == strip(rows(root / "whole" / "metrics.csv"))


@pytest.mark.slow
def test_an_exception_in_one_rank_ends_both(launches):
    _, done = launches
    code, output = done["raised"]
    assert code == 1, output
    assert "RuntimeError: injected fault in rank 1 at step 1" in output  # the rank's traceback
    assert "error: rank 1 (local rank 1" in output and "exited with 1" in output


@pytest.mark.slow
def test_a_rank_that_stops_answering_times_the_others_out(launches):
    _, done = launches
    code, output = done["stalled"]
    assert code == 1, output
    assert "error: rank 0 (local rank 0" in output and "exited with 1" in output  # rank 0 timed out waiting
    assert "timeout" in output.lower() or "timed out" in output.lower(), output[-3000:]


@pytest.mark.slow
def test_a_checkpoint_of_two_ranks_loads_into_one_process(launches, plain_shards, tmp_path, one_thread):
    root, _ = launches
    path = root / "whole" / "checkpoint-epoch2.pth"
    state = weights(path)
    assert set(state) == set(MonoRecModel(pretrain_mode=1).state_dict())  # no module. prefix
    model_from_checkpoint(path)  # strict
    MonoRecModel(pretrain_mode=1, checkpoint_location=str(path))
    messages = []
    cfg = stage_config("depth_bootstrap", *RESUME_RUN, "data.batch_size=4", "trainer.epochs=3", "trainer.max_steps=7")
    result = train(cfg, tmp_path, shards=plain_shards, resume=path, log=messages.append)
    assert result.state.step == 7
    assert any("written by a run of 2 rank(s), this one has 1" in m for m in messages)


@pytest.mark.slow
def test_two_nodes_train_as_one_process_on_the_global_batch(plain_shards, tmp_path, monkeypatch, one_thread):
    """Two --nnodes 2 launches on 127.0.0.1; the ResNet on running statistics, so that only the losses'
    pooling over a batch differs from one process with the same global batch."""
    node = ["--nproc", "1", "--nnodes", "2", "--rdzv-endpoint", f"127.0.0.1:{free_port()}", "--rdzv-id", "test"]
    argv = train_argv(tmp_path / "nodes", plain_shards, *WEIGHTS_RUN, "model.augmentation=none") + node
    nodes = [start(argv, MONOREC_ENCODER_EVAL="1") for _ in range(2)]
    monkeypatch.setattr(loop.Trainer, "_train_mode", ddp_faults.with_encoder_eval(loop.Trainer._train_mode))
    one = {}
    for batch in (4, 2):
        cfg = stage_config("depth_bootstrap", *WEIGHTS_RUN, "model.augmentation=none", f"data.batch_size={batch}")
        one[batch] = weights(train(cfg, tmp_path / f"one{batch}", shards=plain_shards, log=lambda _: None).last)
    for proc in nodes:
        code, output = finish(proc)
        assert code == 0, output
    both = weights(tmp_path / "nodes" / "checkpoint-epoch1.pth")
    same, half = distance(both, one[4]), distance(one[4], one[2])
    print(
        f"weights after 3 steps: 2 nodes vs 1 process, global batch 4: {same:.4f}; 1 process batch 4 vs 2: {half:.4f}"
    )
    assert same < 0.2 * half
