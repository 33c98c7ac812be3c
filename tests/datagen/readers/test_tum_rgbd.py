"""The tum-rgbd layout: list files, crop and intrinsics, poses interpolated to image times, depth pairing and units.

Every expected value is worked out by hand from the rules in docs/tum.md
and docs/design.md; the fixture is written here (64 x 48 colour PNGs).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.tum_fakes import IDENTITY_Q, write_tum_rgbd
from PIL import Image

from datagen.cli import main
from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence

SEQ = "rgbd_dataset_freiburg3_test"
S45, C45 = math.sin(math.pi / 4), math.cos(math.pi / 4)
# Image times -> frame ids 0..6 (rgb.txt order). 9.99 is before the ground truth, 10.10 in its 0.16 s gap.
IMAGE_TIMES = (9.99, 10.00, 10.01, 10.02, 10.04, 10.10, 10.20)
POSES = [
    (10.00, 0.0, 0.0, 0.0, *IDENTITY_Q),
    (10.04, 0.4, 0.8, 0.0, 0.0, 0.0, S45, C45),  # 90 degrees about z
    (10.20, 1.0, 1.0, 1.0, *IDENTITY_Q),
]


def image(frame: int) -> np.ndarray:
    """Pixel (r, c) = (r, c, 100 + frame): the crop is readable from the values."""
    rows, cols = np.mgrid[0:48, 0:64]
    return np.stack([rows, cols, np.full_like(rows, 100 + frame)], axis=-1).astype(np.uint8)


def depth_png() -> np.ndarray:
    d = np.zeros((48, 64), np.uint16)
    d[20, 10] = 5000  # 5000 * 1.035 / 5000 = 1.035 m
    d[30, 40] = 10000  # 2.07 m
    d[2, 5] = 7000  # above the crop box (rows 8..39): dropped
    return d


@pytest.fixture
def dataset(tmp_path):
    images = {t: image(i) for i, t in enumerate(IMAGE_TIMES)}
    # 3 ms after frames 1-4; frame 6 (10.20) has only a depth image 50 ms away.
    depths = {t + 0.003: depth_png() for t in IMAGE_TIMES[1:5]} | {10.25: depth_png()}
    write_tum_rgbd(tmp_path / SEQ, images, POSES, depths)
    return tmp_path


def data_config(target="[32,64]", *extra):
    sets = ["data.layout=tum-rgbd", f"data.target_size={target}", "data.tum_rgbd.intrinsics=[50,52,31.5,23.5]"]
    return load_pipeline_config(None, [*sets, *extra]).data


def rz(degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_frames_are_rgb_lines_with_a_pose(dataset):
    reader = open_sequence(dataset, SEQ, data_config())
    assert reader.frame_ids == (1, 2, 3, 4, 6)  # 0: before the ground truth; 5: in a 0.16 s gap (> 0.05 s)
    assert not reader.is_stereo
    info = reader.info
    assert info.layout == "tum-rgbd" and info.gt_depth_frames == 4 and info.sparse_depth_frames == 0
    assert info.notes == ("2 of 7 images left out: no ground-truth pose (outside its times, or in a gap over 0.05 s)",)


def test_crop_box_image_values_and_intrinsics(dataset):
    reader = open_sequence(dataset, SEQ, data_config())
    # 48/64 = 0.75 >= 32/64: crop rows, new_h = 32, y0 = floor(8) = 8, box (0, 8, 64, 40), scale 64/64 = 1.
    assert reader.crop_box.as_tuple() == (0, 8, 64, 40)
    img = reader.read_image(2)
    assert img.shape == (32, 64, 3) and img.dtype == np.uint8
    assert (img[..., 0] == np.arange(8, 40)[:, None]).all()  # target row y is source row y + 8
    assert (img[..., 1] == np.arange(64)[None, :]).all() and (img[..., 2] == 102).all()
    k = reader.intrinsics
    assert (k[0, 0], k[1, 1], k[0, 2], k[1, 2]) == (50.0, 52.0, 31.5, 15.5)  # cy = 23.5 - 8
    assert k[2, 2] == k[3, 3] == 1.0 and k.dtype == np.float32


def test_intrinsics_after_a_column_crop_and_resize(dataset):
    reader = open_sequence(dataset, SEQ, data_config("[32,32]"))
    # 0.75 < 1: crop columns, new_w = 48, x0 = 8, box (8, 0, 56, 48), scale 32/48 = 2/3.
    assert reader.crop_box.as_tuple() == (8, 0, 56, 48)
    k = reader.intrinsics
    expected = (50 * 2 / 3, 52 * 2 / 3, (31.5 - 8) * 2 / 3, 23.5 * 2 / 3)  # 33.333, 34.667, 15.667, 15.667
    assert np.allclose((k[0, 0], k[1, 1], k[0, 2], k[1, 2]), expected, atol=1e-5)


def test_default_intrinsics_are_the_official_fr3_values(tmp_path):
    white = np.full((480, 640, 3), 128, np.uint8)
    write_tum_rgbd(
        tmp_path / SEQ, {10.0: white, 10.02: white}, [(9.99, 0, 0, 0, *IDENTITY_Q), (10.03, 0, 0, 0, *IDENTITY_Q)]
    )
    cfg = load_pipeline_config(None, ["data.layout=tum-rgbd"]).data
    assert cfg.tum_rgbd.intrinsics == (535.4, 539.2, 320.1, 247.6)
    official = open_sequence(
        tmp_path, SEQ, load_pipeline_config(None, ["data.layout=tum-rgbd", "data.target_size=[480,640]"]).data
    )
    k = official.intrinsics  # 480 x 640 (official): no crop, scale 1
    assert official.crop_box.as_tuple() == (0, 0, 640, 480)
    assert np.allclose((k[0, 0], k[1, 1], k[0, 2], k[1, 2]), (535.4, 539.2, 320.1, 247.6))
    k = open_sequence(tmp_path, SEQ, cfg).intrinsics  # 256 x 512: box (0, 80, 640, 400), scale 0.8
    assert np.allclose((k[0, 0], k[1, 1], k[0, 2], k[1, 2]), (428.32, 431.36, 256.08, 134.08), atol=1e-4)


def test_poses_at_known_and_interpolated_times(dataset):
    reader = open_sequence(dataset, SEQ, data_config())
    assert np.array_equal(reader.pose(1), np.eye(4, dtype=np.float32))  # 10.00: the first entry as read
    for frame, fraction in ((2, 0.25), (3, 0.5)):  # 10.01, 10.02 between 10.00 and 10.04
        pose = reader.pose(frame)
        assert np.allclose(pose[:3, 3], (0.4 * fraction, 0.8 * fraction, 0.0), atol=1e-6)
        assert np.allclose(pose[:3, :3], rz(90 * fraction), atol=1e-6)  # slerp: 22.5 and 45 degrees
    assert np.allclose(reader.pose(2)[:2, :2], [[0.92387953, -0.38268343], [0.38268343, 0.92387953]], atol=1e-6)
    end = reader.pose(4)  # 10.04 exactly
    assert np.allclose(end[:3, :3], rz(90), atol=1e-6) and np.allclose(end[:3, 3], (0.4, 0.8, 0.0))
    assert np.allclose(reader.pose(6)[:3, 3], (1.0, 1.0, 1.0))


def test_depth_target_units_and_pairing(dataset):
    reader = open_sequence(dataset, SEQ, data_config())
    frame = reader.read_frame(1)
    gt = frame.gt_inv_depth
    assert gt.shape == (32, 64) and gt.dtype == np.float32 and frame.sparse_inv_depth is None
    # metres = value * 1.035 / 5000; inverse depth at (row - 8, col) of the crop.
    assert gt[12, 10] == pytest.approx(1 / 1.035, rel=1e-6)  # 0.966184
    assert gt[22, 40] == pytest.approx(1 / 2.07, rel=1e-6)  # 0.483092
    assert np.count_nonzero(gt) == 2  # the point at row 2 lies above the crop box
    assert reader.source.gt_depth[2].name == "10.013000.png"  # 10.01's nearest: 3 ms away
    assert reader.read_frame(6).gt_inv_depth is None  # the nearest depth is 50 ms away (> 0.02 s)


def test_depth_units_are_config_values(dataset):
    reader = open_sequence(dataset, SEQ, data_config("[32,64]", "data.tum_rgbd.depth_correction=1.0"))
    assert reader.read_frame(1).gt_inv_depth[12, 10] == pytest.approx(1.0, rel=1e-6)  # 5000 / 5000 m


def test_without_depth_list_there_are_no_targets(tmp_path):
    write_tum_rgbd(tmp_path / SEQ, {10.0: image(0), 10.02: image(1)}, POSES)
    reader = open_sequence(tmp_path, SEQ, data_config())
    assert reader.info.gt_depth_frames == 0 and reader.read_frame(1).gt_inv_depth is None


@pytest.mark.parametrize(
    "breakage, message",
    [
        (lambda s: (s / "rgb" / "10.010000.png").unlink(), "rgb.txt:6: listed file rgb/10.010000.png not found"),
        (lambda s: (s / "rgb.txt").write_text("10.0 ../x.png\n"), "is not inside the sequence folder"),
        (lambda s: (s / "rgb.txt").write_text("10.0\n"), "rgb.txt:1: expected 'timestamp path'"),
        (lambda s: (s / "groundtruth.txt").unlink(), "poses file not found"),
        (lambda s: (s / "groundtruth.txt").write_text("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n"), "no image of rgb.txt"),
    ],
)
def test_bad_files_name_file_and_line(dataset, breakage, message):
    breakage(dataset / SEQ)
    with pytest.raises(DatasetError) as exc:
        open_sequence(dataset, SEQ, data_config())
    assert message in str(exc.value)


def test_check_refuses_a_depth_png_of_another_size(dataset, capsys):
    bad = dataset / SEQ / "depth" / "10.013000.png"
    Image.fromarray(np.zeros((24, 32), np.uint16)).save(bad)
    argv = ["check", "--dataset", str(dataset), "--sequences", SEQ, "--set", "data.layout=tum-rgbd"]
    assert main(argv + ["--set", "data.target_size=[32,64]"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: depth PNG is 32x24, the colour images are 64x48" in err
