"""The tum-mono layout: times and DSO poses, relative camera.txt, the inverse pcalib, grey images, no depth.

Expected values are worked out by hand (docs/tum.md); the fixture is
written here: 64 x 48 8-bit grey JPEGs (quality 100, so flat 8 x 8 blocks
decode exactly) and a pcalib with the known response G(j) = 255 (j/255)^2,
whose inverse is ``ceil(sqrt((i + 0.5) * 255))``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.tum_fakes import IDENTITY_Q, write_tum_mono

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence
from datagen.readers.response import inverse_response

SEQ = "sequence_01"
S45, C45 = math.sin(math.pi / 4), math.cos(math.pi / 4)
TIMES = {i: 5.0 + i / 20 for i in range(5)}  # 5.00, 5.05, ...
POSES = [
    (5.05, 0.1, 0.0, 0.0, *IDENTITY_Q),
    (5.1000004, 1.0, 2.0, 3.0, 0.0, 0.0, S45, C45),  # DSO's time written with fewer digits: within 1e-3 s
    (5.15, 0.3, 0.0, 0.0, *IDENTITY_Q),
    (5.20, 0.4, 0.0, 0.0, *IDENTITY_Q),
]


def grey() -> np.ndarray:
    img = np.zeros((48, 64), np.uint8)
    img[:24], img[24:] = 50, 200  # the edge at row 24 lies on an 8 x 8 block border
    return img


@pytest.fixture
def dataset(tmp_path):
    write_tum_mono(tmp_path / SEQ, {i: grey() for i in TIMES}, TIMES, POSES)
    return tmp_path


def data_config(target="[32,64]", *extra):
    return load_pipeline_config(None, ["data.layout=tum-mono", f"data.target_size={target}", *extra]).data


def test_inverse_of_a_known_response():
    table = inverse_response(255.0 * (np.arange(256) / 255.0) ** 2)
    # smallest j with 255 (j/255)^2 >= i + 0.5: G(11) = 0.475 < 0.5 <= G(12) = 0.565, G(113) = 50.07 < 50.5 <= G(114)...
    assert (table[0], table[50], table[100], table[200], table[255]) == (12, 114, 161, 227, 255)
    assert table.dtype == np.uint8 and np.all(np.diff(table.astype(int)) >= 0)
    linear = inverse_response(np.arange(256, dtype=float))  # G(j) = j: every value moves up by one (official rule)
    assert (linear[0], linear[100], linear[254], linear[255]) == (1, 101, 255, 255)


def test_frames_poses_and_scale(dataset):
    reader = open_sequence(dataset, SEQ, data_config("[32,64]", "data.tum_mono.pose_scale=2"))
    assert reader.frame_ids == (1, 2, 3, 4) and not reader.is_stereo  # frame 0: no DSO pose
    pose = reader.pose(2)  # the pose at 5.1000004 goes to image 2 (5.10)
    assert np.allclose(pose[:3, 3], (2.0, 4.0, 6.0))  # (1, 2, 3) x pose_scale 2
    assert np.allclose(pose[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)  # 90 degrees about z
    info = reader.info
    assert info.layout == "tum-mono" and info.gt_depth_frames == info.sparse_depth_frames == 0
    assert info.notes == (
        "1 of 5 images left out: no pose in result.txt",
        "pose translations x 2.0 (data.tum_mono.pose_scale)",
    )
    # centres (0.2, 0, 0), (2, 4, 6), (0.6, 0, 0), (0.8, 0, 0): |(1.8, 4, 6)| + |(1.4, 4, 6)| + 0.2
    assert info.path_length_m == pytest.approx(math.sqrt(55.24) + math.sqrt(53.96) + 0.2, rel=1e-6)


def test_grey_images_cropped_then_mapped_through_the_inverse_response(dataset):
    reader = open_sequence(dataset, SEQ, data_config())
    # 48/64 >= 32/64: box (0, 8, 64, 40), scale 1; target rows 0..15 = source rows 8..23 (50), 16..31 = 200.
    assert reader.crop_box.as_tuple() == (0, 8, 64, 40)
    img = reader.read_image(1)
    assert img.shape == (32, 64, 3) and img.dtype == np.uint8
    assert (img[:16] == 114).all() and (img[16:] == 227).all()  # inverse response of 50 and 200, all 3 channels
    frame = reader.read_frame(1)
    assert frame.gt_inv_depth is None and frame.sparse_inv_depth is None and frame.stereo_image is None


def test_relative_intrinsics(dataset):
    # camera.txt "Pinhole 0.5 0.75 0.5 0.5 0" on 64 x 48: fx 32, fy 36, cx 32, cy 24 pixels.
    k = open_sequence(dataset, SEQ, data_config()).intrinsics
    assert (k[0, 0], k[1, 1], k[0, 2], k[1, 2]) == (32.0, 36.0, 32.0, 16.0)  # box (0, 8, ...), scale 1
    k = open_sequence(dataset, SEQ, data_config("[32,32]")).intrinsics  # box (8, 0, 56, 48), scale 2/3
    assert np.allclose((k[0, 0], k[1, 1], k[0, 2], k[1, 2]), (64 / 3, 24.0, 16.0, 16.0), atol=1e-5)
    (dataset / SEQ / "camera.txt").write_text("0.5 0.75 0.5 0.5 0\n")  # without a model name
    assert open_sequence(dataset, SEQ, data_config()).intrinsics[0, 0] == 32.0


@pytest.mark.parametrize(
    "file, text, message",
    [
        ("result.txt", "5.3 0 0 0 0 0 0 1\n", "result.txt:1: no image time within 0.001 s of pose time 5.300000"),
        ("camera.txt", "Pinhole 500 500 320 240 0\n", "are not relative to the image size"),
        ("pcalib.txt", "1 2 3\n", "expected 256 response values, got 3"),
        ("times.txt", "00000 5.0 10\n00001 4.0 10\n", "times.txt:2: ids and times must increase"),
    ],
)
def test_bad_files_name_file_and_line(dataset, file, text, message):
    (dataset / SEQ / file).write_text(text)
    with pytest.raises(DatasetError) as exc:
        open_sequence(dataset, SEQ, data_config())
    assert message in str(exc.value)


def test_a_pose_without_its_image_is_an_error(dataset):
    (dataset / SEQ / "images" / "00003.jpg").unlink()
    with pytest.raises(DatasetError, match="frame 3 has a pose but no image"):
        open_sequence(dataset, SEQ, data_config())
