"""Cache files of the ``build-masks`` stages: how each stage result is saved and loaded.

The stage specs of :mod:`datagen.masks.pipeline` name these functions as their
``save`` and ``load``; the workflows engine calls them on the run's cache
files (``<work>/<sequence>/<stage>/<frame>-<key>.npz``, :func:`workflows.cache.result_path`).
Every array file is an ``.npz`` read back with ``allow_pickle=False``; per stage, its saver, file and keys:

* instances: :func:`save_instances`, compressed npz: ``masks`` (N, H, ceil(W / 8)) uint8, the
  (N, H, W) bool masks with each row's bits packed (``np.packbits`` along W: eight times less to
  compress), ``classes`` (N,) str, ``scores`` (N,) float32, ``ids`` (N,) int64, ``hw`` (2,) int64 (H, W).
* depth: :func:`save_depth`, npz: one key per :class:`~datagen.stages.types.DepthMaps`
  field: ``temporal``, ``temporal_valid``, ``static``, ``static_valid``.
* moving: :func:`save_moving`, npz: one key per :class:`~datagen.stages.types.MovingEvidence`
  field: ``stereo_error``, ``stereo_valid``, ``temporal_error``, ``temporal_valid``,
  ``depth_ratio``, ``ratio_valid``, ``moving``, ``evidence``.
* match: :func:`save_decision`, npz: ``mask`` (H, W) bool; ``aux`` 0-d str, the JSON of
  :func:`datagen.out.aux_files.aux_document` (instance records and ``neighbours``).
* links: :func:`save_links`, npz: one key per :class:`~datagen.stages.track_pooling.FrameLinks`
  field (``classes`` (N,) str; ``next_iou`` (N, M) float64, (N, 0) with ``has_next`` False when None).
* tracks: :func:`save_tracks`, text: one line per keyframe, ``<t>`` TAB the JSON ``{"instances": [records],
  "prev", "next"}``, the records as in aux documents (:func:`datagen.out.aux_files.record_documents`).
* export: :func:`save_json`, JSON: the export's counters, sorted keys.

The match result reuses the aux document (read back with
:func:`datagen.out.aux_files.records_from_aux`), so instance records have one
serialisation. Its sequence and frame id are left blank ("" and 0): nothing
reads them back, and the export writes the real ones to ``aux/<frame>.json``.

**Atomicity is not handled here.** The engine (``workflows.task_runner``) hands
each saver a temporary path from :func:`base.files.atomic_path`, which
fsyncs the file and renames it over the cache name, so a cache name never
holds a partial file. What the savers must do is write exactly the path they
are given (no suffix appended: see :func:`_save_arrays`), and write the same
bytes for the same result. The pipeline's final outputs are another matter:
:mod:`datagen.out` writes those atomically itself.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Iterator, Mapping, Optional

import numpy as np

from datagen.out import aux_files
from datagen.stages.track_pooling import FrameLinks
from datagen.stages.types import DepthMaps, FrameDecision, InstanceRecord, Instances, MatchResult, MovingEvidence

ChunkDecisions = dict[int, tuple[tuple[InstanceRecord, ...], Optional[int], Optional[int]]]


def _save_arrays(path: Path, **arrays: np.ndarray) -> None:
    """Write ``arrays`` as an uncompressed ``.npz`` at exactly ``path``."""
    # An explicit file object: np.savez would append ".npz" to a name without it.
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz``, read into memory (the file is closed on return)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def save_instances(result: Instances, path: Path) -> None:
    """Write the instances as a compressed ``.npz`` (keys in the module docstring)."""
    buf = io.BytesIO()
    # Masks are mostly zeros: compressed they are a few kB instead of N*H*W bytes.
    np.savez_compressed(
        buf,
        masks=np.packbits(result.masks, axis=-1),
        classes=np.array(result.classes, dtype=str),
        scores=result.scores,
        ids=result.ids,
        hw=np.array(result.masks.shape[1:], np.int64),
    )
    Path(path).write_bytes(buf.getvalue())


def load_instances(path: Path) -> Instances:
    """The instances :func:`save_instances` wrote."""
    a = _load_arrays(path)
    n, (h, w) = len(a["ids"]), a["hw"]
    masks = np.unpackbits(a["masks"].reshape(n, h, (int(w) + 7) // 8), axis=-1, count=int(w)).astype(bool)
    return Instances(masks, tuple(str(c) for c in a["classes"]), a["scores"], a["ids"])


def save_depth(result: DepthMaps, path: Path) -> None:
    """Write D_t, D_t^S and their valid maps, one npz key per field."""
    _save_arrays(path, **{k: getattr(result, k) for k in DepthMaps.__dataclass_fields__})


def load_depth(path: Path) -> DepthMaps:
    """The depth maps :func:`save_depth` wrote."""
    return DepthMaps(**_load_arrays(path))


def save_moving(result: MovingEvidence, path: Path) -> None:
    """Write the three criteria and the moving/evidence maps, one npz key per field."""
    _save_arrays(path, **{k: getattr(result, k) for k in MovingEvidence.__dataclass_fields__})


def load_moving(path: Path) -> MovingEvidence:
    """The evidence :func:`save_moving` wrote."""
    return MovingEvidence(**_load_arrays(path))


def save_decision(result: FrameDecision, path: Path) -> None:
    """Write the aux mask and the aux document (records, neighbours) of one keyframe."""
    doc = aux_files.aux_document("", 0, result.result, result.previous, result.next)
    _save_arrays(path, mask=result.result.mask, aux=np.array(json.dumps(doc, allow_nan=False)))


def load_decision(path: Path) -> FrameDecision:
    """The decision :func:`save_decision` wrote."""
    a = _load_arrays(path)
    doc = json.loads(str(a["aux"]))
    result = MatchResult(a["mask"], aux_files.records_from_aux(doc))
    return FrameDecision(result, doc["neighbours"]["prev"], doc["neighbours"]["next"])


def save_links(result: FrameLinks, path: Path) -> None:
    """Write one frame's summary for the match (keys in the module docstring)."""
    n = len(result.ids)
    _save_arrays(
        path,
        frame_id=np.array(result.frame_id, np.int64),
        ids=result.ids,
        classes=np.array(result.classes, dtype=str),
        scores=result.scores,
        pixels=result.pixels,
        evidence_pixels=result.evidence_pixels,
        moving_pixels=result.moving_pixels,
        next_iou=np.zeros((n, 0)) if result.next_iou is None else result.next_iou,
        has_next=np.array(result.next_iou is not None),
    )


def load_links(path: Path) -> FrameLinks:
    """The summary :func:`save_links` wrote."""
    a = _load_arrays(path)
    return FrameLinks(
        frame_id=int(a["frame_id"]),
        ids=a["ids"],
        classes=tuple(str(c) for c in a["classes"]),
        scores=a["scores"],
        pixels=a["pixels"],
        evidence_pixels=a["evidence_pixels"],
        moving_pixels=a["moving_pixels"],
        next_iou=a["next_iou"] if bool(a["has_next"]) else None,
    )


def save_tracks(result: ChunkDecisions, path: Path) -> None:
    """Write a chunk's decisions: per keyframe, one line: ``<t>``, a tab, the JSON of its records and neighbours."""
    lines = [
        f"{f}\t"
        + json.dumps({"instances": aux_files.record_documents(records), "prev": prev, "next": nxt}, allow_nan=False)
        for f, (records, prev, nxt) in sorted(result.items())
    ]
    Path(path).write_text("".join(line + "\n" for line in lines))


def load_tracks(path: Path) -> Mapping[int, tuple]:
    """The decisions :func:`save_tracks` wrote; a keyframe's line is parsed when it is read (each reads its own)."""
    return _TrackLines(Path(path).read_text())


class _TrackLines(Mapping):
    """keyframe -> (records, previous, next), from the lines of a tracks file, each parsed on first read."""

    def __init__(self, text: str):
        self._lines = dict(line.split("\t", 1) for line in text.splitlines())

    def __getitem__(self, frame: int) -> tuple:
        doc = json.loads(self._lines[str(frame)])
        return aux_files.records_from_aux(doc), doc["prev"], doc["next"]

    def __iter__(self) -> Iterator[int]:
        return (int(f) for f in self._lines)

    def __len__(self) -> int:
        return len(self._lines)


def save_json(result: dict, path: Path) -> None:
    """Write the export's counters as JSON with sorted keys."""
    Path(path).write_text(json.dumps(result, sort_keys=True, allow_nan=False))


def load_json(path: Path) -> dict:
    """The counters :func:`save_json` wrote."""
    return json.loads(Path(path).read_text())
