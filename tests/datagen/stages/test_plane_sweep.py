"""The OpenCV plane sweep against the network's torch cost volume, on small random scenes."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import torch

from datagen.stages.plane_sweep import plane_homographies, ssim_sweep, sweep_validity
from monorec.cost_volume import compute_cost_volume, cost_volume_depths
from monorec.geometry import relative_pose, sweep_coefficients, sweep_grid

H, W = 40, 72
# Scores agree with the network's 1 - 2 pe to float32 rounding of two different evaluation orders.
SCORE_TOLERANCE = 1e-3


def _scene(seed: int):
    """Smooth random images (uint8) and KITTI-like motion: keyframe, two frames, poses, intrinsics."""
    rng = np.random.default_rng(seed)

    def image():
        coarse = torch.from_numpy(rng.random((1, 3, H // 4, W // 4), dtype=np.float32))
        smooth = torch.nn.functional.interpolate(coarse, size=(H, W), mode="bilinear", align_corners=False)[0]
        noisy = 0.8 * smooth + 0.2 * torch.from_numpy(rng.random((3, H, W), dtype=np.float32))
        return np.ascontiguousarray((noisy.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))

    k = np.eye(4, dtype=np.float32)
    k[0, 0] = k[1, 1] = 0.95 * W
    k[0, 2], k[1, 2] = 0.48 * W, 0.5 * H
    poses = []
    for sign in (-1, 1):
        p = np.eye(4, dtype=np.float32)
        a = 0.01 * sign + rng.normal(0, 0.003)
        p[0, 0] = p[2, 2] = np.cos(a)
        p[0, 2], p[2, 0] = np.sin(a), -np.sin(a)
        p[0, 3], p[1, 3], p[2, 3] = rng.normal(0, 0.05), rng.normal(0, 0.02), 0.9 * sign
        poses.append(p)
    return image(), [image(), image()], np.eye(4, dtype=np.float32), poses, k


def _torch(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255 - 0.5


def _reference(key, frames, key_pose, poses, k, depths):
    m = lambda x: torch.from_numpy(x)[None]
    cv = compute_cost_volume(
        _torch(key), m(key_pose), m(k), [_torch(f) for f in frames], [m(p) for p in poses], [m(k)] * 2, depths
    )
    return 1 - 2 * cv.errors[0].numpy(), cv.valid[0, :, 0].numpy()


@pytest.mark.parametrize("seed", [0, 1])
def test_sweep_matches_the_network_cost_volume(seed):
    key, frames, key_pose, poses, k = _scene(seed)
    depths = cost_volume_depths((0.33, 0.0025), 16)
    planes = [plane_homographies(k, key_pose, p, depths.numpy().astype(np.float64), (H, W)) for p in poses]
    sweep = ssim_sweep(key, frames, planes, strip_rows=8)
    scores, valid = _reference(key, frames, key_pose, poses, k, depths)
    assert sweep.scores.shape == scores.shape and sweep.scores.dtype == np.float32
    # Validity differs at most where a warp lands within float rounding of the border.
    assert (sweep.valid != valid).mean() < 2e-3
    both = sweep.valid & valid
    assert both.sum() > 0.3 * both.size
    diff = np.abs(sweep.scores - scores)[:, :, both[0] & both[1]]
    assert diff.max() < SCORE_TOLERANCE
    assert np.isfinite(sweep.scores).all()  # meaningless where invalid, but never NaN for later filters


def test_homographies_sample_where_the_network_samples():
    _, _, key_pose, poses, k = _scene(2)
    depths = cost_volume_depths((0.33, 0.0025), 8)
    g = plane_homographies(k, key_pose, poses[1], depths.numpy().astype(np.float64), (H, W))
    kk = torch.from_numpy(k)[None]
    a, t = sweep_coefficients(
        kk, kk, relative_pose(torch.from_numpy(poses[1])[None], torch.from_numpy(key_pose)[None]), H, W
    )
    grid = sweep_grid(a, t, depths, H, W).reshape(len(depths), H, W, 2).numpy().astype(np.float64)
    # grid_sample with align_corners=False reads pixel ((g + 1) size - 1) / 2.
    expected = ((grid + 1) * np.array([W, H]) - 1) / 2
    ys, xs = np.mgrid[0:H, 0:W]
    p = np.einsum("dij,jhw->dihw", g, np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64))
    got = np.stack([p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]], axis=-1)
    inside = np.abs(grid).max(axis=-1) < 1.9  # the network clamps its grid to [-2, 2]
    assert np.abs(got - expected)[inside].max() < 1e-3


def test_validity_is_the_check_at_every_depth():
    _, _, key_pose, poses, k = _scene(3)
    depths = np.linspace(1 / 400, 1 / 2.0, 24)[::-1] ** -1
    for pose in poses:
        g = plane_homographies(k, key_pose, pose, depths[::-1], (H, W))
        ys, xs = np.mgrid[0:H, 0:W]
        p = np.einsum("dij,jhw->dihw", g, np.stack([xs, ys, np.ones_like(xs)]).astype(np.float64))
        u, v = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        every = ((p[:, 2] > 0) & (u > 1) & (u < W - 2) & (v > 1) & (v < H - 2)).all(axis=0)
        every[:2] = every[-2:] = False
        every[:, :2] = every[:, -2:] = False
        assert np.array_equal(sweep_validity(g, (H, W), 2), every)
        assert 0.1 < every.mean() < 0.95


def test_strips_and_threads_do_not_change_the_scores():
    key, frames, key_pose, poses, k = _scene(4)
    depths = cost_volume_depths((0.33, 0.0025), 6).numpy().astype(np.float64)
    planes = [plane_homographies(k, key_pose, p, depths, (H, W)) for p in poses]
    one = ssim_sweep(key, frames, planes, strip_rows=32)
    seen = np.broadcast_to(one.valid[:, None], one.scores.shape)
    for rows in (5, 13):
        other = ssim_sweep(key, frames, planes, strip_rows=rows)
        assert np.array_equal(other.valid, one.valid)
        np.testing.assert_allclose(other.scores[seen], one.scores[seen], atol=1e-6)
    with ThreadPoolExecutor(max_workers=2) as pool:
        threaded = ssim_sweep(key, frames, planes, strip_rows=8, executor=pool)
    assert np.array_equal(threaded.scores, ssim_sweep(key, frames, planes, strip_rows=8).scores)


def test_too_small_image_raises():
    tiny = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(ValueError, match="too small"):
        ssim_sweep(tiny, [tiny], [np.eye(3)[None]])


def test_scores_into_a_reused_array_are_the_same():
    # The depth stage reuses one scores array per thread (datagen.stages.depth_classical.scores_buffer).
    rng = np.random.default_rng(5)
    key = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
    frames = [rng.integers(0, 255, (20, 30, 3), dtype=np.uint8) for _ in range(2)]
    planes = [np.repeat(np.eye(3)[None], 4, axis=0) + 0.01 * i for i in range(2)]
    fresh = ssim_sweep(key, frames, planes, strip_rows=8)
    used = np.full((2, 4, 20, 30), np.nan, np.float32)  # whatever the last sweep left there
    again = ssim_sweep(key, frames, planes, strip_rows=8, out=used)
    assert again.scores is used and np.array_equal(again.scores, fresh.scores)
    with pytest.raises(ValueError, match="out must be"):
        ssim_sweep(key, frames, planes, out=np.zeros((2, 4, 20, 29), np.float32))
