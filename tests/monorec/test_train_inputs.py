"""What ``monorec train`` accepts as input and how it fails: targets, shard checks, ignore masks, full disks."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import train_fakes
from helpers.shard_fakes import fake_dataset, record_masks, write_depth
from helpers.train_fakes import CONFIGS, SMOKE, stage_config

from base.files import TEMP_FILE
from datagen.config import load_pipeline_config
from datagen.out import mask_files, names
from datagen.shards import build_shards
from monorec import data as contract
from monorec.cli import main
from monorec.data import ShardDataset, ShardError, default_loader_workers
from monorec.training import checkpointing
from monorec.training.config import TrainDataConfig
from monorec.training.run import TrainError, open_datasets, train
from monorec.training.stages import STAGES

pytestmark = pytest.mark.usefixtures("one_thread")
ROOT = Path(__file__).resolve().parents[2]
STEP = ("trainer.max_steps=1", "trainer.steps_per_epoch=1", "trainer.monitor=loss")


def _sets(*items: str) -> list[str]:
    return [x for item in items for x in ("--set", item)]


def _temp_files(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if TEMP_FILE.match(p.name)]


# ------------------------------------------------------------------ targets


def test_sparse_target_without_any_dvso_is_refused(tmp_path):
    root = fake_dataset(tmp_path, range(5))
    write_depth(root, "00", range(5), folder="image_depth_annotated")  # LiDAR only
    build_shards(root, ["00"], load_pipeline_config(None, ["data.target_size=[32,64]"]), tmp_path / "s", None)
    spec = STAGES["depth_bootstrap"]
    with pytest.warns(UserWarning, match="no DVSO depth"), pytest.raises(TrainError, match="no DVSO sparse depth"):
        open_datasets(stage_config("depth_bootstrap"), spec, tmp_path / "s", None)
    train_set, _, _ = open_datasets(stage_config("depth_bootstrap", "data.target=gt"), spec, tmp_path / "s", None)
    assert train_set.images == "uint8" and (train_set[0][1] > 0).any()  # LiDAR only when asked for


# -------------------------------------------------------------- shard checks


def test_shards_that_do_not_match_their_manifest_are_refused(plain_shards, tmp_path, capsys):
    shards = tmp_path / "shards"
    shutil.copytree(plain_shards, shards)
    with open(shards / "shard-00000.h5", "ab") as f:
        f.write(b"\0")  # one byte more than the manifest records
    cfg = stage_config("depth_bootstrap", *STEP)
    with pytest.raises(ShardError, match="shard-00000.h5 has .* bytes, the manifest says"):
        train(cfg, tmp_path / "run", shards=shards)
    argv = ["train", "--config", str(CONFIGS / "train" / "depth_bootstrap.yaml"), "--shards", str(shards)]
    argv += ["--out", str(tmp_path / "run"), *_sets(*SMOKE, *STEP)]
    assert main(argv) == 2 and "do not match the manifest" in capsys.readouterr().err
    assert main([*argv, "--no-verify"]) == 0  # HDF5 reads past the extra byte; the run goes on


def test_default_loader_workers_are_the_cpus_at_most_four():
    assert TrainDataConfig().num_workers is None
    assert default_loader_workers() == min(4, len(os.sched_getaffinity(0)))
    assert default_loader_workers(limit=1) == 1


# ----------------------------------------------------------------- ignore


@pytest.fixture(scope="module")
def ignore_shards(synth_dataset, tmp_path_factory) -> Path:
    """The synthetic masks plus an ignore mask (a block of undecided pixels) per frame, packed into shards."""
    root = tmp_path_factory.mktemp("ignore_shards")
    masks = train_fakes.gt_masks(synth_dataset, root / "masks")
    for frame in mask_files.list_masks(masks, "00"):
        ignore = np.zeros(train_fakes.SIZE, bool)
        ignore[8:24, 40 + 4 * frame : 72 + 4 * frame] = True
        path = names.ignore_path(masks, "00", frame)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, ignore)
        record_masks(masks, {("export", "00", frame): [names.mask_path(masks, "00", frame), path]})  # one frame's
    return train_fakes.build_shards(synth_dataset, root / "shards", masks)


def test_shards_carry_the_ignore_mask_and_a_mask_bootstrap_step_runs(ignore_shards, tmp_path):
    manifest = contract.load_manifest(ignore_shards)
    assert contract.MVOBJ_IGNORE in manifest["layout"]["datasets"] and manifest["layout"]["ignore"]
    sample, _ = ShardDataset(ignore_shards)[0]
    assert sample["mvobj_ignore"].shape == (1, *train_fakes.SIZE) and sample["mvobj_ignore"].sum() == 16 * 32
    cfg = stage_config("mask_bootstrap", *STEP, "loss.ignore_undecided=true")
    result = train(cfg, tmp_path / "run", shards=ignore_shards, log=lambda _: None)
    assert result.state.step == 1 and np.isfinite(result.epochs[0]["train_loss"])


def test_ignore_undecided_needs_shards_with_the_ignore_mask(mask_shards, tmp_path):
    cfg = stage_config("mask_bootstrap", *STEP, "loss.ignore_undecided=true")
    with pytest.raises(TrainError, match="needs shards with mvobj_ignore"):
        train(cfg, tmp_path / "run", shards=mask_shards)


# -------------------------------------------------------------- full disks


def test_injected_enospc_in_a_checkpoint_names_the_file_and_leaves_no_temp(tmp_path, monkeypatch):
    model = torch.nn.Linear(4, 4)
    optimizer = torch.optim.Adam(model.parameters())

    def full_disk(obj, f, *args, **kwargs):
        f.write(b"x" * 1000)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(torch, "save", full_disk)
    target = tmp_path / "checkpoint-epoch1.pth"
    with pytest.raises(OSError) as err:
        checkpointing.save(target, model, optimizer, epoch=1, monitor_best=0.0, config={}, extra={})
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []


def test_full_disk_in_monorec_train_exits_1_naming_path_and_errno(mask_shards, tmp_path):
    """A 5 MB tmpfs as the run folder: the first checkpoint (tens of MB) does not fit."""
    out = tmp_path / "tmpfs"
    out.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=5m", "tmpfs", str(out)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(
            f"cannot mount a tmpfs here ({mounted.stderr.decode().strip()}); the injected-ENOSPC test covers it"
        )
    try:
        config = str(CONFIGS / "train" / "depth_bootstrap.yaml")
        argv = ["train", "--config", config, "--shards", str(mask_shards), "--out", str(out / "run")]
        code = "import sys; from monorec.cli import main; sys.exit(main(sys.argv[1:]))"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]), "OMP_NUM_THREADS": "1"}
        run = subprocess.run(
            [sys.executable, "-c", code, *argv, *_sets(*SMOKE, *STEP)], capture_output=True, text=True, env=env
        )
        assert run.returncode == 1, run.stderr
        assert "Traceback" not in run.stderr
        assert f"{out / 'run' / 'checkpoint-epoch1.pth'}: No space left on device (errno 28, ENOSPC)" in run.stderr
        assert _temp_files(out) == []
    finally:
        subprocess.run(["umount", str(out)], check=False)
