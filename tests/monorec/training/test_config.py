"""The training config schema and the four stage configs (configs/train/<stage>.yaml)."""

from __future__ import annotations

from pathlib import Path

import pytest

from base.config import ConfigError, describe_schema, markdown_reference
from datagen.config import PipelineConfig, load_pipeline_config
from monorec.training.config import TRAIN_STAGES, TrainConfig, load_train_config

ROOT = Path(__file__).resolve().parents[3]
STAGE_FILES = {stage: ROOT / "configs" / "train" / f"{stage}.yaml" for stage in TRAIN_STAGES}


def stage(name: str, *overrides: str) -> TrainConfig:
    return load_train_config(STAGE_FILES[name], overrides)


def test_loss_defaults_are_the_papers():
    w = TrainConfig().loss
    assert (w.ssim_weight, w.sparse_weight, w.smoothness_weight, w.stereo_prior_weight) == (0.85, 4.0, 1e-3, 4.0)
    assert w.automask and w.use_stereo_frame and w.moving_pixel_ratio is None


@pytest.mark.parametrize("name", TRAIN_STAGES)
def test_each_stage_file_names_its_stage(name):
    cfg = stage(name)
    assert cfg.stage == name
    assert cfg.optimizer.type == "Adam" and cfg.optimizer.amsgrad


def test_schedules():
    depth = stage("depth_bootstrap")
    assert (depth.trainer.epochs, depth.optimizer.lr, depth.optimizer.lr_step_epochs, depth.optimizer.lr_decay) == (
        70,
        1e-4,
        65,
        0.1,
    )
    mask = stage("mask_bootstrap")
    assert (mask.trainer.epochs, mask.trainer.steps_per_epoch, mask.optimizer.lr) == (15, 9600, 1e-4)
    mask_ref = stage("mask_refinement")
    assert (mask_ref.trainer.epochs, mask_ref.trainer.steps_per_epoch, mask_ref.optimizer.lr) == (1, 9600, 1e-4)
    depth_ref = stage("depth_refinement")
    assert (depth_ref.trainer.epochs, depth_ref.optimizer.lr, depth_ref.optimizer.lr_step_epochs) == (4, 1e-5, 15)


def test_chain_of_init_checkpoints_and_frozen_modules():
    assert stage("depth_bootstrap").init_from is None
    assert stage("mask_bootstrap").init_from.endswith("depth_bootstrap/model_best.pth")
    assert stage("mask_refinement").init_from.endswith("mask_bootstrap/model_best.pth")
    assert stage("depth_refinement").init_from.endswith("mask_refinement/model_best.pth")
    frozen = {name: stage(name).model.freeze for name in TRAIN_STAGES}
    assert frozen == {
        "depth_bootstrap": (),
        "mask_bootstrap": ("depth",),
        "mask_refinement": ("depth",),
        "depth_refinement": ("mask",),
    }
    assert stage("mask_bootstrap").model.augmentation == "mask" and stage("mask_bootstrap").data.only_moving


def test_max_steps_override():
    assert stage("depth_bootstrap", "trainer.max_steps=5").trainer.max_steps == 5
    with pytest.raises(ConfigError, match="trainer.max_steps: must be >= 1"):
        stage("depth_bootstrap", "trainer.max_steps=0")


def test_stage_rules():
    with pytest.raises(ConfigError, match="cannot be frozen"):
        stage("depth_refinement", "model.freeze=[depth]")
    with pytest.raises(ConfigError, match="only for mask_bootstrap"):
        stage("depth_refinement", "model.augmentation=mask")
    with pytest.raises(ConfigError, match="unknown key 'loss.alpha'"):
        stage("depth_bootstrap", "loss.alpha=4")


def test_pipeline_schema_is_untouched():
    assert "stage" not in {f for f, *_ in describe_schema(PipelineConfig)}
    assert isinstance(load_pipeline_config(), PipelineConfig)


def test_every_training_leaf_is_documented():
    assert not [key for key, _, _, doc in describe_schema(TrainConfig) if not doc]


def test_training_docs_table_is_current():
    text = (ROOT / "docs" / "training.md").read_text()
    table = text.split("<!-- train-schema:start -->\n")[1].split("<!-- train-schema:end -->")[0].strip()
    assert table == markdown_reference(TrainConfig).strip(), "run: python docs/generate_config_tables.py"


@pytest.mark.parametrize("name", TRAIN_STAGES)
def test_the_trained_module_of_each_stage_cannot_be_frozen(name):
    from monorec.training.stages import STAGES

    with pytest.raises(ConfigError, match="cannot be frozen"):
        stage(name, f"model.freeze=[{STAGES[name].trains}]")


def _schedule_table() -> list[dict[str, str]]:
    """The rows of docs/training.md's schedule table (between the schedules markers)."""
    text = (ROOT / "docs" / "training.md").read_text()
    block = text.split("<!-- schedules:start -->")[1].split("<!-- schedules:end -->")[0]
    lines = [line.strip().strip("|").split("|") for line in block.strip().splitlines()]
    header = [c.strip() for c in lines[0]]
    return [dict(zip(header, (c.strip() for c in row))) for row in lines[2:]]


def test_official_and_paper_schedules_match_the_docs_table():
    rows = _schedule_table()
    assert sorted((r["stage"], r["schedule"]) for r in rows) == sorted(
        (s, kind) for s in TRAIN_STAGES for kind in ("official", "paper")
    )
    for r in rows:
        path = ROOT / r["config"].strip("`")
        assert path.parent.name == ("paper" if r["schedule"] == "paper" else "train"), r
        cfg = load_train_config(path)
        t, o = cfg.trainer, cfg.optimizer
        assert cfg.stage == r["stage"], r
        assert t.epochs == int(r["epochs"]), r
        assert t.steps_per_epoch == (None if r["steps per epoch"] == "one pass" else int(r["steps per epoch"])), r
        assert o.lr == pytest.approx(float(r["lr"])), r
        if r["lr step after epoch"] == "-":
            assert o.lr_step_epochs >= t.epochs, r  # no step within the run
        else:
            assert o.lr_step_epochs == int(r["lr step after epoch"]) < t.epochs, r
            assert o.lr * o.lr_decay == pytest.approx(float(r["lr after the step"])), r


def test_paper_schedules_keep_the_official_stage_settings():
    for name in TRAIN_STAGES:
        paper, official = load_train_config(ROOT / "configs" / "train" / "paper" / f"{name}.yaml"), stage(name)
        assert (paper.model, paper.loss, paper.data) == (official.model, official.loss, official.data), name
        if paper.init_from is not None:
            assert paper.init_from.startswith("runs/paper/"), name
