"""The streaming PLY writer, voxel down-sampling and the reader (monorec/ply.py), checked with plyfile."""

import numpy as np
import pytest
from plyfile import PlyData

from monorec.ply import PlyWriter, VoxelFilter, read_ply


def batch(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-50, 50, (n, 3)).astype(np.float32), rng.integers(0, 256, (n, 3), dtype=np.uint8)


def test_written_cloud_reads_back_with_plyfile(tmp_path):
    path = tmp_path / "c.ply"
    (p1, c1), (p2, c2) = batch(100, 0), batch(57, 1)
    with PlyWriter(path) as writer:
        assert writer.add(p1, c1) == 100 and writer.add(p2, c2) == 57
        assert not path.exists()  # only the body file exists while writing
    ply = PlyData.read(str(path))
    assert ply.text is False and ply.byte_order == "<"
    v = ply["vertex"]
    assert [p.name for p in v.properties] == ["x", "y", "z", "red", "green", "blue"]
    assert v["x"].dtype == np.float32 and v["red"].dtype == np.uint8 and v.count == 157
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], 1), np.concatenate([p1, p2]))
    np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1), np.concatenate([c1, c2]))
    mine = read_ply(path)
    np.testing.assert_array_equal(mine["z"], v["z"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.ply"]  # no temporary file left


def test_empty_cloud_is_a_valid_file(tmp_path):
    with PlyWriter(tmp_path / "e.ply"):
        pass
    assert PlyData.read(str(tmp_path / "e.ply"))["vertex"].count == 0 and len(read_ply(tmp_path / "e.ply")) == 0


def test_failure_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError), PlyWriter(tmp_path / "f.ply") as writer:
        writer.add(*batch(10, 0))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_bad_batches_are_refused(tmp_path):
    with PlyWriter(tmp_path / "b.ply") as writer:
        with pytest.raises(ValueError):
            writer.add(np.zeros((3, 2), np.float32), np.zeros((3, 2), np.uint8))
        with pytest.raises(ValueError):
            writer.add(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))


def test_voxel_filter_keeps_the_first_point_of_each_voxel_across_batches(tmp_path):
    voxel = VoxelFilter(0.5)
    first = np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [1.0, 0.0, 0.0], [-0.1, 0, 0]], np.float32)
    assert voxel.select(first).tolist() == [0, 2, 3]  # [0.2...] shares the voxel of [0.1...]; -0.1 is its own
    second = np.array([[0.4, 0.4, 0.4], [5.0, 5.0, 5.0], [5.1, 5.1, 5.1]], np.float32)
    assert voxel.select(second).tolist() == [1]
    assert len(voxel) == 4
    with pytest.raises(ValueError):
        VoxelFilter(0.001).select(np.array([[2000.0, 0, 0]], np.float32))
    path = tmp_path / "v.ply"
    pts, cols = batch(5000, 2)
    with PlyWriter(path, voxel=10.0) as writer:
        writer.add(pts, cols)
        writer.add(pts, cols)  # every voxel is taken: nothing more is written
    keys = np.unique(np.floor(pts / 10.0), axis=0)
    assert writer.count == len(keys) and writer.offered == 10000
    assert PlyData.read(str(path))["vertex"].count == len(keys)


def test_read_ply_refuses_other_files(tmp_path):
    other = tmp_path / "o.ply"
    other.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
    with pytest.raises(ValueError, match="o.ply"):
        read_ply(other)
