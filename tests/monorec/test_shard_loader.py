"""monorec.shard_loader.ShardLoader: the DataLoader's batches, from reused shared memory, safely."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from helpers import proc_tree
from helpers.shard_fakes import fake_dataset, flip_byte, image_chunk_offset, write_masks
from torch.utils.data import DataLoader

from datagen.config import load_pipeline_config
from datagen.shards import build_shards
from monorec.batch_slots import tensor_leaves
from monorec.data import ShardDataset, ShardError, to_network
from monorec.shard_loader import ShardLoader

pytestmark = pytest.mark.filterwarnings("ignore:.*hold no (DVSO|GT) depth:UserWarning")

FRAMES = range(7)  # samples: keyframes 1..5


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("loader")
    root = fake_dataset(tmp, FRAMES, sparse=(1, 2, 3), gt=(2, 3))
    masks = write_masks(tmp / "masks", "00", FRAMES, moving=(2, 4))
    cfg = load_pipeline_config(None, ["data.target_size=[32,64]", "shards.samples_per_shard=2"])
    build_shards(root, ["00"], cfg, tmp / "shards", masks)
    return tmp / "shards"


def assert_batches_equal(a, b) -> None:
    """Same tree (keys, lists), and every tensor equal in dtype, shape and value."""
    la, lb = list(tensor_leaves(a)), list(tensor_leaves(b))
    assert [p for p, _ in la] == [p for p, _ in lb]
    for (path, x), (_, y) in zip(la, lb):
        assert x.dtype == y.dtype and x.shape == y.shape, path
        assert torch.equal(x, y), path


@pytest.mark.parametrize("images", ["float", "uint8"])
@pytest.mark.parametrize("workers", [0, 2])
def test_batches_equal_the_dataloaders(shards, images, workers):
    ds = ShardDataset(shards, images=images)
    expected = list(DataLoader(ds, batch_size=2, shuffle=False))  # 2, 2, 1 samples
    loader = ShardLoader(ds, batch_size=2, num_workers=workers)
    assert len(loader) == 3
    for _ in range(2):  # the second epoch reuses the slots
        got = list(loader)
        assert len(got) == 3
        for a, b in zip(got, expected):
            assert_batches_equal(a, b)
    loader.close()


def test_shuffled_order_is_the_dataloaders_for_the_same_generator(shards):
    ds = ShardDataset(shards)
    ids = lambda batches: [int(i) for s, _ in batches for i in s["image_id"].flatten()]  # noqa: E731
    ref = ids(DataLoader(ds, batch_size=2, shuffle=True, generator=torch.Generator().manual_seed(4)))
    loader = ShardLoader(ds, batch_size=2, shuffle=True, num_workers=1, generator=torch.Generator().manual_seed(4))
    assert ids(loader) == ref and sorted(ref) == [1, 2, 3, 4, 5]
    loader.close()


def test_batch_sampler_and_drop_last(shards):
    ds = ShardDataset(shards, images="uint8")
    loader = ShardLoader(ds, batch_sampler=[[4, 0], [2]], num_workers=1)
    got = [s["image_id"].flatten().tolist() for s, _ in loader]
    assert got == [[5, 1], [3]]
    assert len(ShardLoader(ds, batch_size=2, drop_last=True)) == 2
    loader.close()


def test_jitter_does_not_depend_on_workers_and_uint8_converts_to_the_float_bits(shards):
    def epoch(images, workers):
        ds = ShardDataset(shards, images=images, color_augmentation=True)
        loader = ShardLoader(ds, batch_size=2, num_workers=workers, generator=torch.Generator().manual_seed(9))
        out = [(to_network(s), t) for s, t in loader]
        loader.close()
        return out

    floats = epoch("float", 0)
    for a, b in zip(floats, epoch("float", 2)):
        assert_batches_equal(a, b)
    for a, b in zip(floats, epoch("uint8", 2)):
        assert_batches_equal(a, b)
    plain = list(ShardLoader(ShardDataset(shards), batch_size=2))
    assert not torch.equal(plain[0][0]["keyframe"], floats[0][0]["keyframe"])  # the jitter did change pixels


def test_in_process_reading_leaves_the_callers_generator_alone(shards):
    torch.manual_seed(1)
    state = torch.get_rng_state()
    ds = ShardDataset(shards, color_augmentation=True)
    list(ShardLoader(ds, batch_size=2, generator=torch.Generator().manual_seed(2)))
    assert torch.equal(torch.get_rng_state(), state)
    list(ShardLoader(ds, batch_size=2))  # without a generator: one draw of the base seed, as a DataLoader's
    after = torch.get_rng_state()
    torch.set_rng_state(state)
    torch.empty((), dtype=torch.int64).random_()
    assert torch.equal(after, torch.get_rng_state())


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_a_kept_batch_is_never_overwritten(shards, method):
    ds = ShardDataset(shards)
    loader = ShardLoader(ds, batch_size=2, num_workers=2, multiprocessing_context=method)
    first = next(iter(loader))
    whole, part = first[0]["keyframe"], first[1][1:]  # the batch, and a view of one of its tensors
    copies = whole.clone(), part.clone()
    for _ in range(3):
        for batch in loader:
            pass
    assert torch.equal(whole, copies[0]) and torch.equal(part, copies[1])
    assert len(loader._slots) <= 2 * 2 + 3  # in flight, held by the caller, being released: bounded
    loader.close()


def test_leaving_an_epoch_early_then_a_full_epoch(shards):
    ds = ShardDataset(shards)
    loader = ShardLoader(ds, batch_size=1, num_workers=2)
    for i, (sample, _) in enumerate(loader):
        if i == 1:
            break
    ids = [int(s["image_id"]) for s, _ in loader]
    assert ids == [1, 2, 3, 4, 5]
    loader.close()


def test_a_damaged_sample_raises_the_datasets_error_naming_the_shard(shards, tmp_path):
    import shutil

    copy = tmp_path / "shards"
    shutil.copytree(shards, copy)
    path = copy / "shard-00001.h5"  # samples: keyframes 3 and 4
    flip_byte(path, image_chunk_offset(path, 1) + 77)
    for workers in (0, 1):
        loader = ShardLoader(ShardDataset(copy), batch_size=1, num_workers=workers)
        with pytest.raises(ShardError, match=r"shard-00001.h5: sample 1 \(sequence 00, frame 4\)"):
            list(loader)
        if workers == 0:  # the failed batch's slot is free again (with workers, batches still in flight hold theirs)
            assert not loader._reserved
        loader.close()


class _DiesOnThird(ShardDataset):
    def read_into(self, item, out):
        if item == 2:
            os._exit(3)
        super().read_into(item, out)


def test_a_worker_that_dies_is_reported(shards):
    loader = ShardLoader(_DiesOnThird(shards), batch_size=1, num_workers=1, multiprocessing_context="fork")
    with pytest.raises(RuntimeError, match="worker 0 .* exited with code 3"):
        list(loader)


def test_bad_arguments(shards):
    ds = ShardDataset(shards)
    with pytest.raises(ValueError, match="num_workers"):
        ShardLoader(ds, num_workers=-1)
    with pytest.raises(ValueError, match="batch_size"):
        ShardLoader(ds, batch_size=0)
    with pytest.raises(ValueError, match="transform"):
        ShardLoader(ShardDataset(shards, transform=lambda s, t: (s, t)))


# ------------------------------------------------------------------ workers that die or hang

ORPHAN_SCRIPT = """
import os, sys, time
from monorec.data import ShardDataset
from monorec.shard_loader import ShardLoader
loader = ShardLoader(ShardDataset(sys.argv[1]), batch_size=1, num_workers=2)
next(iter(loader))
print(" ".join(str(p.pid) for p, _, _ in loader._workers), flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not proc_tree.available(), reason="needs Linux's /proc")
def test_workers_die_within_5_s_of_a_sigkilled_parent(shards):
    repo = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(repo)}
    parent = subprocess.Popen(
        [sys.executable, "-c", ORPHAN_SCRIPT, str(shards)], env=env, stdout=subprocess.PIPE, text=True
    )
    workers: list = []
    try:
        pids = [int(p) for p in parent.stdout.readline().split()]
        workers = [i for i in proc_tree.descendants(parent.pid) if i[0] in pids]
        assert len(workers) == 2
        parent.kill()
        parent.wait()
        assert proc_tree.survivors(workers, 5) == []
    finally:
        parent.kill()
        parent.wait()
        proc_tree.kill_all(workers, signal.SIGKILL)


def test_a_stopped_worker_is_named_and_killed_within_the_timeout(shards):
    loader = ShardLoader(ShardDataset(shards), batch_size=1, num_workers=2, timeout=2)
    batches = iter(loader)  # starts the workers; no batch asked for yet
    stopped = loader._workers[0][0]
    os.kill(stopped.pid, signal.SIGSTOP)
    started = time.monotonic()
    try:
        with pytest.raises(TimeoutError) as err:
            next(batches)
        assert time.monotonic() - started < 2 + 3  # the timeout, and a kill and a join
        assert str(err.value) == (
            f"ShardLoader worker 0 (pid {stopped.pid}) gave no batch within the timeout of 2 s (batch 0 of this "
            "pass): it is stuck or stopped, so it was killed"
        )
        assert not stopped.is_alive() and stopped.exitcode == -signal.SIGKILL
    finally:
        if stopped.is_alive():
            os.kill(stopped.pid, signal.SIGKILL)
        loader.close()
