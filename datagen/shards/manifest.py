"""``manifest.json``: what a shard folder holds, written last and atomically.

Contents (docs/shards.md): schema version, the config used, the source
dataset, the layout, per shard its file, sample count and SHA-256, and per
sample its shard, index, sequence, frame id, moving flag, moving-pixel and
image-pixel counts and array checksum. Read it with
:func:`monorec.data.load_manifest`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from base import write_json_atomic
from datagen.shards.layout import ShardLayout
from monorec import shard_format as contract

CREATED_BY = "datagen build-shards"


@dataclass(frozen=True)
class SampleRecord:
    """One sample as the manifest lists it."""

    shard: str
    index: int
    sequence: str
    frame_id: int
    moving: bool
    moving_pixels: int
    image_pixels: int
    has_sparse_depth: bool
    has_gt_depth: bool
    sha256: str


@dataclass(frozen=True)
class ShardRecord:
    """One shard file as the manifest lists it."""

    file: str
    samples: int
    sha256: str
    bytes: int
    key: str


def build_manifest(
    *,
    config: Mapping[str, Any],
    dataset: Path,
    layout_name: str,
    sequences: Sequence[dict],
    masks: Optional[Path],
    layout: ShardLayout,
    shards: Sequence[ShardRecord],
    samples: Sequence[SampleRecord],
) -> dict:
    """The manifest as JSON data.

    Args:
        config: the whole config used, as plain data (``base.config.to_plain``).
        dataset: the source dataset root.
        layout_name: ``kitti`` or ``custom``.
        sequences: per sequence ``{"name", "stereo", "frames", "samples", "moving_flag_source"}``.
        masks: the mask folder, or None for ``--no-masks``.
        layout: the datasets every shard holds.
        shards: the shard files, in order.
        samples: every sample, with its shard and index.
    """
    n_sparse = sum(s.has_sparse_depth for s in samples)
    n_gt = sum(s.has_gt_depth for s in samples)
    if n_sparse == 0 and n_gt == 0:
        note = "the dataset has neither sparse nor GT depth: every target is all zeros"
    elif n_sparse == 0:
        note = "no DVSO sparse depth: the sparse (training) target is all zeros; GT depth serves target 'gt' only"
    else:
        note = "sparse target: DVSO inverse depth only (0 elsewhere, no LiDAR); gt target: LiDAR / GT only"
    return {
        "schema_version": contract.SHARD_SCHEMA_VERSION,
        "created_by": CREATED_BY,
        "source": {
            "dataset": str(Path(dataset).resolve()),
            "layout": layout_name,
            "masks": str(Path(masks).resolve()) if masks is not None else None,
            "stereo": layout.stereo,
        },
        "config": dict(config),
        "layout": layout.as_plain(),
        "targets": {
            "sparse_depth_samples": n_sparse,
            "gt_depth_samples": n_gt,
            "samples": len(samples),
            "note": note,
        },
        "sequences": list(sequences),
        "shards": [asdict(s) for s in shards],
        "samples": [asdict(s) for s in samples],
    }


def write_manifest(folder: Path, manifest: Mapping[str, Any]) -> Path:
    """Write ``folder/manifest.json`` atomically; returns its path."""
    path = Path(folder) / contract.MANIFEST_NAME
    write_json_atomic(path, manifest, indent=1)
    return path
