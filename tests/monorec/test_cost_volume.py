"""Cost volume: depths, shapes, validity, weights, geometry on synthetic scenes, memory."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
from helpers.monorec_scenes import Plane, pose, sample

from monorec.cost_volume import (
    CostVolumeModule,
    PhotometricMeasure,
    compute_cost_volume,
    cost_volume_depths,
    select_frames,
)

DEPTHS = cost_volume_depths()
TRUE_STEP, OBJECT_STEP = 20, 26
POSES = {"key": pose(), "prev": pose(x=-0.8, z=-0.2), "next": pose(x=0.8, z=0.3, yaw=0.01), "stereo": pose(x=0.54)}


def _cv(s, **kwargs):
    return compute_cost_volume(
        s["keyframe"],
        s["keyframe_pose"],
        s["keyframe_intrinsics"],
        s["frames"],
        s["poses"],
        s["intrinsics"],
        DEPTHS,
        **kwargs,
    )


@pytest.fixture(scope="module")
def static_scene():
    background = [Plane(float(DEPTHS[TRUE_STEP]), seed=1)]
    return sample({name: background for name in POSES}, POSES, 64, 128)


@pytest.fixture(scope="module")
def moving_scene():
    """A square at depth step 26 that is static between prev and key, then moves 0.4 m right."""
    background = Plane(float(DEPTHS[TRUE_STEP]), seed=1)
    square = lambda dx: Plane(
        float(DEPTHS[OBJECT_STEP]), seed=2, x_range=(-0.4, 0.4), y_range=(-0.4, 0.4), shift=(dx, 0.0)
    )
    planes = {
        "key": [square(0), background],
        "prev": [square(0), background],
        "next": [square(0.4), background],
        "stereo": [square(0), background],
    }
    return sample(planes, POSES, 64, 128)


def test_depths_are_uniform_in_inverse_depth_farthest_first():
    assert DEPTHS.dtype == torch.float32 and DEPTHS.shape == (32,)
    assert DEPTHS[0].item() == pytest.approx(400.0, rel=1e-5)
    assert DEPTHS[-1].item() == pytest.approx(1 / 0.33, rel=1e-5)
    steps = torch.diff(1 / DEPTHS.double())
    assert torch.allclose(steps, steps.mean().expand_as(steps), rtol=1e-4)
    assert cost_volume_depths((0.5, 0.1), 5).tolist() == pytest.approx([10, 1 / 0.2, 1 / 0.3, 1 / 0.4, 2], rel=1e-5)


def test_shapes_dtypes_and_invalid_border(static_scene):
    s, _ = static_scene
    cv = _cv(s)
    assert cv.cost_volume.shape == (1, 32, 64, 128) and cv.cost_volume.dtype == torch.float32
    assert len(cv.single_frame_cvs) == 2 and all(x.shape == (1, 32, 64, 128) for x in cv.single_frame_cvs)
    assert (
        cv.errors.shape == (1, 2, 32, 64, 128) and cv.valid.shape == (1, 2, 1, 64, 128) and cv.valid.dtype == torch.bool
    )
    border = torch.ones(64, 128, dtype=torch.bool)
    border[2:-2, 2:-2] = False
    assert not cv.valid[..., border].any()
    assert (cv.cost_volume.abs() <= 1).all() and (cv.errors >= 0).all() and (cv.errors <= 1).all()
    for sf in cv.single_frame_cvs:
        assert (sf[0][:, border] == 0).all()


def test_volumes_peak_at_true_depth_on_static_textured_plane(static_scene):
    s, _ = static_scene
    cv = _cv(s)
    valid = cv.valid[0, :, 0].all(0)
    assert valid.sum() > 1500
    for sf in cv.single_frame_cvs:
        best = sf[0].argmax(0)[valid]
        assert (best == TRUE_STEP).float().mean() > 0.9
        assert ((best - TRUE_STEP).abs() <= 1).all()
    assert (cv.cost_volume[0].argmax(0)[valid] == TRUE_STEP).float().mean() > 0.98


def test_moving_object_makes_frames_disagree(moving_scene):
    s, depth = moving_scene
    cv = _cv(s)
    valid = cv.valid[0, :, 0].all(0)
    on_object = (depth[0, 0] < DEPTHS[TRUE_STEP] - 0.01) & valid
    static = ~on_object & valid
    prev_best, next_best = (sf[0].argmax(0) for sf in cv.single_frame_cvs)
    disagree = (prev_best - next_best).abs() > 1
    assert on_object.sum() > 300
    assert disagree[on_object].float().mean() > 0.8
    assert disagree[static].float().mean() < 0.25
    # The frame in which the square did not move still sees its true depth.
    assert (prev_best[on_object] == OBJECT_STEP).float().mean() > 0.6


def test_multi_frame_volume_follows_the_weights(moving_scene):
    s, _ = moving_scene
    cv = _cv(s, alpha=10.0)
    n_depths = cv.errors.shape[2]
    agreement = torch.exp(-10.0 * (cv.errors - cv.errors.amin(2, keepdim=True)) ** 2).sum(2, keepdim=True)
    weights = (1 - (agreement - 1) / (n_depths - 1)) * cv.valid
    torch.testing.assert_close(cv.weights, weights, atol=1e-5, rtol=0)
    weight_sum = weights.sum(1)
    expected = torch.where(weight_sum > 0, 1 - 2 * (cv.errors * weights).sum(1) / weight_sum.clamp_min(1e-30), 0)
    well_conditioned = (weight_sum > 1e-3).expand_as(expected)
    torch.testing.assert_close(cv.cost_volume[well_conditioned], expected[well_conditioned], atol=1e-5, rtol=0)
    assert (cv.cost_volume[(weight_sum == 0).expand_as(expected)] == 0).all()
    for f, sf in enumerate(cv.single_frame_cvs):
        torch.testing.assert_close(sf, (1 - 2 * cv.errors[:, f]) * cv.valid[:, f], atol=1e-6, rtol=0)
    # alpha is a real parameter of eq. 4.
    assert not torch.allclose(_cv(s, alpha=1.0).weights, cv.weights)


def test_batch_elements_and_chunking_are_independent(static_scene, moving_scene):
    (a, _), (b, _) = static_scene, moving_scene
    both = {
        key: torch.cat([a[key], b[key]])
        if isinstance(a[key], torch.Tensor)
        else [torch.cat([x, y]) for x, y in zip(a[key], b[key])]
        for key in a
    }
    batched = _cv(both, chunk_elements=1)  # one depth step per chunk
    for i, single in enumerate((_cv(a), _cv(b))):
        torch.testing.assert_close(batched.cost_volume[i], single.cost_volume[0], atol=1e-6, rtol=0)
        for sf_b, sf_1 in zip(batched.single_frame_cvs, single.single_frame_cvs):
            torch.testing.assert_close(sf_b[i], sf_1[0], atol=1e-6, rtol=0)
    torch.testing.assert_close(_cv(both).cost_volume, batched.cost_volume, atol=1e-6, rtol=0)


def test_per_sample_depths_match_shared_depths(static_scene):
    s, _ = static_scene
    shared = _cv(s)
    per_sample = compute_cost_volume(
        s["keyframe"],
        s["keyframe_pose"],
        s["keyframe_intrinsics"],
        s["frames"],
        s["poses"],
        s["intrinsics"],
        DEPTHS.unsqueeze(0),
    )
    torch.testing.assert_close(per_sample.cost_volume, shared.cost_volume)


def test_module_selects_mono_stereo_and_both(static_scene):
    s, _ = static_scene
    assert len(select_frames(s, True, True)[0]) == 3
    assert select_frames(s, False, True)[0][0] is s["stereoframe"]
    with pytest.raises(ValueError):
        select_frames(s, False, False)
    mono = CostVolumeModule()(s, DEPTHS)
    stereo = CostVolumeModule(use_mono=False, use_stereo=True)(s, DEPTHS)
    both = CostVolumeModule(use_stereo=True)(s, DEPTHS)
    assert len(mono.single_frame_cvs) == 2 and len(stereo.single_frame_cvs) == 1 and len(both.single_frame_cvs) == 3
    torch.testing.assert_close(both.single_frame_cvs[2], stereo.single_frame_cvs[0])
    torch.testing.assert_close(both.single_frame_cvs[0], mono.single_frame_cvs[0])
    # The stereo volume of a textured static plane also peaks at the true depth (0.54 m baseline: +-1 step).
    valid = stereo.valid[0, 0, 0]
    assert ((stereo.cost_volume[0].argmax(0)[valid] - TRUE_STEP).abs() <= 1).float().mean() > 0.95
    torch.testing.assert_close(
        CostVolumeModule()(s, DEPTHS, use_mono=False, use_stereo=True).cost_volume, stereo.cost_volume
    )


@pytest.mark.parametrize("use_ssim", [False, True, 2, 3])
def test_error_variants_peak_at_true_depth(static_scene, use_ssim):
    s, _ = static_scene
    cv = _cv(s, error=use_ssim)
    assert PhotometricMeasure.from_use_ssim(use_ssim).value == (use_ssim if use_ssim in (2, 3) else int(use_ssim))
    valid = cv.valid[0, :, 0].all(0)
    assert (cv.cost_volume[0].argmax(0)[valid] == TRUE_STEP).float().mean() > 0.9


def test_alternative_single_frame_mask_keeps_invalid_depths(static_scene):
    s, _ = static_scene
    default, alt = _cv(s), _cv(s, sfcv_mult_mask=False)
    torch.testing.assert_close(alt.cost_volume, default.cost_volume)
    # Pixels that leave the frame at some depth are zeroed entirely by default, only at those depths otherwise.
    assert (alt.single_frame_cvs[0] != 0).sum() > (default.single_frame_cvs[0] != 0).sum()


_MEMORY_PROBE = """
import resource, json, torch
torch.set_num_threads(2)
from monorec.cost_volume import compute_cost_volume, cost_volume_depths
b, h, w = 4, 256, 512
g = torch.Generator().manual_seed(0)
k = torch.eye(4).expand(b, 4, 4).clone(); k[:, 0, 0] = k[:, 1, 1] = 489.2; k[:, 0, 2] = 248.3; k[:, 1, 2] = 126.7
poses = [torch.eye(4).expand(b, 4, 4).clone() for _ in range(2)]
poses[0][:, 2, 3] = -0.8; poses[1][:, 2, 3] = 0.8
images = [torch.rand(b, 3, h, w, generator=g) - 0.5 for _ in range(3)]
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
cv = compute_cost_volume(images[0], torch.eye(4).expand(b, 4, 4), k, images[1:], poses, [k, k], cost_volume_depths())
print(json.dumps({"before": before, "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def test_batch4_full_resolution_stays_under_3gb():
    result = subprocess.run(
        [sys.executable, "-c", _MEMORY_PROBE], capture_output=True, text=True, timeout=300, check=True
    )
    rss = json.loads(result.stdout.strip().splitlines()[-1])
    assert rss["peak"] * 1024 < 3 * 2**30, rss  # ru_maxrss is in KiB
