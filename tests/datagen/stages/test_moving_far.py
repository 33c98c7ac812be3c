"""Far evidence: per-instance depth sweeps over t-k .. t+k decide far instances (exact ray-cast scenes)."""

import numpy as np
import pytest
from helpers.box_scenes import H, W, render_box_scene
from helpers.monorec_scenes import Plane

from datagen.config import load_pipeline_config
from datagen.stages.moving_far import FarViews, best_inverse_depth, far_decisions, far_evidence, sweep
from datagen.stages.types import Instances

BOX_Z = 30.0  # metres: 0.5 px of static motion per frame where the box is, 2.5 px of stereo disparity
K = 6  # frames t-6 .. t+6
RANGE = (0.0025, 0.33)
SWEEP = dict(inverse_depth_range=RANGE, steps=64, min_margin=0.1, min_pixels=10, max_pixels=128, min_width=4.0)


def far_scene(box_speed: float):
    """A textured box face 3 m right of the camera's path at BOX_Z (moving towards the camera at
    ``box_speed`` m/frame) before a far textured wall; the camera drives forward 1 m/frame."""

    def planes(frame: int):
        box = Plane(BOX_Z - box_speed * frame, seed=2, x_range=(2.0, 5.0), y_range=(-1.0, 1.0))
        return [Plane(200.0, seed=1), box]

    return render_box_scene(planes, BOX_Z, K)


@pytest.fixture(scope="module")
def static_scene():
    return far_scene(0.0)


@pytest.fixture(scope="module")
def oncoming_scene():
    return far_scene(1.0)


def test_best_inverse_depth_parabola_and_margin():
    q = np.linspace(0.0, 1.0, 11)
    cost = (q - 0.43) ** 2 + 1.0
    best, i = best_inverse_depth(cost, q, 0.0)
    assert i == 4 and best == pytest.approx(0.43, abs=1e-6)
    # A flat sweep has no clear minimum.
    assert np.isnan(best_inverse_depth(np.full(11, 2.0), q, 0.1)[0])
    assert np.isnan(best_inverse_depth(np.full(11, np.nan), q, 0.1)[0])


def test_static_far_box_agrees_both_ways(static_scene):
    views, far, instances = static_scene
    ev = far_evidence(views, far, instances, min_flow=2.0, threshold=1.25, **SWEEP)
    assert ev.selected.tolist() == [True] and ev.decided.tolist() == [True] and ev.moving.tolist() == [False]
    assert ev.near_flow[0] < 2.0 <= ev.far_flow[0]
    # Both sweeps find the box: 1/30 m.
    assert ev.stereo[0] == pytest.approx(1 / BOX_Z, abs=0.003)
    assert ev.temporal[0] == pytest.approx(1 / BOX_Z, abs=0.002)


def test_oncoming_far_box_is_moving(oncoming_scene):
    views, far, instances = oncoming_scene
    ev = far_evidence(views, far, instances, min_flow=2.0, threshold=1.25, **SWEEP)
    assert ev.decided.tolist() == [True] and ev.moving.tolist() == [True]
    # Closing at 2 m/frame looks like a static box at half the distance.
    assert ev.stereo[0] == pytest.approx(1 / BOX_Z, abs=0.003)
    assert ev.temporal[0] == pytest.approx(2 / BOX_Z, abs=0.006)


def test_only_small_motion_is_selected_and_enough_frames_are_needed(static_scene):
    views, far, instances = static_scene
    # A low flow limit: the per-pixel rule resolves it, nothing selected.
    ev = far_evidence(views, far, instances, min_flow=0.2, threshold=1.25, **SWEEP)
    assert not ev.selected.any() and np.isnan(ev.temporal[0])
    # Without the far frames the motion stays too small: selected but undecided.
    ev = far_evidence(views, FarViews(), instances, min_flow=2.0, threshold=1.25, **SWEEP)
    assert ev.selected.tolist() == [True] and not ev.decided.any()


def test_far_decisions_replace_the_pooled_vote_of_selected_instances(oncoming_scene):
    views, far, instances = oncoming_scene
    ev = far_evidence(views, far, instances, min_flow=2.0, threshold=1.25, **SWEEP)
    moving, evidence = np.zeros((H, W), bool), np.zeros((H, W), bool)
    moving[0, 0] = evidence[0, 0] = True  # outside the instance: kept
    m, e = far_decisions(moving, evidence, instances, ev)
    assert m[instances.masks[0]].all() and e[instances.masks[0]].all() and m[0, 0] and e[0, 0]


def test_stereo_sweep_at_the_end_of_the_range_is_not_valid(static_scene):
    views, _, instances = static_scene
    ys, xs = np.nonzero(instances.masks[0])
    from datagen.stages.moving_far import relative, sampled_frames

    key = sampled_frames([views.keyframe])[:, :1]
    # The keyframe against itself: no parallax, the best hypothesis is the far end of the range.
    same = sampled_frames([views.keyframe])
    t = relative(views.stereo_pose, views.pose)[None]
    t[0, 0, 3] = 0.0
    assert np.isnan(sweep(key, same, t, xs, ys, views.intrinsics, RANGE, 32, 0.0, ends_valid=False))
    assert sweep(key, same, t, xs, ys, views.intrinsics, RANGE, 32, 0.0) == pytest.approx(RANGE[0], abs=1e-3)


def test_moving_stage_with_far_frames(oncoming_scene):
    from datagen.stages.depth_classical import classical_depth
    from datagen.stages.moving import moving_evidence
    from datagen.stages.perceptual import SSIMPerceptual

    views, far, instances = oncoming_scene
    sets = ["depth.backend=classical", "depth.classical.aggregation_window=5", "moving.pooling=instance"]
    cfg = load_pipeline_config(None, sets)
    depth = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    ssim = SSIMPerceptual(stereo_threshold=0.1, temporal_threshold=0.12)
    off = moving_evidence(views, depth, ssim, cfg.moving, instances=instances)
    on_cfg = load_pipeline_config(None, [*sets, f"moving.far_frames={K}", "moving.far_min_flow=2"]).moving
    on = moving_evidence(views, depth, ssim, on_cfg, instances=instances, far=far, inverse_depth_range=RANGE)
    box = instances.masks[0]
    assert on.moving[box].all() and on.evidence[box].all()
    assert np.array_equal(on.moving[~box], off.moving[~box]) and np.array_equal(on.stereo_error, off.stereo_error)
    with pytest.raises(ValueError, match="inverse-depth range"):
        moving_evidence(views, depth, ssim, on_cfg, instances=instances, far=far)


def test_slivers_are_not_swept(static_scene):
    from datagen.stages.moving_far import row_width

    views, far, instances = static_scene
    sliver = np.zeros_like(instances.masks)
    ys, xs = np.nonzero(instances.masks[0])
    sliver[0, ys.min() : ys.max() + 1, xs.min() : xs.min() + 4] = True  # 4 px wide, 2 after erosion
    thin = Instances(sliver, ("car",), np.ones(1, np.float32), np.array([1001]))
    assert row_width(sliver[0]) == 4.0 and row_width(np.zeros((3, 3), bool)) == 0.0
    ev = far_evidence(views, far, thin, min_flow=2.0, threshold=1.25, **SWEEP)
    assert np.isnan(ev.stereo[0]) and not ev.selected.any()
