"""Training checkpoints: official format, loading through monorec.checkpoints, exact resume."""

from __future__ import annotations

import csv

import pytest
import torch
from helpers.train_fakes import stage_config

import monorec.checkpoints as checkpoints
from monorec.model import MonoRecModel, model_from_checkpoint
from monorec.training.checkpointing import CheckpointError
from monorec.training.run import TrainError, build_model, train
from monorec.training.schedule import build_optimizer

pytestmark = pytest.mark.usefixtures("one_thread")
QUIET = dict(log=lambda _: None)
# Two epochs of two steps with colour jitter and flips: every generator matters.
RUN = ("trainer.epochs=2", "trainer.steps_per_epoch=2", "trainer.monitor=loss", "optimizer.lr=0.001")


def rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def uninterrupted(one_thread, plain_shards, tmp_path_factory):
    out = tmp_path_factory.mktemp("uninterrupted")
    result = train(stage_config("depth_bootstrap", *RUN), out, shards=plain_shards, val_shards=plain_shards, **QUIET)
    return out, result


def test_checkpoint_is_in_the_official_format(uninterrupted):
    out, result = uninterrupted
    ckpt = checkpoints.load_checkpoint(result.last)  # weights_only: tensors and plain data only
    assert {"arch", "epoch", "state_dict", "optimizer", "monitor_best", "config"} <= set(ckpt)
    assert ckpt["arch"] == "MonoRecModel" and ckpt["epoch"] == 2
    config = ckpt["config"]
    assert config["optimizer"]["type"] == "Adam" and config["optimizer"]["args"]["amsgrad"] is True
    assert config["arch"] == {"type": "MonoRecModel", "args": config["arch"]["args"]}
    assert config["arch"]["args"]["pretrain_mode"] == 1
    assert config["lr_scheduler"] == {"type": "StepLR", "args": {"step_size": 65, "gamma": 0.1}}
    assert config["trainer"]["monitor"] == "min loss"
    assert (out / "model_best.pth").is_file() and (out / "checkpoint-epoch1.pth").is_file()


def test_checkpoint_loads_into_monorec_model(uninterrupted, plain_shards):
    _, result = uninterrupted
    from monorec.data import ShardDataset

    sample, _ = ShardDataset(plain_shards, return_mvobj_mask=False)[0]
    batch = {k: ([x[None] for x in v] if isinstance(v, list) else v[None]) for k, v in sample.items()}
    rebuilt = model_from_checkpoint(result.last).eval()  # strict, from config["arch"]
    official = MonoRecModel(
        pretrain_mode=1, checkpoint_location=str(result.last)
    ).eval()  # the official constructor path
    with torch.no_grad():
        assert torch.equal(rebuilt(batch)["result"], official(batch)["result"])
    # The optimizer state loads into an Adam over the trainable parameters (the official resume).
    optimizer = build_optimizer(official, stage_config("depth_bootstrap").optimizer)
    optimizer.load_state_dict(checkpoints.load_checkpoint(result.last)["optimizer"])


def test_resume_gives_the_same_losses(uninterrupted, plain_shards, tmp_path):
    out, _ = uninterrupted
    cfg = stage_config("depth_bootstrap", *RUN)
    capped = train(
        stage_config("depth_bootstrap", *RUN, "trainer.max_steps=3"),
        tmp_path,
        shards=plain_shards,
        val_shards=plain_shards,
        **QUIET,
    )
    assert capped.last.name == "checkpoint-step3.pth" and capped.state.batch_in_epoch == 1
    resumed = train(cfg, tmp_path, shards=plain_shards, val_shards=plain_shards, resume=capped.last, **QUIET)
    assert resumed.state.step == 4 and resumed.state.epoch == 2
    assert rows(tmp_path / "steps.csv") == rows(out / "steps.csv")
    timing = ("seconds", "samples_per_s")
    strip = lambda rs: [{k: v for k, v in r.items() if k not in timing} for r in rs]
    assert strip(rows(tmp_path / "metrics.csv")) == strip(rows(out / "metrics.csv"))
    # Resuming at the epoch boundary also continues exactly (the second epoch again).
    again = tmp_path / "again"
    train(cfg, again, shards=plain_shards, val_shards=plain_shards, resume=tmp_path / "checkpoint-epoch1.pth", **QUIET)
    assert [r["loss"] for r in rows(again / "steps.csv")] == [r["loss"] for r in rows(out / "steps.csv")][2:]
    final = checkpoints.load_checkpoint(resumed.last)["state_dict"]
    reference = checkpoints.load_checkpoint(out / "checkpoint-epoch2.pth")["state_dict"]
    assert all(torch.equal(final[k], reference[k]) for k in reference)


def test_resume_with_loader_workers_gives_the_same_losses(uninterrupted, plain_shards, tmp_path):
    """Jitter drawn per sample in 2 workers: a mid-epoch resume matches the in-process uninterrupted run."""
    out, _ = uninterrupted
    workers = "data.num_workers=2"
    capped = train(
        stage_config("depth_bootstrap", *RUN, workers, "trainer.max_steps=3"),
        tmp_path,
        shards=plain_shards,
        val_shards=plain_shards,
        **QUIET,
    )
    cfg = stage_config("depth_bootstrap", *RUN, workers)
    train(cfg, tmp_path, shards=plain_shards, val_shards=plain_shards, resume=capped.last, **QUIET)
    assert rows(tmp_path / "steps.csv") == rows(out / "steps.csv")


def test_init_needs_the_modules_the_stage_starts_from(uninterrupted, mask_shards, tmp_path):
    _, result = uninterrupted  # a depth-bootstrap checkpoint: no MaskModule
    with pytest.raises(CheckpointError, match="no mask module"):
        train(stage_config("mask_refinement"), tmp_path, shards=mask_shards, init=result.last, **QUIET)


def test_resume_refuses_another_stage(uninterrupted, mask_shards, tmp_path):
    _, result = uninterrupted
    with pytest.raises(CheckpointError, match="written by stage depth_bootstrap"):
        train(stage_config("mask_bootstrap"), tmp_path, shards=mask_shards, resume=result.last, **QUIET)


def test_mask_stage_needs_moving_pixels(plain_shards, tmp_path):
    from monorec.data import ShardError

    with pytest.raises(ShardError, match="without masks"):
        train(stage_config("mask_bootstrap"), tmp_path, shards=plain_shards, **QUIET)


def test_monitor_must_exist_for_the_stage(mask_shards, tmp_path):
    with pytest.raises(TrainError, match="does not produce it"):
        train(stage_config("mask_bootstrap", "trainer.monitor=abs_rel"), tmp_path, shards=mask_shards, **QUIET)


def test_frozen_modules_are_built_frozen():
    model = build_model(stage_config("depth_refinement"))
    assert not any(p.requires_grad for p in model.att_module.parameters())
    assert all(p.requires_grad for p in model.depth_module.parameters())
    assert not any(p.requires_grad for p in model._feature_extractor.parameters())
