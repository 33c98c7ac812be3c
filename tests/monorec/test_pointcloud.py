"""Which pixels become points, and where they go (monorec/pointcloud.py)."""

import numpy as np
import pytest
import torch

from monorec.pointcloud import (
    OFFICIAL_ROI,
    CloudOptions,
    StaticWindow,
    dilate,
    drop_points,
    keep_pixels,
    moving_from_probability,
    roi_mask,
    scaled_roi,
    world_points,
)


def intrinsics(h, w, f=100.0):
    k = torch.eye(4)
    k[0, 0] = k[1, 1] = f
    k[0, 2], k[1, 2] = (w - 1) / 2 + 0.3, (h - 1) / 2 - 0.2
    return k[None]


def rotation_y(deg):
    a = np.deg2rad(deg)
    return torch.tensor([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]], dtype=torch.float32)


def test_roi_is_the_official_one_at_256x512_and_scales():
    assert scaled_roi((256, 512)) == OFFICIAL_ROI
    assert scaled_roi((128, 256)) == (20, 128, 24, 232)
    inside = roi_mask((256, 512), None)[0, 0]
    assert inside.sum() == (256 - 40) * (464 - 48)
    # Every column left of 48 is outside (the official tool clears only column 48).
    assert not inside[100, :48].any() and inside[100, 48] and not inside[100, 464] and not inside[39].any()


def test_keep_pixels_depth_range_valid_and_moving():
    depth = torch.full((1, 1, 256, 512), 10.0)
    depth[..., 100, 100] = 2.9
    depth[..., 100, 101] = 3.0  # both ends included
    depth[..., 100, 102] = 20.0
    depth[..., 100, 103] = 20.01
    depth[..., 100, 104] = float("nan")
    valid = torch.ones_like(depth, dtype=torch.bool)
    valid[..., 120, 120] = False
    moving = torch.zeros_like(valid)
    moving[..., 200, 200] = True
    keep = keep_pixels(depth, CloudOptions(roi=(0, 256, 0, 512), mask_dilate=2), valid, moving)[0, 0]
    assert not keep[100, 100] and keep[100, 101] and keep[100, 102] and not keep[100, 103] and not keep[100, 104]
    assert not keep[120, 120]
    assert not keep[198:203, 198:203].any() and keep[197, 200] and keep[200, 203]
    kept = keep_pixels(depth, CloudOptions(roi=(0, 256, 0, 512), keep_moving=True), valid, moving)[0, 0]
    assert kept[200, 200]


def test_official_moving_pixels_box_and_threshold():
    p = torch.zeros(1, 1, 64, 64)
    p[..., 32, 32] = 0.1
    p[..., 5, 60] = 0.099  # below the threshold: not moving
    moving = moving_from_probability(p)[0, 0]
    assert moving[16:49, 16:49].all() and moving.sum() == 33 * 33
    assert not moving[15, 32] and not moving[32, 49]
    with pytest.raises(ValueError):
        moving_from_probability(p, box=32)
    assert torch.equal(dilate(p > 0, 0), p > 0)


def test_static_window_keeps_pixels_static_in_every_frame():
    window = StaticWindow(5)
    out = []
    for f in range(7):
        static = torch.ones(1, 1, 2, 2, dtype=torch.bool)
        if f == 1:
            static[..., 0, 0] = False  # moving in frame 1 only
        out += list(window.push(f, static))
    assert [item for item, _ in out] == [2, 3, 4]  # the first and last two never come out
    assert not out[0][1][0, 0, 0, 0] and not out[1][1][0, 0, 0, 0]  # windows 0-4 and 1-5 hold frame 1
    assert out[2][1].all()  # window 2-6 does not
    with pytest.raises(ValueError):
        StaticWindow(4)


def test_world_points_follow_the_pose_and_the_pixel_centre_convention():
    h, w = 6, 8
    k = intrinsics(h, w)
    depth = torch.linspace(4, 9, h * w).reshape(1, 1, h, w)
    keep = torch.zeros(1, 1, h, w, dtype=torch.bool)
    keep[..., 2, 5] = keep[..., 4, 1] = True
    pose = torch.eye(4)
    pose[:3, :3] = rotation_y(30)
    pose[:3, 3] = torch.tensor([1.0, -2.0, 3.0])
    image = torch.arange(3 * h * w, dtype=torch.int64).remainder(256).to(torch.uint8).reshape(1, 3, h, w)
    points, colours = world_points(depth, keep, k, pose[None], image)
    assert points.shape == (2, 3) and points.dtype == np.float32 and colours.dtype == np.uint8
    for i, (y, x) in enumerate([(2, 5), (4, 1)]):  # row-major order
        d = float(depth[0, 0, y, x])
        cam = np.array([(x - k[0, 0, 2]) / k[0, 0, 0] * d, (y - k[0, 1, 2]) / k[0, 1, 1] * d, d])
        expected = pose[:3, :3].numpy() @ cam + pose[:3, 3].numpy()
        np.testing.assert_allclose(points[i], expected, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(colours[i], image[0, :, y, x].numpy())


def test_drop_is_seeded_and_drops_the_share():
    keep = torch.ones(1, 1, 200, 200, dtype=torch.bool)
    a = drop_points(keep, 0.75, torch.Generator().manual_seed(3))
    b = drop_points(keep, 0.75, torch.Generator().manual_seed(3))
    assert torch.equal(a, b) and abs(a.float().mean().item() - 0.25) < 0.01
    assert torch.equal(drop_points(keep, 0.0, torch.Generator()), keep)


@pytest.mark.parametrize(
    "bad", [dict(min_depth=5, max_depth=4), dict(mask_dilate=-1), dict(voxel=0), dict(drop=1.0), dict(roi=(5, 5, 0, 9))]
)
def test_bad_options_are_refused(bad):
    with pytest.raises(ValueError):
        CloudOptions(**bad)
