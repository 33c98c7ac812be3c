"""The static point cloud of a run (datagen/cloud/run_frames.py): frame choice, one frame's points, KITTI 07 frame 169.

The KITTI test (skipped without ../shared/data/kitti_example) runs build-masks
with the classical backends on 07 168-170, with instance PNGs drawn here
(rough boxes around the parked car, the caravan and the pedestrian of the
example frames: all of them static), then ``datagen pointcloud --frames
169:169`` and compares the cloud with the annotated LiDAR of frame 169.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.cloud_checks import read_points, reproject
from helpers.mask_cli import CONFIG
from helpers.shared_data import KITTI_EXAMPLE
from PIL import Image

from datagen.cli import main
from datagen.cloud.run_frames import CloudError, cloud_frames, run_frame
from datagen.out import aux_files, mask_files
from datagen.out.run_config import recorded_config
from datagen.readers import open_sequence
from monorec.cloud_fusion import frame_points
from monorec.pointcloud import CloudOptions

# (class id, track id, x0, y0, x1, y1) at KITTI 07's 1226 x 370, the same boxes in 168-170.
KITTI_BOXES = ((1, 1, 392, 127, 537, 247), (1, 2, 243, 193, 473, 332), (2, 3, 767, 163, 808, 262))
MAX_LIDAR_ABS_REL = 0.06  # measured 0.020 (docs/pointcloud.md)


def test_cloud_frames_range_and_every(tmp_path):
    for f in (3, 4, 5, 6, 9):
        mask_files.write_mask(tmp_path, "00", f, np.zeros((4, 8), bool))
    assert cloud_frames(tmp_path, "00") == (3, 4, 5, 6, 9)
    assert cloud_frames(tmp_path, "00", (4, 9), every=2) == (4, 6)
    with pytest.raises(CloudError, match="no keyframe"):
        cloud_frames(tmp_path, "00", (10, 12))
    with pytest.raises(CloudError, match="no masks"):
        cloud_frames(tmp_path, "01")


def test_frame_cloud_removes_the_mask_and_places_the_points():
    h, w = 32, 64
    static = np.full((h, w), 8.0, np.float32)
    valid = np.ones((h, w), bool)
    valid[0] = False
    moving = np.zeros((h, w), bool)
    moving[10:12, 20:24] = True
    image = np.zeros((h, w, 3), np.uint8)
    image[..., 1] = np.arange(w, dtype=np.uint8)
    k = np.eye(4, dtype=np.float32)
    k[0, 0] = k[1, 1] = 40.0
    k[0, 2], k[1, 2] = w / 2, h / 2
    pose = np.eye(4, dtype=np.float32)
    pose[:3, 3] = (10.0, 0.0, -5.0)
    options = CloudOptions(roi=(0, h, 0, w))
    points, colours = frame_points(run_frame(0, static, valid, moving, image, k, pose), options)
    assert len(points) == h * w - w - 8
    np.testing.assert_allclose(points[:, 2], 3.0)  # 8 m ahead of a camera at z = -5
    np.testing.assert_allclose(points[:, 0], 10.0 + (colours[:, 1] - w / 2) / 40.0 * 8, atol=1e-5)
    dilated, _ = frame_points(
        run_frame(0, static, valid, moving, image, k, pose), CloudOptions(roi=(0, h, 0, w), mask_dilate=1)
    )
    assert len(dilated) == h * w - w - 4 * 6


def kitti_with_instances(tmp_path):
    """The KITTI example linked into ``tmp_path`` with drawn instance PNGs."""
    root = tmp_path / "kitti"
    seq = root / "sequences" / "07"
    seq.mkdir(parents=True)
    for name in ("image_2", "image_3", "image_depth_annotated", "calib.txt", "times.txt"):
        (seq / name).symlink_to(KITTI_EXAMPLE / "sequences" / "07" / name)
    for name in ("poses", "poses_dvso"):
        (root / name).symlink_to(KITTI_EXAMPLE / name)
    (seq / "instances").mkdir()
    for f in (0, 168, 169, 170):
        labels = np.zeros((370, 1226), np.uint16)
        for cls, track, x0, y0, x1, y1 in KITTI_BOXES if f else ():
            labels[y0:y1, x0:x1] = cls * 1000 + track
        Image.fromarray(labels).save(seq / "instances" / f"{f:06d}.png")
    return root


@pytest.mark.slow
def test_kitti_frame_169_against_the_annotated_lidar(kitti_example, tmp_path, capsys):
    dataset, out = kitti_with_instances(tmp_path), tmp_path / "masks"
    argv = ["--dataset", str(dataset), "--sequences", "07"]
    assert main(["build-masks", "--config", CONFIG, *argv, "--out", str(out), "--workers", "0", "--device", "cpu"]) == 0
    assert (
        main(["pointcloud", *argv, "--masks", str(out), "--out", str(tmp_path / "169.ply"), "--frames", "169:169"]) == 0
    )
    reader = open_sequence(dataset, "07", recorded_config(out).data)
    inv = reader.read_frame(169).gt_inv_depth
    lidar = np.where(inv > 0, 1 / np.maximum(inv, 1e-12), 0.0)
    points, _ = read_points(tmp_path / "169.ply")
    r = reproject(points, reader.pose(169), reader.intrinsics, lidar)
    # abs rel over every point LiDAR covers (not only those in front of it).
    world_to_cam = np.linalg.inv(reader.pose(169).astype(np.float64))
    cam = points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    k = reader.intrinsics
    u = np.rint(k[0, 0] * cam[:, 0] / cam[:, 2] + k[0, 2]).astype(int)
    v = np.rint(k[1, 1] * cam[:, 1] / cam[:, 2] + k[1, 2]).astype(int)
    gt = lidar[v, u]
    covered = gt > 0
    abs_rel = np.abs(cam[covered, 2] - gt[covered]) / gt[covered]
    print(
        f"\nKITTI 07/169: {len(points)} points, {covered.sum()} on LiDAR, median abs rel {np.median(abs_rel):.4f}, "
        f"mean {abs_rel.mean():.4f}, share > 10%: {(abs_rel > 0.1).mean():.4f}; {r}"
    )
    assert r.visible == len(points) and covered.sum() > 1000
    assert np.median(abs_rel) <= MAX_LIDAR_ABS_REL
    decisions = aux_files.read_aux(out, "07", 169)["counts"]
    assert main(["pointcloud", *argv, "--masks", str(out), "--out", str(tmp_path / "all.ply")]) == 0
    fused = reproject(read_points(tmp_path / "all.ply")[0], reader.pose(169), reader.intrinsics, lidar)
    print(f"instances of 169: {decisions}; 168-170 fused into 169: {fused}")
