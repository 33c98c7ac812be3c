"""Each stage's optimisation step lowers its loss on a fixed batch; overfitting improves abs_rel."""

from __future__ import annotations

import pytest
import torch
from helpers.train_fakes import stage_config
from torch.utils.data import DataLoader

from monorec.data import ShardDataset
from monorec.evaluation import evaluate_model
from monorec.training.run import build_model, train
from monorec.training.schedule import build_optimizer
from monorec.training.stages import STAGES

STEPS = 4
pytestmark = pytest.mark.usefixtures("one_thread")


def fixed_batch(shards, masks: bool):
    dataset = ShardDataset(shards, return_mvobj_mask=masks)
    return next(iter(DataLoader(dataset, batch_size=2, shuffle=False)))


def fixed_loss(model, spec, sample, target, cfg, ratio) -> float:
    """The loss in training mode (batch statistics, dropout) with the same random draws every time."""
    model.train()
    with torch.no_grad(), torch.random.fork_rng():
        torch.manual_seed(1)
        return float(spec.loss(spec.predict(model, sample), sample, target, cfg.loss, ratio)["loss"])


@pytest.mark.parametrize("stage", ["depth_bootstrap", "mask_bootstrap", "mask_refinement", "depth_refinement"])
def test_stage_step_lowers_its_loss(stage, mask_shards):
    torch.manual_seed(0)
    cfg = stage_config(stage, "model.augmentation=none", "optimizer.lr=0.0001")
    spec = STAGES[stage]
    sample, target = fixed_batch(mask_shards, masks=True)
    ratio = float(sample["mvobj_mask"].mean()) if spec.uses_mask_loss else None
    model = build_model(cfg)
    frozen = {
        name: getattr(model, f"{'att' if name == 'mask' else 'depth'}_module").state_dict() for name in cfg.model.freeze
    }
    frozen = {name: {k: v.clone() for k, v in sd.items()} for name, sd in frozen.items()}
    optimizer = build_optimizer(model, cfg.optimizer)
    before = fixed_loss(model, spec, sample, target, cfg, ratio)
    for _ in range(STEPS):
        model.train()
        optimizer.zero_grad()
        spec.loss(spec.predict(model, sample), sample, target, cfg.loss, ratio)["loss"].backward()
        optimizer.step()
    after = fixed_loss(model, spec, sample, target, cfg, ratio)
    assert after < before
    for name, state in frozen.items():  # the frozen module did not move
        module = getattr(model, f"{'att' if name == 'mask' else 'depth'}_module")
        assert all(torch.equal(state[k], v) for k, v in module.state_dict().items())


def test_overfitting_a_few_samples_improves_abs_rel(plain_shards, tmp_path):
    cfg = stage_config(
        "depth_bootstrap",
        "trainer.epochs=3",
        "trainer.steps_per_epoch=3",
        "trainer.save_period=10",
        "optimizer.lr=0.001",
        "data.color_augmentation=false",
        "trainer.monitor=loss",
        "data.target=gt",
    )
    gt = ShardDataset(plain_shards, return_stereo=False, return_mvobj_mask=False, target="gt")
    torch.manual_seed(0)
    before = evaluate_model(build_model(cfg).eval(), gt).depth["abs_rel"]
    result = train(cfg, tmp_path / "run", shards=plain_shards, log=lambda _: None)
    from monorec.model import model_from_checkpoint

    after = evaluate_model(model_from_checkpoint(result.last).eval(), gt).depth["abs_rel"]
    assert after < 0.5 * before, (before, after)


@pytest.mark.parametrize("stage", ["depth_bootstrap", "depth_refinement"])
def test_stage_prediction_is_the_models_forward_pass(stage, mask_shards):
    torch.manual_seed(0)
    model = build_model(stage_config(stage)).eval()
    sample, _ = fixed_batch(mask_shards, masks=True)
    with torch.no_grad():
        pred, out = STAGES[stage].predict(model, sample), model(sample)
    assert torch.allclose(pred["inverse_depths"][0], out["result"], atol=1e-6)
    if "mask" in pred:
        assert torch.allclose(pred["mask"], out["cv_mask"], atol=1e-6)
