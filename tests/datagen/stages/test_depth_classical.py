"""Classical depth: sub-step refinement, validity flags, SGBM range and left band, threads, on exact scenes."""

import dataclasses
import math

import numpy as np
import pytest
from helpers.mask_scenes import BACK_Z, BASELINE, FOCAL, OBJECT_Z, H, W, scene, stereo_views, uint8_image

from datagen.config import load_pipeline_config
from datagen.stages.depth_classical import classical_depth, sgbm_depth, sgbm_disparity_range, temporal_depth
from datagen.stages.views import KeyframeViews


@pytest.fixture(scope="module")
def cfg():
    return load_pipeline_config(None, ["depth.backend=classical", "depth.classical.aggregation_window=5"])


def abs_rel(pred, gt, valid):
    return float(np.median(np.abs(pred[valid] - gt[valid]) / gt[valid]))


def test_sub_step_refinement_on_a_plane_between_steps():
    # A textured wall facing the camera at depths between two steps of a 16-step sweep.
    depth_steps, near, far = 16, 0.33, 0.0025
    step = (near - far) / (depth_steps - 1)
    errors = {True: [], False: []}  # median |1/D_t - 1/z| in steps, with and without the parabola
    for index in (9.25, 9.4, 9.6):
        true_inv = far + index * step
        views = _wall(1 / true_inv)
        for subpixel in (True, False):
            c = load_pipeline_config(
                None,
                [
                    f"cost_volume.depth_steps={depth_steps}",
                    "depth.classical.aggregation_window=5",
                    f"depth.classical.subpixel={str(subpixel).lower()}",
                ],
            )
            depth, valid = temporal_depth(views, c.cost_volume, c.depth.classical)
            assert valid.mean() > 0.5
            errors[subpixel].append(float(np.median(np.abs(1 / depth[valid] - true_inv)) / step))
    # The nearest steps are 0.25-0.6 steps away; the vertex is within 0.2 of the truth (the network's
    # pixel convention, read at u W / (W - 1) - 0.5, biases the volume by a few hundredths of a step).
    assert max(errors[True]) < 0.2
    assert np.mean(errors[True]) < 0.6 * np.mean(errors[False])


def _wall(z: float) -> KeyframeViews:
    """A textured fronto-parallel wall at depth z (metres), frames 1 m behind and ahead."""
    from helpers.monorec_scenes import Plane, intrinsics, pose, render

    k = intrinsics(H, W, FOCAL)
    poses = {"prev": pose(x=-0.2, z=-1.0), "key": pose(), "next": pose(x=0.2, z=1.0), "stereo": pose(x=BASELINE)}
    images = {name: uint8_image(render([Plane(z, seed=5)], k, p, H, W)[0]) for name, p in poses.items()}
    return stereo_views(images, poses, k)


def test_temporal_depth_of_static_scene(cfg):
    views, gt = scene()
    depth, valid = temporal_depth(views, cfg.cost_volume, cfg.depth.classical)
    assert depth.shape == (H, W) and depth.dtype == np.float32 and valid.dtype == bool
    assert valid.mean() > 0.8
    assert abs_rel(depth, gt, valid) < 0.05


def test_temporal_depth_without_frames_raises(cfg):
    views, _ = scene()
    empty = KeyframeViews(**{**views.__dict__, "frame_ids": (), "frames": (), "frame_poses": ()})
    with pytest.raises(ValueError, match="temporal frame"):
        temporal_depth(empty, cfg.cost_volume, cfg.depth.classical)


@pytest.mark.parametrize("combine", ["weighted", "min"])
def test_temporal_cost_combinations(cfg, combine):
    views, gt = scene()
    c = load_pipeline_config(None, [f"depth.classical.temporal_cost={combine}", "depth.classical.aggregation_window=5"])
    depth, valid = temporal_depth(views, c.cost_volume, c.depth.classical)
    assert abs_rel(depth, gt, valid) < 0.05


def test_sgbm_static_depth_and_left_band(cfg):
    views, gt = scene()
    depth, valid = sgbm_depth(views, cfg.cost_volume, cfg.depth.classical.sgbm)
    assert abs_rel(depth, gt, valid) < 0.03
    # A left pixel whose match would lie left of the right image is never valid.
    disparity = FOCAL * BASELINE / depth
    columns = np.arange(W)[None, :]
    assert not (valid & (columns < disparity - 0.5)).any()
    # With the band padded, columns 0..num_disparities get a disparity where they can.
    c = cfg.depth.classical.sgbm
    count = sgbm_disparity_range(c, FOCAL, BASELINE, cfg.cost_volume.inv_depth_min_max[0])
    band = slice(int(math.ceil(FOCAL * BASELINE / OBJECT_Z)) + 1, count)
    assert valid[:, band].mean() > 0.5
    unpadded = load_pipeline_config(None, ["depth.classical.sgbm.pad_left=false"]).depth.classical.sgbm
    _, valid_unpadded = sgbm_depth(views, cfg.cost_volume, unpadded)
    assert not valid_unpadded[:, :count].any()


def test_sgbm_range_covers_the_nearest_cost_volume_depth():
    c = load_pipeline_config(None, ["depth.classical.sgbm.num_disparities=16"]).depth.classical.sgbm
    fx, baseline, near = 489.23, 0.5379, 0.33
    count = sgbm_disparity_range(c, fx, baseline, near)
    assert count % 16 == 0 and count - 1 >= fx * baseline * near
    off = load_pipeline_config(
        None, ["depth.classical.sgbm.num_disparities=16", "depth.classical.sgbm.cover_depth_range=false"]
    )
    assert sgbm_disparity_range(off.depth.classical.sgbm, fx, baseline, near) == 16


@pytest.mark.parametrize("stereo", ["sgbm", "cost_volume"])
def test_classical_depth_flags_invalid_pixels_and_clamps_to_range(cfg, stereo):
    c = load_pipeline_config(None, [f"depth.classical.stereo={stereo}", "depth.classical.aggregation_window=5"])
    views, gt = scene()
    maps = classical_depth(views, c.cost_volume, c.depth.classical)
    near, far = c.cost_volume.inv_depth_min_max
    for d, v in ((maps.temporal, maps.temporal_valid), (maps.static, maps.static_valid)):
        assert d.shape == (H, W) and d.dtype == np.float32 and v.dtype == bool
        assert np.isfinite(d).all() and d.min() >= 1 / near - 1e-4 and d.max() <= 1 / far + 1e-3
        assert not v.all()  # the image border at least is flagged
    assert abs_rel(maps.static, gt, maps.static_valid) < 0.05


def test_moving_object_gets_a_wrong_temporal_depth(cfg):
    views, gt = scene(object_shift=0.4)
    maps = classical_depth(views, cfg.cost_volume, cfg.depth.classical)
    box = np.abs(gt - OBJECT_Z) < 0.01
    inner = box & maps.temporal_valid & maps.static_valid
    ratio = np.maximum(maps.temporal[inner] / maps.static[inner], maps.static[inner] / maps.temporal[inner])
    assert np.median(ratio) > 1.5
    wall = (np.abs(gt - BACK_Z) < 0.01) & maps.temporal_valid & maps.static_valid
    wall_ratio = np.maximum(maps.temporal[wall] / maps.static[wall], maps.static[wall] / maps.temporal[wall])
    assert np.median(wall_ratio) < 1.1


@pytest.mark.parametrize("stereo", ["sgbm", "cost_volume"])
def test_threads_give_the_same_depths(stereo):
    c = load_pipeline_config(None, [f"depth.classical.stereo={stereo}", "depth.classical.aggregation_window=5"])
    views, _ = scene(object_shift=0.3)
    one = classical_depth(views, c.cost_volume, c.depth.classical, threads=1)
    two = classical_depth(views, c.cost_volume, c.depth.classical, threads=2)
    for a, b in zip(one.__dict__.values(), two.__dict__.values()):
        assert np.array_equal(a, b)


def test_unknown_stereo_method_raises(cfg):
    views, _ = scene()
    with pytest.raises(ValueError, match="stereo"):
        classical_depth(views, cfg.cost_volume, dataclasses.replace(cfg.depth.classical, stereo="laser"))
