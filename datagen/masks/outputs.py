"""The output edge of the mask pipeline: writers and readers of layout version 1.

```
OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy   (H, W) bool aux mask, target size
OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy (H, W) bool undecided pixels (export.ignore_mask)
OUT/sequences/<seq>/index_mask.json              {"168": true, ...}, one key per frame processed
OUT/sequences/<seq>/aux/<frame:06d>.json         every instance and its decision
OUT/sequences/<seq>/aux/<frame:06d>.png          preview grid
OUT/summary.json                                 run summary
OUT/record.json                                  what the exports wrote (datagen.masks.record)
```

The first two are exactly what the official MonoRec loader
(``return_mvobj_mask``, ``use_index_mask=("index_mask",)``) and its
``preprocess_kitti_mvobj_index_mask.py`` read; docs/mask-layout.md says how.

Every file is written atomically (:func:`base.files.write_bytes_atomic`):
a final name never holds a partial file. Output is
byte-deterministic: ``np.save`` of a bool array, JSON with sorted keys (the
index mask sorted by frame id), floats rounded to :data:`FLOAT_DIGITS`
decimals, PNGs from OpenCV's encoder with fixed settings.

What ``summary.json`` holds, and its writer and reader, are
:mod:`datagen.masks.summary`; this module only says where it lives
(:func:`summary_path`).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import cv2
import numpy as np

from base import write_bytes_atomic
from datagen.stages.types import InstanceRecord, MatchResult, TrackMatch

LAYOUT_VERSION = 1
AUX_SCHEMA_VERSION = 1
SEQUENCES_DIR = "sequences"
MASK_DIR = "mvobj_mask"  # the official loader's folder name
IGNORE_DIR = "mvobj_ignore"  # pixels of undecided instances (export.ignore_mask), beside MASK_DIR
INDEX_MASK_NAME = "index_mask"  # use_index_mask=("index_mask",) reads index_mask.json
AUX_DIR = "aux"
SUMMARY_FILE = "summary.json"
FLOAT_DIGITS = 6  # decimals kept in JSON floats (ratios, IoUs, scores, seconds)
PNG_COMPRESSION = 3  # OpenCV's default, fixed here so previews are reproducible

PathLike = Union[str, Path]


# ------------------------------------------------------------------- paths


def sequence_dir(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>``."""
    if not sequence or sequence in (".", "..") or "/" in sequence or "\\" in sequence:
        raise ValueError(f"not a valid sequence name: {sequence!r}")
    return Path(out) / SEQUENCES_DIR / sequence


def _frame_name(frame_id: int, suffix: str) -> str:
    if isinstance(frame_id, bool) or int(frame_id) != frame_id or frame_id < 0:
        raise ValueError(f"frame id must be a non-negative integer, got {frame_id!r}")
    return f"{int(frame_id):06d}{suffix}"


def mask_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy``."""
    return sequence_dir(out, sequence) / MASK_DIR / _frame_name(frame_id, ".npy")


def ignore_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy``: (H, W) bool, the pixels of undecided instances."""
    return sequence_dir(out, sequence) / IGNORE_DIR / _frame_name(frame_id, ".npy")


def index_mask_path(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>/index_mask.json``."""
    return sequence_dir(out, sequence) / f"{INDEX_MASK_NAME}.json"


def aux_json_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/aux/<frame:06d>.json``."""
    return sequence_dir(out, sequence) / AUX_DIR / _frame_name(frame_id, ".json")


def preview_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/aux/<frame:06d>.png``."""
    return sequence_dir(out, sequence) / AUX_DIR / _frame_name(frame_id, ".png")


def summary_path(out: PathLike) -> Path:
    """``OUT/summary.json``."""
    return Path(out) / SUMMARY_FILE


def canonical_json(obj: Any) -> str:
    """Deterministic JSON text: floats rounded, NaN refused, one trailing newline.

    Mapping keys are sorted unless the mapping is the index mask (whose keys
    are written in frame order by :func:`write_index_mask`).
    """
    return json.dumps(_canonical(obj), sort_keys=True, indent=1, allow_nan=False, ensure_ascii=True) + "\n"


def _canonical(obj: Any) -> Any:
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise ValueError(f"cannot write a non-finite number to JSON: {value}")
        value = round(value, FLOAT_DIGITS)
        return 0.0 if value == 0 else value  # no "-0.0"
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def read_json(path: Path, what: str) -> Any:
    """The JSON document at ``path``; errors name the file and ``what`` it should be.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not valid JSON.
    """
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: {what} not found") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: {what} is not valid JSON: {exc}") from None


# ------------------------------------------------------------------ masks


def write_mask(
    out: PathLike, sequence: str, frame_id: int, mask: np.ndarray, target_hw: Optional[tuple[int, int]] = None
) -> Path:
    """Write the aux mask of a frame as an (H, W) bool ``.npy`` (see :func:`mask_bytes`)."""
    return write_bytes_atomic(mask_path(out, sequence, frame_id), mask_bytes(mask, target_hw))


def mask_bytes(mask: np.ndarray, target_hw: Optional[tuple[int, int]] = None) -> bytes:
    """The ``.npy`` bytes of an aux mask (``OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy``).

    Args:
        mask: (H, W) bool (or 0/1 integers), the union of accepted instances.
        target_hw: when given, the mask must have this shape.
    """
    return _bool_map_bytes(mask, target_hw)


def write_ignore(
    out: PathLike, sequence: str, frame_id: int, ignore: np.ndarray, target_hw: Optional[tuple[int, int]] = None
) -> Path:
    """Write the ignore mask of a frame (``mvobj_ignore``) as an (H, W) bool ``.npy`` (see :func:`ignore_bytes`)."""
    return write_bytes_atomic(ignore_path(out, sequence, frame_id), ignore_bytes(ignore, target_hw))


def ignore_bytes(ignore: np.ndarray, target_hw: Optional[tuple[int, int]] = None) -> bytes:
    """The ``.npy`` bytes of an ignore mask (``OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy``).

    Args:
        ignore: (H, W) bool, the pixels of the frame's undecided instances that
            are not in its aux mask (:func:`datagen.stages.matching.undecided_pixels`).
        target_hw: when given, the mask must have this shape.
    """
    return _bool_map_bytes(ignore, target_hw)


def read_ignore(out: PathLike, sequence: str, frame_id: int) -> np.ndarray:
    """(H, W) bool ignore mask of a frame."""
    return load_mask_file(ignore_path(out, sequence, frame_id))


def _bool_map_bytes(mask: np.ndarray, target_hw: Optional[tuple[int, int]]) -> bytes:
    """``np.save`` bytes of an (H, W) bool map; 0/1 integers are accepted."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {mask.shape}")
    if target_hw is not None and mask.shape != tuple(target_hw):
        raise ValueError(f"mask is {mask.shape}, the target size is {tuple(target_hw)}")
    if mask.dtype != bool:
        if not np.issubdtype(mask.dtype, np.integer) or not np.isin(mask, (0, 1)).all():
            raise ValueError(f"mask must be bool or 0/1 integers, got {mask.dtype}")
        mask = mask.astype(bool)
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(mask), allow_pickle=False)
    return buf.getvalue()


def read_mask(out: PathLike, sequence: str, frame_id: int) -> np.ndarray:
    """(H, W) bool aux mask of a frame (0/1 files are accepted too)."""
    return load_mask_file(mask_path(out, sequence, frame_id))


def load_mask_file(path: PathLike) -> np.ndarray:
    """Read one ``mvobj_mask`` file as (H, W) bool; raises naming the file."""
    path = Path(path)
    try:
        mask = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: mask not found") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not a mask .npy file: {exc}") from None
    if mask.ndim != 2 or not (mask.dtype == bool or np.isin(mask, (0, 1)).all()):
        raise ValueError(f"{path}: expected an (H, W) bool or 0/1 mask, got {mask.shape} {mask.dtype}")
    return mask.astype(bool, copy=False)


def list_masks(out: PathLike, sequence: str) -> dict[int, Path]:
    """Frame id -> mask file for every ``mvobj_mask/<frame>.npy`` of a sequence, by frame id."""
    folder = sequence_dir(out, sequence) / MASK_DIR
    if not folder.is_dir():
        return {}
    found = {int(p.stem): p for p in folder.glob("*.npy") if p.stem.isdigit()}
    return dict(sorted(found.items()))


# ------------------------------------------------------------ index mask


def write_index_mask(out: PathLike, sequence: str, has_moving_object: Mapping[int, bool]) -> Path:
    """Write ``index_mask.json`` (see :func:`index_mask_bytes`)."""
    return write_bytes_atomic(index_mask_path(out, sequence), index_mask_bytes(has_moving_object))


def index_mask_bytes(has_moving_object: Mapping[int, bool]) -> bytes:
    """The bytes of ``index_mask.json``: ``{"<frame id>": true/false}``, sorted by frame id.

    Args:
        out: the output root; the file is ``OUT/sequences/<seq>/index_mask.json``.
        sequence: the sequence name.
        has_moving_object: frame id -> whether its aux mask is non-empty, one
            entry per frame processed. Keys are written as ``str(int(frame_id))``
            (no zero padding), as the official loader looks them up.
    """
    entries = {}
    for frame_id in sorted(int(k) for k in has_moving_object):
        _frame_name(frame_id, "")  # validates the id
        entries[str(frame_id)] = bool(has_moving_object[frame_id])
    # Not canonical_json: its sort_keys would order "10" before "9".
    return (json.dumps(entries, indent=1, allow_nan=False) + "\n").encode()


def read_index_mask(out: PathLike, sequence: str) -> dict[int, bool]:
    """Frame id -> has a moving object, from ``index_mask.json``."""
    path = index_mask_path(out, sequence)
    data = read_json(path, "index mask")
    if not isinstance(data, dict) or not all(k.isdigit() and isinstance(v, bool) for k, v in data.items()):
        raise ValueError(f'{path}: expected {{"<frame id>": true/false, ...}}')
    return {int(k): v for k, v in sorted(data.items(), key=lambda kv: int(kv[0]))}


def index_mask_from_masks(out: PathLike, sequence: str) -> dict[int, bool]:
    """Rebuild the index from the mask files (what the official preprocessing script does)."""
    return {frame_id: bool(load_mask_file(p).any()) for frame_id, p in list_masks(out, sequence).items()}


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
    records = [_record(r) for r in result.records]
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
    """Write ``aux/<frame>.png`` from an (h, w, 3) uint8 RGB image (:mod:`datagen.masks.previews`)."""
    return write_bytes_atomic(preview_path(out, sequence, frame_id), preview_bytes(image, frame_id))


def preview_bytes(image: np.ndarray, frame_id: int) -> bytes:
    """The PNG bytes of a preview, from an (h, w, 3) uint8 RGB image."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"preview must be (h, w, 3) uint8 RGB, got {image.shape} {image.dtype}")
    ok, encoded = cv2.imencode(
        ".png", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION]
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
