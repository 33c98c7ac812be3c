"""Moving stage: the composed stage and each option on an exact scene."""

import numpy as np
import pytest
from helpers.mask_scenes import BACK_Z, OBJECT_Z, H, W, scene

from datagen.config import load_pipeline_config
from datagen.stages.depth_classical import classical_depth
from datagen.stages.moving import moving_evidence
from datagen.stages.moving_depth_criterion import inverse_depth_difference
from datagen.stages.moving_errors import texture_mask
from datagen.stages.perceptual import SSIMPerceptual
from datagen.stages.types import DepthMaps


@pytest.fixture(scope="module")
def cfg():
    return load_pipeline_config(
        None, ["depth.backend=classical", "depth.classical.aggregation_window=5", "perceptual.backend=ssim"]
    )


@pytest.fixture(scope="module")
def ssim(cfg):
    c = cfg.perceptual.ssim
    return SSIMPerceptual(stereo_threshold=c.stereo_threshold, temporal_threshold=c.temporal_threshold)


def test_moving_box_is_moving_static_wall_is_not(cfg, ssim):
    views, gt = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    ev = moving_evidence(views, depth, ssim, cfg.moving)
    for name in ("stereo_error", "temporal_error", "depth_ratio"):
        assert getattr(ev, name).shape == (H, W) and getattr(ev, name).dtype == np.float32
    box = (np.abs(gt - OBJECT_Z) < 0.01) & ev.evidence
    wall = (np.abs(gt - BACK_Z) < 0.01) & ev.evidence
    assert ev.moving[box].mean() > 0.5
    assert ev.moving[wall].mean() < 0.1
    # Evidence needs valid criteria; moving pixels are a subset of it.
    assert not (ev.moving & ~ev.evidence).any()
    n_valid = ev.stereo_valid.astype(int) + ev.temporal_valid + ev.ratio_valid
    assert np.array_equal(ev.evidence, n_valid >= cfg.moving.min_valid_criteria)


def test_invalid_depth_gives_no_evidence(cfg, ssim):
    views, _ = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    blind = DepthMaps(depth.temporal, np.zeros_like(depth.temporal_valid), depth.static, depth.static_valid)
    ev = moving_evidence(views, blind, ssim, cfg.moving)
    assert not ev.stereo_valid.any() and not ev.ratio_valid.any()
    assert not ev.evidence.any() and not ev.moving.any()


def test_min_reduction_is_at_most_the_mean(cfg, ssim):
    views, _ = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    mean = moving_evidence(views, depth, ssim, cfg.moving)
    low = moving_evidence(views, depth, ssim, load_pipeline_config(None, ["moving.temporal_reduction=min"]).moving)
    both = mean.temporal_valid & low.temporal_valid
    assert (low.temporal_error[both] <= mean.temporal_error[both] + 1e-6).all()


def test_occlusion_option_removes_evidence_of_hidden_points(cfg, ssim):
    views, _ = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    wall = np.full_like(depth.static, 2.0)
    near = DepthMaps(wall, np.ones_like(depth.static_valid), wall, np.ones_like(depth.static_valid))
    opt = load_pipeline_config(None, ["moving.occlusion=static_depth"]).moving
    ev = moving_evidence(views, depth, ssim, opt, {0: near, 2: near})
    base = moving_evidence(views, depth, ssim, cfg.moving)
    assert ev.temporal_valid.sum() < 0.1 * base.temporal_valid.sum()
    # Where no temporal frame sees the point, D_t is an occluder's depth: e1 and e3 go too.
    assert not (ev.stereo_valid & ~ev.temporal_valid).any() and not (ev.ratio_valid & ~ev.temporal_valid).any()
    assert np.array_equal(ev.stereo_valid, base.stereo_valid & ev.temporal_valid)
    # Unknown neighbours hide nothing.
    same = moving_evidence(views, depth, ssim, opt, {})
    assert np.array_equal(same.temporal_valid, base.temporal_valid)


def test_texture_gate_and_inverse_depth_test(cfg, ssim):
    views, gt = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    plain = views.keyframe.copy()
    plain[:, : W // 2] = 128  # a uniform left half
    flat = texture_mask(plain, 0.01)
    assert not flat[:, 2 : W // 2 - 2].any() and flat[:, W // 2 + 2 :].mean() > 0.8
    gated = moving_evidence(views, depth, ssim, load_pipeline_config(None, ["moving.min_texture=0.5"]).moving)
    assert not gated.stereo_valid.any() and not gated.temporal_valid.any()
    inv = load_pipeline_config(
        None, ["moving.depth_test=inverse_difference", "moving.inverse_depth_threshold=0.02"]
    ).moving
    ev = moving_evidence(views, depth, ssim, inv)
    difference, valid = inverse_depth_difference(depth)
    box = (np.abs(gt - OBJECT_Z) < 0.01) & valid
    assert np.median(difference[box]) > 0.02 > np.median(difference[(np.abs(gt - BACK_Z) < 0.01) & valid])
    assert ev.moving[box & ev.evidence].mean() > 0.5


def test_instance_pooling_gives_each_instance_one_decision(cfg, ssim):
    from datagen.stages.types import Instances

    views, gt = scene(object_shift=0.4)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    box = np.abs(gt - OBJECT_Z) < 0.01
    wall_patch = np.zeros_like(box)
    wall_patch[5:25, 150:185] = True
    inst = Instances(np.stack([box, wall_patch]), ("car", "car"), np.ones(2, np.float32), np.array([1001, 1002]))
    pooled = load_pipeline_config(None, ["moving.pooling=instance"]).moving
    ev = moving_evidence(views, depth, ssim, pooled, instances=inst)
    assert ev.moving[box].all() and not ev.moving[wall_patch].any()
    assert ev.evidence[box].all() and ev.evidence[wall_patch].all()
    outside = ~(box | wall_patch)
    base = moving_evidence(views, depth, ssim, cfg.moving)
    assert np.array_equal(ev.moving[outside], base.moving[outside])
    with pytest.raises(ValueError, match="no instances"):
        moving_evidence(views, depth, ssim, pooled)
