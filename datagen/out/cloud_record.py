"""What the last ``datagen pointcloud`` on a run wrote, recorded in its output folder (``OUT/pointcloud.json``).

The run report (:mod:`datagen.report`) shows the cloud's preview from it::

    {"schema_version": 1, "sequence": "00", "frames": [first, last], "frame_count": 24,
     "points": 612345, "offered": 612345, "ply": "/abs/cloud.ply", "preview": "/abs/cloud.png" or null,
     "options": {"min_depth": 3.0, ...}, "depth": {"cached": 24, "computed": 0}, "seconds": 3.2,
     "config_hash": "..."}
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

from base import write_text_atomic
from datagen.out.json_text import canonical_json, read_json
from datagen.out.names import cloud_record_path

if TYPE_CHECKING:  # types only: the report reads this record and must not load torch for it
    from monorec import CloudOptions, CloudResult

RECORD_SCHEMA_VERSION = 1


def write_cloud_record(
    out: Path,
    result: CloudResult,
    depth: Any,
    options: CloudOptions,
    ply: Path,
    preview: Optional[Path],
    config_hash: str,
) -> Path:
    """Record a fusion's outputs in ``out`` (atomically).

    Args:
        out: the ``build-masks`` output folder.
        result: what the fusion wrote.
        depth: how the frames' D_t^S was found (a dataclass with ``cached`` and ``computed``).
        options: which pixels became points.
        ply, preview: the cloud and its picture (None: none).
        config_hash: the run's config hash.
    """
    doc = {
        "schema_version": RECORD_SCHEMA_VERSION,
        "sequence": result.sequence,
        "frames": [result.frames[0], result.frames[-1]] if result.frames else [],
        "frame_count": len(result.frames),
        "points": result.points,
        "offered": result.offered,
        "ply": str(Path(ply).resolve()),
        "preview": None if preview is None else str(Path(preview).resolve()),
        "options": dataclasses.asdict(options),
        "depth": dataclasses.asdict(depth),
        "seconds": result.seconds,
        "config_hash": config_hash,
    }
    return write_text_atomic(cloud_record_path(out), canonical_json(doc))


def read_cloud_record(out: Path) -> Optional[dict]:
    """The record in ``out``, or None when there is none or it is of another schema version."""
    path = cloud_record_path(out)
    if not path.is_file():
        return None
    doc = read_json(path, "point-cloud record")
    return doc if isinstance(doc, dict) and doc.get("schema_version") == RECORD_SCHEMA_VERSION else None
