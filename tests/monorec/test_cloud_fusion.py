"""The one point-cloud fusion (monorec/cloud_fusion.py) on a hand-made frame source."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers.cloud_checks import read_points

from monorec.cloud_fusion import CloudFrame, every_nth, frame_points, fuse_cloud
from monorec.pointcloud import CloudOptions

H, W = 4, 6
ALL = CloudOptions(min_depth=0.0, max_depth=100.0, roi=(0, H, 0, W))


def frame(frame_id: int, depth: float, x: float = 0.0, moving=None, valid=None) -> CloudFrame:
    k = torch.eye(4)[None]
    k[0, 0, 0] = k[0, 1, 1] = 2.0
    k[0, 0, 2], k[0, 1, 2] = W / 2, H / 2
    pose = torch.eye(4)[None]
    pose[0, 0, 3] = x
    image = torch.full((1, 3, H, W), frame_id, dtype=torch.uint8)
    return CloudFrame(frame_id, torch.full((1, 1, H, W), depth), image, k, pose, valid, moving)


class Frames:
    """A frame source: the given frames of sequence "07"."""

    sequence = "07"

    def __init__(self, *frames: CloudFrame):
        self.frames = frames

    def __iter__(self):
        return iter(self.frames)

    def describe(self) -> str:
        return ""


def test_every_nth():
    assert every_nth([3, 4, 5, 6, 9], 2) == (3, 5, 9) and every_nth([3], 1) == (3,)
    with pytest.raises(ValueError, match="--every"):
        every_nth([3], 0)


def test_frame_points_keep_valid_static_pixels_in_the_world():
    moving = torch.zeros(1, 1, H, W, dtype=torch.bool)
    moving[..., 0, :] = True
    valid = torch.ones(1, 1, H, W, dtype=torch.bool)
    valid[..., :, 0] = False
    points, colours = frame_points(frame(5, 2.0, x=10.0, moving=moving, valid=valid), ALL)
    assert len(points) == (H - 1) * (W - 1) and (colours == 5).all()
    np.testing.assert_allclose(points[:, 2], 2.0)
    assert points[:, 0].min() > 10.0 - 2.0 * W / 2 / 2 and points.dtype == np.float32
    # The default depth range (3-20 m); keep_moving keeps the moving pixels.
    assert len(frame_points(frame(5, 2.0, moving=moving), CloudOptions(roi=ALL.roi, keep_moving=True))[0]) == 0
    assert len(frame_points(frame(5, 10.0, moving=moving), CloudOptions(roi=ALL.roi, keep_moving=True))[0]) == H * W


def test_fuse_cloud_writes_every_frame_in_order(tmp_path):
    done = []
    result = fuse_cloud(Frames(frame(1, 2.0), frame(2, 3.0, x=1.0)), tmp_path / "c.ply", ALL, done.append)
    points, colours = read_points(tmp_path / "c.ply")
    assert (result.sequence, result.frames, result.points, result.offered) == ("07", [1, 2], 2 * H * W, 2 * H * W)
    assert done == [1, 2] and [p[0, 3] for p in result.poses] == [0.0, 1.0]
    assert list(colours[:, 0]) == [1] * (H * W) + [2] * (H * W)
    np.testing.assert_allclose(points[:, 2], [2.0] * (H * W) + [3.0] * (H * W))


def test_fuse_cloud_drop_is_seeded_and_a_failing_source_leaves_no_file(tmp_path):
    many = [frame(f, 2.0) for f in range(20)]
    options = CloudOptions(min_depth=0.0, max_depth=100.0, roi=ALL.roi, drop=0.5, seed=3)
    a = fuse_cloud(Frames(*many), tmp_path / "a.ply", options)
    b = fuse_cloud(Frames(*many), tmp_path / "b.ply", options)
    assert 0 < a.points == b.points < 20 * H * W
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()

    class Broken(Frames):
        def __iter__(self):
            yield frame(0, 2.0)
            raise ValueError("no depth")

    with pytest.raises(ValueError, match="no depth"):
        fuse_cloud(Broken(), tmp_path / "x.ply", ALL)
    assert not (tmp_path / "x.ply").exists()
