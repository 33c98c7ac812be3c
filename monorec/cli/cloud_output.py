"""What both pointcloud commands (``datagen pointcloud``, ``monorec pointcloud``) do with a fused cloud:
its preview picture, and the block of lines they print.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from monorec.cloud_fusion import CloudResult, FrameSource
from monorec.cloud_preview import render_preview, write_preview
from monorec.ply import read_ply


def write_cloud_preview(result: CloudResult, ply: Path, preview: Optional[Path]) -> None:
    """Render the cloud at ``ply`` and its camera path to ``preview`` (nothing when None or the cloud has no frame)."""
    if preview is not None and result.frames:
        write_preview(preview, render_preview(read_ply(ply), result.poses))


def cloud_lines(
    result: CloudResult, ply: Path, preview: Optional[Path], source: FrameSource, per_frame: bool = False
) -> list[str]:
    """The lines a pointcloud command prints about its cloud.

    Args:
        result: what the fusion wrote.
        ply: the cloud file.
        preview: its picture (None: none).
        source: the frames' source (its :meth:`~monorec.cloud_fusion.FrameSource.describe` ends the frames line).
        per_frame: also print the seconds per keyframe.
    """
    voxel = f" (of {result.offered} kept, one per voxel)" if result.offered != result.points else ""
    span = f" ({result.frames[0]}-{result.frames[-1]})" if result.frames else ""
    seconds = f"{result.seconds:.1f}"
    if per_frame:
        seconds += f" ({result.seconds / max(len(result.frames), 1):.2f} per frame)"
    lines = [
        f"cloud         {result.points} points{voxel} in {ply}",
        f"frames        {len(result.frames)} keyframes of sequence {result.sequence}{span}{source.describe()}",
        f"seconds       {seconds}",
    ]
    if preview is not None and result.frames:
        lines.append(f"preview       {preview}")
    return lines
