"""Silhouette criterion (``moving.silhouette``): leave shares on exact synthetic boxes.

A fronto-parallel box at BOX_Z in front of a far background; the temporal
frames are the keyframe camera translated sideways by +-TX metres, so a static
box moves by -+FOCAL * TX / BOX_Z = 10 pixels (an integer: the label lookup
rounds to the nearest pixel and the expected counts are exact).
"""

import numpy as np
import pytest

from base.config import ConfigError
from datagen.config import load_pipeline_config
from datagen.stages.moving_votes import instance_votes
from datagen.stages.silhouette import silhouette_leave
from datagen.stages.types import DepthMaps, Instances
from datagen.stages.views import KeyframeViews

H, W = 64, 160
FOCAL = 100.0
BASELINE = 1.0  # with TX = BASELINE, one pixel of stereo disparity is one pixel of temporal motion
TX = 1.0
BOX_Z, FAR_Z = 10.0, 80.0
STATIC_SHIFT = int(FOCAL * TX / BOX_Z)  # 10 px: camera +TX moves the image of the box left


def translation(x: float) -> np.ndarray:
    m = np.eye(4, dtype=np.float32)
    m[0, 3] = x
    return m


def views(frame_xs=(-TX, TX)) -> KeyframeViews:
    k = np.eye(4, dtype=np.float32)
    k[0, 0] = k[1, 1] = FOCAL
    k[0, 2], k[1, 2] = W / 2, H / 2
    grey = np.full((H, W, 3), 128, np.uint8)
    return KeyframeViews(
        frame_id=1,
        keyframe=grey,
        pose=np.eye(4, dtype=np.float32),
        intrinsics=k,
        stereo=grey,
        stereo_transform=translation(BASELINE),
        frame_ids=tuple(range(len(frame_xs))),
        frames=tuple(grey for _ in frame_xs),
        frame_poses=tuple(translation(x) for x in frame_xs),
    )


def box(x0: int, y0: int, w: int, h: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[max(y0, 0) : y0 + h, max(x0, 0) : x0 + w] = True
    return m


def instances(*masks: np.ndarray, classes=None) -> Instances:
    n = len(masks)
    return Instances(
        np.stack(masks) if n else np.zeros((0, H, W), bool),
        tuple(classes or ("car",) * n),
        np.ones(n, np.float32),
        np.arange(1, n + 1, dtype=np.int64),
    )


def depth_of(*masks: np.ndarray) -> DepthMaps:
    static = np.full((H, W), FAR_Z, np.float32)
    for m in masks:
        static[m] = BOX_Z
    return DepthMaps(static.copy(), np.ones((H, W), bool), static, np.ones((H, W), bool))


def random_box(seed: int) -> tuple[int, int, int, int]:
    """A box that stays inside the image in both temporal frames, whatever it does."""
    rng = np.random.default_rng(seed)
    w, h = int(rng.integers(30, 50)), int(rng.integers(15, 30))
    x0 = int(rng.integers(30, W - w - 30))
    y0 = int(rng.integers(5, H - h - 5))
    return x0, y0, w, h


def leave(v, key, others, *, erosion=1, tolerance=0.0, min_pixels=20, occluded=None, depth=None):
    return silhouette_leave(
        v,
        depth or depth_of(*key.masks),
        key,
        others,
        occluded,
        erosion=erosion,
        disparity_tolerance=tolerance,
        min_pixels=min_pixels,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_static_box_whose_outline_follows_the_camera_does_not_leave(seed):
    x0, y0, w, h = random_box(seed)
    key = instances(box(x0, y0, w, h))
    # Frame 0 is the camera at -TX (box appears STATIC_SHIFT to the right), frame 1 at +TX.
    others = [instances(box(x0 + STATIC_SHIFT, y0, w, h)), instances(box(x0 - STATIC_SHIFT, y0, w, h))]
    share = leave(views(), key, others, tolerance=1.0)
    assert share.shape == (1,)
    assert share[0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("k", [4, 8, 12])
def test_box_moved_by_k_pixels_leaves_about_k_over_its_width(seed, k):
    x0, y0, w, h = random_box(seed)
    key = instances(box(x0, y0, w, h))
    # The object moves +k px per frame on top of the camera's image motion.
    others = [instances(box(x0 + STATIC_SHIFT - k, y0, w, h)), instances(box(x0 - STATIC_SHIFT + k, y0, w, h))]
    share = leave(views(), key, others)
    # Erosion by 1 px keeps w - 2 columns, of which k - 1 land beside the moved box: exactly, and ~k/w.
    assert share[0] == pytest.approx((k - 1) / (w - 2))
    assert share[0] == pytest.approx(k / w, abs=1.5 / w)


def test_largest_share_over_the_temporal_frames():
    x0, y0, w, h = random_box(3)
    key = instances(box(x0, y0, w, h))
    others = [instances(box(x0 + STATIC_SHIFT, y0, w, h)), instances(box(x0 - STATIC_SHIFT + 6, y0, w, h))]
    assert leave(views(), key, others)[0] == pytest.approx(5 / (w - 2))
    # A frame whose instances are unknown is not used.
    assert leave(views(), key, [others[0], None])[0] == pytest.approx(0.0)
    assert np.isnan(leave(views(), key, [None, None])[0])


def test_disparity_tolerance_removes_what_a_stereo_error_could_explain():
    x0, y0, w, h = random_box(4)
    key = instances(box(x0, y0, w, h))
    k, d = 8, 2
    others = [None, instances(box(x0 - STATIC_SHIFT + k, y0, w, h))]
    # TX = BASELINE: d pixels of disparity move the projection by d pixels, so d fewer columns leave.
    assert leave(views(), key, others, tolerance=0.0)[0] == pytest.approx((k - 1) / (w - 2))
    assert leave(views(), key, others, tolerance=float(d))[0] == pytest.approx((k - d - 1) / (w - 2))
    assert leave(views(), key, others, tolerance=float(k))[0] == pytest.approx(0.0)


def test_pixels_landing_outside_or_occluded_are_not_counted():
    x0, y0, w, h = random_box(5)
    key = instances(box(x0, y0, w, h))
    k = 8
    others = [None, instances(box(x0 - STATIC_SHIFT + k, y0, w, h))]
    # Every leaving column (x0+1 .. x0+k-1) is occluded in frame 1: nothing left to leave.
    occluded = np.zeros((2, H, W), bool)
    occluded[1][:, : x0 + k] = True
    assert leave(views(), key, others, occluded=occluded)[0] == pytest.approx(0.0)
    # A box whose projection is entirely off the image has no share.
    edge = instances(box(0, y0, 8, h))
    assert np.isnan(leave(views((TX,)), edge, [instances(box(0, y0, 8, h))])[0])


def test_too_few_counted_pixels_give_no_share():
    x0, y0, w, h = random_box(6)
    key = instances(box(x0, y0, w, h))
    others = [None, instances(box(x0 - STATIC_SHIFT + 4, y0, w, h))]
    counted = (w - 2) * (h - 2)
    assert np.isfinite(leave(views(), key, others, min_pixels=counted)[0])
    assert np.isnan(leave(views(), key, others, min_pixels=counted + 1)[0])


def test_other_classes_and_other_instances_are_no_match():
    x0, y0, w, h = random_box(7)
    key = instances(box(x0, y0, w, h))
    moved = box(x0 - STATIC_SHIFT + 8, y0, w, h)
    # The same outline as a pedestrian is no match: the pixels landing on it are not counted, and with
    # no match in t' the pixels landing on background all leave (as for an instance missing in t').
    assert leave(views(), key, [None, instances(moved, classes=("pedestrian",))])[0] == pytest.approx(1.0)
    assert leave(views(), key, [None, instances()])[0] == pytest.approx(1.0)
    # A second car covering the leaving columns: pixels landing on it are not counted.
    cover = box(x0 - STATIC_SHIFT, y0, 8, h)
    share = leave(views(), key, [None, instances(moved, cover)])
    assert share[0] == pytest.approx(0.0)


def test_two_instances_get_their_own_shares():
    a, b = box(20, 10, 40, 20), box(100, 30, 40, 20)
    key = instances(a, b)
    others = [None, instances(box(20 - STATIC_SHIFT, 10, 40, 20), box(100 - STATIC_SHIFT + 9, 30, 40, 20))]
    share = leave(views(), key, others)
    assert share[0] == pytest.approx(0.0)
    assert share[1] == pytest.approx(8 / 38)
    assert len(leave(views(), instances(), [None, None])) == 0


def test_instance_criteria_vote_with_the_others():
    masks = np.stack([box(20, 10, 40, 20), box(100, 30, 40, 20)])
    zeros = np.zeros((H, W), np.float32)
    valid = np.ones((H, W), bool)
    # e1 holds everywhere, e2 and the depth test nowhere: one vote of three, so static ...
    e1 = np.ones((H, W), np.float32)
    kwargs = dict(thresholds=(0.5, 0.5, 0.5), min_pixels=5, min_votes=2, min_valid=2)
    moving, _, _ = instance_votes((e1, zeros), zeros, (valid, valid, valid), masks, **kwargs)
    assert not moving.any()
    # ... unless the silhouette share holds too (instance 0), and a NaN share never votes (instance 1).
    extra = [(np.array([0.3, np.nan]), 0.2)]
    moving, _, _ = instance_votes((e1, zeros), zeros, (valid, valid, valid), masks, instance_criteria=extra, **kwargs)
    assert moving[masks[0]].all() and not moving[masks[1]].any()


def test_silhouette_needs_instance_pooling():
    assert load_pipeline_config(None, ["moving.silhouette=true", "moving.pooling=instance"]).moving.silhouette
    with pytest.raises(ConfigError, match="silhouette"):
        load_pipeline_config(None, ["moving.silhouette=true"])
