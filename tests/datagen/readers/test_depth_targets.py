"""LiDAR and DVSO encodings decode to inverse depth and scatter into the target grid."""

import numpy as np
from PIL import Image

from datagen.readers.crop_resize import compute_crop_box
from datagen.readers.depth_targets import (
    decode_dvso,
    decode_lidar,
    decode_tum_depth,
    dvso_inverse_depth,
    encode_dvso,
    encode_lidar,
    encode_tum_depth,
    lidar_inverse_depth,
)


def save16(path, arr):
    Image.fromarray(arr.astype(np.uint16)).save(path)


def test_lidar_png_gives_256_over_v(tmp_path):
    raw = np.zeros((64, 128), np.uint16)
    raw[10, 20] = 2560  # 10 m
    raw[30, 40] = 512  # 2 m
    save16(tmp_path / "d.png", raw)
    box = compute_crop_box((64, 128), (64, 128))
    inv = lidar_inverse_depth(tmp_path / "d.png", box, (64, 128))
    assert inv[10, 20] == np.float32(0.1) and inv[30, 40] == np.float32(0.5)
    assert np.count_nonzero(inv) == 2


def test_dvso_round_trip_same_resolution(tmp_path):
    inv = np.zeros((64, 128))
    inv[5, 7] = 1 / 4.0
    inv[50, 100] = 1 / 60.0
    fx = 61.0
    save16(tmp_path / "s.png", encode_dvso(inv, fx))
    box = compute_crop_box((64, 128), (64, 128))
    out = dvso_inverse_depth(tmp_path / "s.png", box, (64, 128), (64, 128), fx)
    np.testing.assert_allclose(out[[5, 50], [7, 100]], [0.25, 1 / 60.0], rtol=1e-3)


def test_dvso_png_at_another_resolution_scales_indices(tmp_path):
    # DVSO PNG at half the image resolution: pixel (r, c) stands for (2r, 2c).
    raw = np.zeros((32, 64), np.uint16)
    raw[8, 16] = 1000
    save16(tmp_path / "s.png", raw)
    box = compute_crop_box((64, 128), (64, 128))
    out = dvso_inverse_depth(tmp_path / "s.png", box, (64, 128), (64, 128), 61.0)
    assert out[16, 32] > 0 and np.count_nonzero(out) == 1
    assert out[16, 32] == np.float32(128 * 1000 / (0.54 * 61.0 * 65535))


def test_lidar_encoding_round_trips_and_marks_unknown():
    depth = np.array([[0.0, 1.0, 12.3456], [80.0, 254.9, 300.0]])
    png = encode_lidar(depth)
    assert png.dtype == np.uint16
    assert png[0, 0] == 0 and png[1, 2] == 0  # sky, beyond 255 m
    known = png > 0
    back = 1.0 / decode_lidar(png[known].astype(np.float64))
    assert np.all(np.abs(back - depth[known]) <= 0.5 / 256 + 1e-12)


def test_dvso_encoding_round_trips_inverse_depth():
    fx, width = 489.2, 512
    inv = np.zeros((1, width))
    inv[0, :4] = [0.0, 1 / 3.0, 1 / 20.0, 1 / 200.0]
    v = encode_dvso(inv, fx)
    assert v.dtype == np.uint16 and v[0, 0] == 0 and np.all(v[0, 1:4] > 0)
    back = decode_dvso(v.astype(np.float64), fx, width)
    step = width / (0.54 * fx * 65535)  # one code in inverse depth
    assert np.all(np.abs(back - inv) <= step / 2 + 1e-12)


def test_tum_depth_encoding_is_depth_times_5000_over_1035():
    values = encode_tum_depth(np.array([1.035, 2.07, 0.0, -1.0, 20.0]))
    assert values.tolist() == [5000, 10000, 0, 0, 0]  # 20 m needs 96618 > 65535: unknown
    inv = decode_tum_depth(np.array([5000.0, 10000.0]))
    assert np.allclose(inv, [1 / 1.035, 1 / 2.07])
    assert np.allclose(decode_tum_depth(np.array([5000.0]), metres_per_value=1 / 5000), [1.0])  # no correction
