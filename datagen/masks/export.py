"""The export stages of ``build-masks``: each keyframe's files, in parallel, then each sequence's index.

* ``export`` (per frame): inputs the match of t (for previews also the
  instances, depth and moving of t, for ``export.ignore_mask`` its
  instances); writes ``mvobj_mask/<t>.npy``, ``aux/<t>.json``,
  ``aux/<t>.png`` and ``mvobj_ignore/<t>.npy``; returns :func:`export_result`.
* ``index`` (per sequence): inputs the export of every frame (optional);
  writes ``index_mask.json``; returns counts and the file's entry.

The export of one frame is one task, so the files of a sequence are
written by every worker at once; the per-sequence task only reads the
per-frame results (a few hundred bytes each) and writes ``index_mask.json``.

Each result lists the files its task wrote with their sizes and SHA-256
(:func:`datagen.out.record.write_files`): the run's record of OUT is built
from them, and a rerun checks OUT against it (:mod:`datagen.out.record`).
To add a per-frame output file, add its path and bytes in :func:`frame_files`:
writing, recording and checking follow.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from base import config_hash
from datagen.config import PipelineConfig
from datagen.out import aux_files, mask_files, names
from datagen.out.record import write_files
from datagen.run_resources import sequence_reader
from datagen.stages.matching import undecided_pixels
from datagen.stages.types import FrameDecision

EXPORT_STAGE = "export"
INDEX_STAGE = "index"
OUTPUT_STAGES = (EXPORT_STAGE, INDEX_STAGE)  # the stages that write into OUT
DECISIONS = ("moving", "static", "undecided")


def backends(config: PipelineConfig) -> dict[str, str]:
    """Backend names of the run (recorded in aux files and the summary)."""
    return {
        "instances": config.instances.backend,
        "depth": config.depth.backend,
        "perceptual": config.perceptual.backend,
    }


def thresholds(config: PipelineConfig) -> dict[str, float]:
    """t1, t2 (in the perceptual backend's units) and t3."""
    section = config.perceptual.vgg16 if config.perceptual.backend == "vgg16" else config.perceptual.ssim
    return {
        "stereo": section.stereo_threshold,
        "temporal": section.temporal_threshold,
        "depth_ratio": config.moving.depth_ratio_threshold,
    }


def frame_files(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> dict[Path, bytes]:
    """Every file the export writes for one keyframe: absolute path -> bytes.

    ``mvobj_mask/<frame>.npy`` and ``aux/<frame>.json`` always, the preview
    ``aux/<frame>.png`` when ``export.previews`` is on, the ignore mask
    ``mvobj_ignore/<frame>.npy`` (pixels of undecided instances) when
    ``export.ignore_mask`` is on.
    """
    cfg = ctx.config
    out = Path(ctx.out_dir)
    decision: FrameDecision = inputs[("match", frame_id)]
    extra = {"backends": backends(cfg), "config_hash": config_hash(cfg)}
    doc = aux_files.aux_document(sequence, frame_id, decision.result, decision.previous, decision.next, extra)
    files = {
        names.mask_path(out, sequence, frame_id): mask_files.mask_bytes(decision.result.mask, cfg.data.target_size),
        names.aux_json_path(out, sequence, frame_id): aux_files.aux_bytes(doc),
    }
    if cfg.export.ignore_mask:
        ignore = undecided_pixels(decision.result, inputs[("instances", frame_id)])
        files[names.ignore_path(out, sequence, frame_id)] = mask_files.ignore_bytes(ignore, cfg.data.target_size)
    if cfg.export.previews:
        image = preview(ctx, sequence, frame_id, decision, inputs)
        files[names.preview_path(out, sequence, frame_id)] = aux_files.preview_bytes(image, frame_id)
    return files


def export_result(frame_id: int, decision: FrameDecision, files: Mapping[str, dict]) -> dict:
    """What the export task of a frame returns (and the cache keeps).

    ``{"frame", "has_moving_object", "counts": {"instances", "moving",
    "static", "undecided"}, "files": {name: {"size", "sha256"}}}``.
    """
    records = decision.result.records
    counts = {"instances": len(records), **{d: sum(r.decision == d for r in records) for d in DECISIONS}}
    return {
        "frame": int(frame_id),
        "has_moving_object": bool(decision.result.has_moving_object),
        "counts": counts,
        "files": dict(files),
    }


def compute_export(ctx: Any, sequence: str, frame_id: int, inputs: Mapping) -> dict:
    """Write one keyframe's files into OUT (:func:`frame_files`); return :func:`export_result`."""
    files = write_files(ctx.out_dir, frame_files(ctx, sequence, frame_id, inputs))
    return export_result(frame_id, inputs[("match", frame_id)], files)


def compute_index(ctx: Any, sequence: str, frame_id: None, inputs: Mapping) -> dict:
    """Write ``index_mask.json`` from the export results of the frames exported.

    Returns ``{"frames", "moving_frames", "files": {name: {"size", "sha256"}}}``.
    """
    out = Path(ctx.out_dir)
    index = {f: bool(inputs[(s, f)]["has_moving_object"]) for s, f in sorted(inputs) if s == EXPORT_STAGE}
    files = write_files(out, {names.index_mask_path(out, sequence): mask_files.index_mask_bytes(index)})
    return {"frames": len(index), "moving_frames": int(sum(index.values())), "files": files}


def preview(ctx: Any, sequence: str, frame_id: int, decision: FrameDecision, inputs: Mapping) -> np.ndarray:
    """The labelled preview grid of one keyframe."""
    from datagen.masks.previews import preview_grid

    cfg = ctx.config
    t = thresholds(cfg)
    return preview_grid(
        sequence_reader(ctx, sequence).read_image(frame_id),
        inputs[("instances", frame_id)],
        decision.result.records,
        inputs[("depth", frame_id)],
        inputs[("moving", frame_id)],
        stereo_threshold=t["stereo"],
        temporal_threshold=t["temporal"],
        ratio_threshold=t["depth_ratio"],
        inv_depth_range=tuple(cfg.cost_volume.inv_depth_min_max),
        title=f"{sequence} / {frame_id:06d}",
    )


def result_files(result: Optional[Mapping]) -> dict[str, dict]:
    """The files an export or index result lists (``{}`` for none)."""
    return dict((result or {}).get("files", {}))
