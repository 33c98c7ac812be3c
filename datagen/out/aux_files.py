"""The per-frame records of OUT: ``aux/<frame>.json`` (every instance and its decision) and ``aux/<frame>.png``.

Paths are :mod:`datagen.out.names`'. Every file is written atomically
(:func:`base.files.write_bytes_atomic`). Bytes are deterministic: the JSON of
:func:`datagen.out.json_text.canonical_json`, PNGs from OpenCV's encoder with
fixed settings.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import cv2
import numpy as np

from base import write_bytes_atomic
from datagen.out.json_text import canonical_json, read_json
from datagen.out.names import LAYOUT_VERSION, PathLike, aux_dir, aux_json_path, preview_path
from datagen.stages.types import InstanceRecord, MatchResult, TrackMatch

AUX_SCHEMA_VERSION = 1
PNG_COMPRESSION = 3  # OpenCV's default, fixed here so previews are reproducible
# Run-length deflate: a preview is flat colour-mapped panels, which RLE packs as well as the default strategy
# (1.16 MB instead of 1.18 for a 1120 x 1026 grid) at about 60% of its CPU time (33 ms instead of 52); lossless.
PNG_STRATEGY = cv2.IMWRITE_PNG_STRATEGY_RLE


# --------------------------------------------------------------- aux JSON


def aux_document(
    sequence: str,
    frame_id: int,
    result: MatchResult,
    previous_frame: Optional[int],
    next_frame: Optional[int],
    extra: Optional[Mapping[str, Any]] = None,
) -> dict:
    """The content of ``aux/<frame>.json`` (schema :data:`AUX_SCHEMA_VERSION`).

    Args:
        sequence: the frame's sequence.
        frame_id: the frame's id.
        result: the match stage's result for it.
        previous_frame: the id of the frame before whose instances were used
            for matching (None at the sequence's start).
        next_frame: likewise the frame after (None at the sequence's end).
        extra: more top-level fields (e.g. backend names); must not clash.
    """
    records = record_documents(result.records)
    counts = {d: sum(r["decision"] == d for r in records) for d in ("moving", "static", "undecided")}
    doc = {
        "schema_version": AUX_SCHEMA_VERSION,
        "layout_version": LAYOUT_VERSION,
        "sequence": sequence,
        "frame_id": int(frame_id),
        "neighbours": {"prev": previous_frame, "next": next_frame},
        "has_moving_object": result.has_moving_object,
        "mask_pixels": int(np.count_nonzero(result.mask)),
        "counts": {"instances": len(records), **counts},
        "instances": records,
    }
    for key, value in (extra or {}).items():
        if key in doc:
            raise ValueError(f"extra field {key!r} clashes with a field of the aux document")
        doc[key] = value
    return doc


def record_documents(records: Sequence[InstanceRecord]) -> list[dict]:
    """The ``instances`` list of an aux document: one JSON object per record (read back by :func:`records_from_aux`)."""
    return [_record(r) for r in records]


def _record(r: InstanceRecord) -> dict:
    def match(m, ratio):
        return None if m is None else {"id": int(m[0]), "iou": float(m[1]), "moving_ratio": ratio}

    doc = {
        "id": r.id,
        "class": r.cls,
        "score": r.score,
        "pixels": r.pixels,
        "evidence_pixels": r.evidence_pixels,
        "moving_pixels": r.moving_pixels,
        "moving_ratio": r.moving_ratio,
        "match_prev": match(r.match_prev, r.match_prev_ratio),
        "match_next": match(r.match_next, r.match_next_ratio),
        "mean_ratio": r.mean_ratio,
        "decision": r.decision,
    }
    if r.track is not None:  # only with match.track_frames > 1: today's files are unchanged
        doc["track"] = [{"frame": m.frame, "id": m.id, "iou": m.iou, "moving_ratio": m.moving_ratio} for m in r.track]
    return doc


def write_aux(
    out: PathLike,
    sequence: str,
    frame_id: int,
    result: MatchResult,
    previous_frame: Optional[int],
    next_frame: Optional[int],
    extra: Optional[Mapping[str, Any]] = None,
) -> Path:
    """Write ``aux/<frame>.json`` (see :func:`aux_document`)."""
    doc = aux_document(sequence, frame_id, result, previous_frame, next_frame, extra)
    return write_bytes_atomic(aux_json_path(out, sequence, frame_id), canonical_json(doc).encode())


def aux_bytes(doc: Mapping[str, Any]) -> bytes:
    """The bytes of ``aux/<frame>.json`` for an :func:`aux_document`."""
    return canonical_json(doc).encode()


def read_aux(out: PathLike, sequence: str, frame_id: int) -> dict:
    """The aux document of a frame; raises on an unknown schema version."""
    path = aux_json_path(out, sequence, frame_id)
    doc = read_json(path, "aux record")
    if not isinstance(doc, dict) or doc.get("schema_version") != AUX_SCHEMA_VERSION:
        raise ValueError(f"{path}: not an aux record of schema version {AUX_SCHEMA_VERSION}")
    return doc


def records_from_aux(doc: Mapping[str, Any]) -> tuple[InstanceRecord, ...]:
    """The instance records of an aux document (the inverse of :func:`aux_document`)."""

    def match(m):
        return None if m is None else (int(m["id"]), float(m["iou"]))

    return tuple(
        InstanceRecord(
            id=r["id"],
            cls=r["class"],
            score=r["score"],
            pixels=r["pixels"],
            evidence_pixels=r["evidence_pixels"],
            moving_ratio=r["moving_ratio"],
            match_prev=match(r["match_prev"]),
            match_next=match(r["match_next"]),
            mean_ratio=r["mean_ratio"],
            decision=r["decision"],
            moving_pixels=r["moving_pixels"],
            match_prev_ratio=None if r["match_prev"] is None else r["match_prev"]["moving_ratio"],
            match_next_ratio=None if r["match_next"] is None else r["match_next"]["moving_ratio"],
            track=None
            if "track" not in r
            else tuple(TrackMatch(m["frame"], m["id"], m["iou"], m["moving_ratio"]) for m in r["track"]),
        )
        for r in doc["instances"]
    )


# ---------------------------------------------------------------- previews


def write_preview(out: PathLike, sequence: str, frame_id: int, image: np.ndarray) -> Path:
    """Write ``aux/<frame>.png`` from an (h, w, 3) uint8 RGB image (:func:`datagen.masks.previews.preview_grid`)."""
    return write_bytes_atomic(preview_path(out, sequence, frame_id), preview_bytes(image, frame_id))


def preview_bytes(image: np.ndarray, frame_id: int) -> bytes:
    """The PNG bytes of a preview, from an (h, w, 3) uint8 RGB image."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"preview must be (h, w, 3) uint8 RGB, got {image.shape} {image.dtype}")
    ok, encoded = cv2.imencode(
        ".png",
        np.ascontiguousarray(image[..., ::-1]),
        [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION, cv2.IMWRITE_PNG_STRATEGY, PNG_STRATEGY],
    )
    if not ok:
        raise RuntimeError(f"OpenCV could not encode the preview of frame {frame_id}")
    return encoded.tobytes()


def read_preview(out: PathLike, sequence: str, frame_id: int) -> np.ndarray:
    """(h, w, 3) uint8 RGB preview of a frame."""
    path = preview_path(out, sequence, frame_id)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{path}: preview not found or unreadable")
    return bgr[..., ::-1].copy()


# ---------------------------------------------------------------- listing


def aux_frames(out: PathLike, sequence: str) -> list[int]:
    """Frame ids with an ``aux/<frame>.json``, in order."""
    return _frames_with(out, sequence, "*.json")


def preview_frames(out: PathLike, sequence: str) -> list[int]:
    """Frame ids with an ``aux/<frame>.png``, in order."""
    return _frames_with(out, sequence, "*.png")


def _frames_with(out: PathLike, sequence: str, pattern: str) -> list[int]:
    folder = aux_dir(out, sequence)
    return sorted(int(p.stem) for p in folder.glob(pattern) if p.stem.isdigit()) if folder.is_dir() else []
