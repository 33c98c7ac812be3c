"""One shard: keep the file in the output folder when it is valid for its plan, else write it.

A shard already under its final name is kept when its ``shard_key``
attribute is the plan's, its datasets have the layout's shapes and dtypes,
it holds the planned samples in order and, when the previous manifest knew
it, its SHA-256 is unchanged; anything else (missing, foreign, stale,
damaged) is written again, atomically (:func:`datagen.shards.writer.write_shard`).
The result is the shard's manifest records, which the engine caches
(:func:`save_result`, :func:`load_result`).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterator, Optional

import h5py

from base import sha256_file
from datagen.readers import SequenceReader
from datagen.shards.manifest import CREATED_BY, SampleRecord, ShardRecord
from datagen.shards.masks import read_index_mask_or_none
from datagen.shards.plan import ShardBuild, ShardTask
from datagen.shards.samples import SampleKey, build_sample
from datagen.shards.writer import write_shard
from monorec import shard_format as contract

# The per-sample datasets a kept shard's manifest records are read from.
RECORD_DATASETS = (
    contract.MOVING,
    contract.MOVING_PIXELS,
    contract.HAS_SPARSE,
    contract.HAS_GT,
    contract.FRAME_ID,
    contract.SEQUENCE_INDEX,
    contract.SAMPLE_SHA256,
)


@dataclass(frozen=True)
class ShardResult:
    """A shard in place: its manifest records and whether this task wrote it."""

    shard: ShardRecord
    samples: tuple[SampleRecord, ...]
    rebuilt: bool
    seconds: float


ReaderOf = Callable[[str], SequenceReader]  # sequence name -> its reader in this process


def run_shard_task(build: ShardBuild, task: ShardTask, reader_of: ReaderOf) -> ShardResult:
    """Keep the shard if it is valid for ``task``, else write it (atomically).

    Raises:
        DatasetError: an input fails to decode (the message names the file).
        OSError: the shard cannot be written (e.g. a full disk; the message
            names the shard and the errno).
    """
    start = time.monotonic()
    path = build.out / task.file
    if path.is_file() and not build.force:
        kept = existing_shard(build, task, path)
        if kept is not None:
            shard, records = kept
            return ShardResult(shard, records, False, time.monotonic() - start)
    records: list[SampleRecord] = []
    written = write_shard(
        path,
        _samples(build, task, reader_of, records),
        len(task.samples),
        build.layout,
        {
            "shard_key": task.key,
            "sequences": list(build.sequences),
            "views": build.layout.views,
            "created_by": CREATED_BY,
        },
    )
    records = [SampleRecord(**{**asdict(r), "sha256": c}) for r, c in zip(records, written.checksums)]
    shard = ShardRecord(task.file, written.samples, written.sha256, written.bytes, task.key)
    return ShardResult(shard, tuple(records), True, time.monotonic() - start)


def _samples(build: ShardBuild, task: ShardTask, reader_of: ReaderOf, records: list[SampleRecord]) -> Iterator[dict]:
    """Build the shard's samples one at a time, noting each one's manifest record."""
    flags: dict[str, Optional[dict]] = {}
    h, w = build.layout.target_hw
    for index, s in enumerate(task.samples):
        reader = reader_of(s.sequence)
        if build.masks is not None and s.sequence not in flags:
            flags[s.sequence] = read_index_mask_or_none(build.masks, s.sequence)
        arrays = build_sample(
            reader, s.frame_id, build.layout, build.sequences.index(s.sequence), build.masks, flags.get(s.sequence)
        )
        records.append(_record(task.file, index, s, arrays, h * w))
        yield arrays


def _record(file: str, index: int, s: SampleKey, arrays: dict, pixels: int, sha: str = "") -> SampleRecord:
    return SampleRecord(
        shard=file,
        index=index,
        sequence=s.sequence,
        frame_id=s.frame_id,
        moving=bool(arrays[contract.MOVING]),
        moving_pixels=int(arrays[contract.MOVING_PIXELS]),
        image_pixels=pixels,
        has_sparse_depth=bool(arrays[contract.HAS_SPARSE]),
        has_gt_depth=bool(arrays[contract.HAS_GT]),
        sha256=sha,
    )


def existing_shard(
    build: ShardBuild, task: ShardTask, path: Path
) -> Optional[tuple[ShardRecord, tuple[SampleRecord, ...]]]:
    """The records of a valid existing shard, or None when it must be written again."""
    n = len(task.samples)
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("shard_key") != task.key:
                return None
            contract.check_shard_file(h, path, n, build.layout.manifest_datasets())
            arrays = {name: h[name][()] for name in RECORD_DATASETS}
    except (OSError, KeyError, ValueError):
        return None  # unreadable, foreign or stale: rebuild
    ids = [
        (build.sequences[int(q)], int(f)) for q, f in zip(arrays[contract.SEQUENCE_INDEX], arrays[contract.FRAME_ID])
    ]
    if ids != [(s.sequence, s.frame_id) for s in task.samples]:
        return None
    sha = sha256_file(path)
    if task.expected_sha256 is not None and sha != task.expected_sha256:
        return None  # changed since the manifest was written: corrupt
    h, w = build.layout.target_hw
    records = tuple(
        _record(
            task.file,
            i,
            s,
            {k: arrays[k][i] for k in RECORD_DATASETS},
            h * w,
            arrays[contract.SAMPLE_SHA256][i].decode(),
        )
        for i, s in enumerate(task.samples)
    )
    return ShardRecord(task.file, n, sha, path.stat().st_size, task.key), records


# ------------------------------------------------------------ cache records


def save_result(result: ShardResult, path: Path) -> None:
    """Write a :class:`ShardResult` as JSON to exactly ``path`` (the engine renames it into place)."""
    doc = {
        "shard": asdict(result.shard),
        "samples": [asdict(r) for r in result.samples],
        "rebuilt": result.rebuilt,
        "seconds": result.seconds,
    }
    Path(path).write_text(json.dumps(doc, allow_nan=False) + "\n")


def load_result(path: Path) -> ShardResult:
    """Read a :func:`save_result` file."""
    doc = json.loads(Path(path).read_text())
    return ShardResult(
        ShardRecord(**doc["shard"]),
        tuple(SampleRecord(**r) for r in doc["samples"]),
        bool(doc["rebuilt"]),
        float(doc["seconds"]),
    )
