"""The block both pointcloud commands print, and their preview (monorec/cli/cloud_output.py)."""

from __future__ import annotations

import numpy as np

from monorec.cli.cloud_output import cloud_lines, write_cloud_preview
from monorec.cloud_fusion import CloudResult
from monorec.ply import PlyWriter


class Source:
    def describe(self) -> str:
        return "; D_t^S 2 cached, 1 computed"


def test_cloud_lines():
    result = CloudResult("00", [4, 5, 6], points=90, offered=120, seconds=3.0)
    lines = cloud_lines(result, "c.ply", "c.png", Source(), per_frame=True)
    assert lines == [
        "cloud         90 points (of 120 kept, one per voxel) in c.ply",
        "frames        3 keyframes of sequence 00 (4-6); D_t^S 2 cached, 1 computed",
        "seconds       3.0 (1.00 per frame)",
        "preview       c.png",
    ]
    empty = cloud_lines(CloudResult("00", []), "c.ply", "c.png", Source())
    assert empty == [
        "cloud         0 points in c.ply",
        "frames        0 keyframes of sequence 00; D_t^S 2 cached, 1 computed",
        "seconds       0.0",
    ]


def test_preview_only_of_a_cloud_with_frames(tmp_path):
    with PlyWriter(tmp_path / "c.ply") as writer:
        writer.add(np.array([[0.0, 0.0, 5.0], [1.0, 0.0, 6.0]], np.float32), np.full((2, 3), 200, np.uint8))
    write_cloud_preview(CloudResult("00", []), tmp_path / "c.ply", tmp_path / "none.png")
    write_cloud_preview(CloudResult("00", [3], poses=[np.eye(4, dtype=np.float32)]), tmp_path / "c.ply", None)
    assert not (tmp_path / "none.png").exists()
    write_cloud_preview(
        CloudResult("00", [3], poses=[np.eye(4, dtype=np.float32)]), tmp_path / "c.ply", tmp_path / "p.png"
    )
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
