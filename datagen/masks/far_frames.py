"""The reading edge of far evidence (``moving.far_frames``): which frames beyond t-1 / t+1 the moving stage reads.

:func:`far_ids` names them, :func:`read_far_views` reads them (with their
poses) for :func:`datagen.stages.moving_far.far_evidence`, and
:func:`far_files` lists their images for the moving stage's cache key.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from datagen.config import PipelineConfig
from datagen.run_resources import sequence_reader

if TYPE_CHECKING:
    from datagen.stages.moving_far import FarViews


def far_ids(reader: Any, frame_id: int, config: PipelineConfig) -> list[int]:
    """The frames t-2 .. t-k, t+2 .. t+k (times the dilation) that exist, for ``moving.far_frames: k``."""
    step, available = config.data.dilation, set(reader.frame_ids)
    offsets = [s * o for o in range(2, config.moving.far_frames + 1) for s in (-1, 1)]
    return [frame_id + o * step for o in offsets if frame_id + o * step in available]


def read_far_views(reader: Any, frame_id: int, config: PipelineConfig) -> FarViews:
    """The frames of :func:`far_ids` with their poses, read at the target size."""
    from datagen.stages.moving_far import FarViews  # torch: imported where a stage runs, not by the command

    ids = far_ids(reader, frame_id, config)
    return FarViews(tuple(ids), tuple(reader.read_image(i) for i in ids), tuple(reader.pose(i) for i in ids))


def far_files(ctx: Any, sequence: str, frame_id: int) -> list[Path]:
    """The images of :func:`far_ids` (the moving stage's cache key names them)."""
    reader = sequence_reader(ctx, sequence)
    return [reader.image_path(i) for i in far_ids(reader, frame_id, ctx.config)]
