"""The point-cloud record in OUT (datagen/out/cloud_record.py)."""

from pathlib import Path

from datagen.cloud.static_depth import DepthCounts
from datagen.out.cloud_record import read_cloud_record, write_cloud_record
from datagen.out.names import cloud_record_path
from monorec.cloud_fusion import CloudResult
from monorec.pointcloud import CloudOptions


def test_record_round_trip(tmp_path):
    assert read_cloud_record(tmp_path) is None
    result = CloudResult("00", (3, 4, 5), points=10, offered=12, seconds=1.5)
    write_cloud_record(tmp_path, result, DepthCounts(), CloudOptions(voxel=0.1), Path("c.ply"), None, "abc")
    doc = read_cloud_record(tmp_path)
    assert doc["frames"] == [3, 5] and doc["frame_count"] == 3 and doc["points"] == 10 and doc["offered"] == 12
    assert doc["options"]["voxel"] == 0.1 and doc["preview"] is None and doc["ply"] == str(Path("c.ply").resolve())
    cloud_record_path(tmp_path).write_text('{"schema_version": 99}')
    assert read_cloud_record(tmp_path) is None
