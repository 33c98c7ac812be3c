"""The shard build: plan the shards, fan one task per shard out, write the manifest last.

The plan is a pure function of the dataset, the config and the masks: the
same command gives the same shards (same samples, same names, same bytes).
Each task writes exactly one shard file; an executor runs them in parallel
(the CLI passes a dask ``Client.get_executor()``; None runs them here, in
order). Resuming is per shard: a shard already under its final name is kept
when its recorded key (layout, config, samples and input-file fingerprint)
matches the plan and, when the previous manifest knew it, its SHA-256 still
matches; every other shard is rebuilt. The manifest is removed when a build
starts and written when every shard is in place, so a folder with a
manifest is always complete.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

import h5py

from datagen.config import DataConfig, PipelineConfig
from datagen.errors import DatasetError
from datagen.masks.outputs import ignore_path, index_mask_path, mask_path
from datagen.readers import SequenceReader, open_sequence, open_sequences
from datagen.shards.layout import ShardLayout
from datagen.shards.manifest import SampleRecord, ShardRecord, build_manifest, write_manifest
from datagen.shards.masks import check_masks_exist, has_ignore_masks, read_index_mask_or_none
from datagen.shards.samples import SampleKey, build_sample, plan_samples, sample_inputs
from datagen.shards.writer import WrittenShard, write_shard
from monorec import data as contract
from monorec.config import config_hash, to_plain
from monorec.files import remove_temp_files, sha256_file
from monorec.frames import frame_offsets

READER_CACHE = 16  # sequences whose readers a worker process keeps open


class ShardBuildError(RuntimeError):
    """Some shards could not be built; the others are on disk for the next run."""


@dataclass(frozen=True)
class ShardTask:
    """Everything one worker needs to make (or keep) one shard; small and picklable.

    Attributes:
        file: shard file name inside ``out``.
        samples: the shard's samples, in order.
        sequences: the build's sequence names (``sequence_index`` indexes this).
        key: hex digest of what the shard's content depends on.
        expected_sha256: the shard's hash in the previous manifest with the same key.
        force: rewrite the shard even when the one on disk is valid.
    """

    index: int
    file: str
    out: Path
    dataset: Path
    data: DataConfig
    sequences: tuple[str, ...]
    samples: tuple[SampleKey, ...]
    layout: ShardLayout
    masks: Optional[Path]
    key: str
    expected_sha256: Optional[str] = None
    force: bool = False


@dataclass(frozen=True)
class ShardResult:
    """A shard in place: its manifest records and whether this run wrote it."""

    shard: ShardRecord
    samples: tuple[SampleRecord, ...]
    rebuilt: bool
    seconds: float


@dataclass(frozen=True)
class BuildPlan:
    """The checked inputs and the shards to make."""

    config: PipelineConfig
    dataset: Path
    out: Path
    masks: Optional[Path]
    readers: tuple[SequenceReader, ...]
    samples: tuple[SampleKey, ...]
    layout: ShardLayout
    tasks: tuple[ShardTask, ...]


@dataclass(frozen=True)
class BuildSummary:
    """What a build produced (for the CLI and the demo)."""

    out: Path
    manifest: Path
    shards: int
    samples: int
    moving_samples: int
    rebuilt: tuple[str, ...]
    reused: tuple[str, ...]
    bytes: int
    seconds: float
    layout: ShardLayout
    target_note: str


# --------------------------------------------------------------------- planning


def plan_build(
    dataset: Path,
    sequences: Sequence[str],
    config: PipelineConfig,
    out: Path,
    masks: Optional[Path],
) -> BuildPlan:
    """Check the inputs and plan the shards (reads metadata only).

    Args:
        dataset: dataset root.
        sequences: sequence names, in sample order.
        config: ``data`` (readers, frame count, dilation) and ``shards`` are used.
        out: the shard folder.
        masks: the mask folder (official layout), or None to build without masks.

    Raises:
        DatasetError: a bad dataset, no samples, mixed stereo and monocular
            sequences, or a missing mask (naming the first missing file).
    """
    data = config.data
    dataset = Path(dataset).resolve()
    readers = open_sequences(dataset, list(sequences), data)
    if len({r.is_stereo for r in readers}) > 1:
        mono = [r.name for r in readers if not r.is_stereo]
        raise DatasetError(
            f"sequences {', '.join(mono)} are monocular and the others stereo; shards of one build share "
            "one layout: build them separately",
            dataset,
        )
    samples = plan_samples(readers, data.frame_count, data.dilation)
    if not samples:
        raise DatasetError(
            f"no keyframe has all its {data.frame_count} temporal frames (dilation {data.dilation}) "
            f"in sequences {', '.join(sequences)}",
            dataset,
        )
    if masks is not None:
        masks = Path(masks).resolve()
        check_masks_exist(masks, ((s.sequence, s.frame_id) for s in samples))
    ignore = masks is not None and has_ignore_masks(masks, ((s.sequence, s.frame_id) for s in samples))
    by_name = {r.name: r for r in readers}
    layout = ShardLayout(
        target_hw=tuple(data.target_size),
        frame_offsets=tuple(frame_offsets(data.frame_count, data.dilation)),
        dilation=data.dilation,
        stereo=readers[0].is_stereo,
        masks=masks is not None,
        sparse_depth=any(s.frame_id in by_name[s.sequence].source.sparse_depth for s in samples),
        gt_depth=any(s.frame_id in by_name[s.sequence].source.gt_depth for s in samples),
        image_compression=config.shards.compression,
        target_compression=config.shards.target_compression,
        compression_level=config.shards.compression_level,
        ignore=ignore,
    )
    per = config.shards.samples_per_shard
    names = tuple(r.name for r in readers)
    base = {
        "schema_version": contract.SHARD_SCHEMA_VERSION,
        "layout": layout.as_plain(),
        "data": config_hash(data),
        "dataset": str(dataset),
        "masks": str(masks) if masks else None,
        "sequences": list(names),
    }
    tasks = []
    for index, start in enumerate(range(0, len(samples), per)):
        chunk = tuple(samples[start : start + per])
        key = _shard_key(base, chunk, by_name, layout, masks)
        tasks.append(
            ShardTask(
                index,
                contract.SHARD_PATTERN.format(index=index),
                Path(out).resolve(),
                dataset,
                data,
                names,
                chunk,
                layout,
                masks,
                key,
            )
        )
    return BuildPlan(config, dataset, Path(out).resolve(), masks, tuple(readers), tuple(samples), layout, tuple(tasks))


def _shard_key(base: dict, chunk, readers: dict, layout: ShardLayout, masks: Optional[Path]) -> str:
    """Digest of everything the shard's bytes depend on.

    Input files enter by size and modification time (cheap: no pixel is
    read), poses and intrinsics by value, so an edited input rebuilds its shard.
    """
    digest = hashlib.sha256(json.dumps(base, sort_keys=True).encode())
    for s in chunk:
        reader = readers[s.sequence]
        paths = sample_inputs(reader, s.frame_id, layout)
        if masks is not None:
            paths += [mask_path(masks, s.sequence, s.frame_id), index_mask_path(masks, s.sequence)]
        if layout.ignore:
            paths.append(ignore_path(masks, s.sequence, s.frame_id))
        digest.update(f"{s.sequence}/{s.frame_id}|".encode())
        for p in paths:
            st = p.stat() if p.exists() else None
            digest.update(f"{p}|{st.st_size if st else -1}|{st.st_mtime_ns if st else -1}|".encode())
        for f in [s.frame_id] + [s.frame_id + o for o in layout.frame_offsets]:
            digest.update(reader.pose(f).tobytes())
        digest.update(reader.intrinsics.tobytes())
        if layout.stereo:
            digest.update(reader.stereo_transform.tobytes())
    return digest.hexdigest()


# ----------------------------------------------------------------- one shard


@functools.lru_cache(maxsize=READER_CACHE)
def _reader(dataset: Path, name: str, data: DataConfig) -> SequenceReader:
    # Per worker process: a sequence's metadata is checked once, not per shard.
    return open_sequence(dataset, name, data)


def run_shard_task(task: ShardTask) -> ShardResult:
    """Keep the shard if it is valid for ``task``, else write it (atomically)."""
    start = time.monotonic()
    path = task.out / task.file
    if path.is_file() and not task.force:
        kept = _existing_shard(task, path)
        if kept is not None:
            shard, records = kept
            return ShardResult(shard, records, False, time.monotonic() - start)
    records: list[SampleRecord] = []
    written = write_shard(
        path,
        _samples(task, records),
        len(task.samples),
        task.layout,
        {
            "shard_key": task.key,
            "sequences": list(task.sequences),
            "views": task.layout.views,
            "created_by": "datagen build-shards",
        },
    )
    records = [_with_checksum(r, c) for r, c in zip(records, written.checksums)]
    return ShardResult(_shard_record(task, written), tuple(records), True, time.monotonic() - start)


def _samples(task: ShardTask, records: list[SampleRecord]) -> Iterator[dict]:
    """Build the shard's samples one at a time, noting each one's manifest record."""
    flags: dict[str, Optional[dict]] = {}
    h, w = task.layout.target_hw
    for index, s in enumerate(task.samples):
        reader = _reader(task.dataset, s.sequence, task.data)
        if task.masks is not None and s.sequence not in flags:
            flags[s.sequence] = read_index_mask_or_none(task.masks, s.sequence)
        arrays = build_sample(
            reader, s.frame_id, task.layout, task.sequences.index(s.sequence), task.masks, flags.get(s.sequence)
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


def _with_checksum(r: SampleRecord, sha: str) -> SampleRecord:
    return SampleRecord(**{**r.__dict__, "sha256": sha})


def _shard_record(task: ShardTask, written: WrittenShard) -> ShardRecord:
    return ShardRecord(task.file, written.samples, written.sha256, written.bytes, task.key)


def _existing_shard(task: ShardTask, path: Path) -> Optional[tuple[ShardRecord, tuple[SampleRecord, ...]]]:
    """The records of a valid existing shard, or None when it must be rebuilt."""
    n = len(task.samples)
    small = (
        contract.MOVING,
        contract.MOVING_PIXELS,
        contract.HAS_SPARSE,
        contract.HAS_GT,
        contract.FRAME_ID,
        contract.SEQUENCE_INDEX,
        contract.SAMPLE_SHA256,
    )
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("shard_key") != task.key:
                return None
            contract.check_shard_file(h, path, n, task.layout.manifest_datasets())
            arrays = {name: h[name][()] for name in small}
    except (OSError, KeyError, ValueError):
        return None  # unreadable, foreign or stale: rebuild
    ids = [(task.sequences[int(q)], int(f)) for q, f in zip(arrays[contract.SEQUENCE_INDEX], arrays[contract.FRAME_ID])]
    if ids != [(s.sequence, s.frame_id) for s in task.samples]:
        return None
    sha = sha256_file(path)
    if task.expected_sha256 is not None and sha != task.expected_sha256:
        return None  # changed since the manifest was written: corrupt
    h, w = task.layout.target_hw
    records = tuple(
        _record(task.file, i, s, {k: arrays[k][i] for k in small}, h * w, arrays[contract.SAMPLE_SHA256][i].decode())
        for i, s in enumerate(task.samples)
    )
    return ShardRecord(task.file, n, sha, path.stat().st_size, task.key), records


# ---------------------------------------------------------------------- build


def build_shards(
    dataset: Path,
    sequences: Sequence[str],
    config: PipelineConfig,
    out: Path,
    masks: Optional[Path],
    executor: Optional[cf.Executor] = None,
    progress: Optional[Callable[[int, int], None]] = None,
) -> BuildSummary:
    """Build (or resume) the shards of ``sequences`` into ``out`` and write the manifest.

    Args:
        dataset: dataset root (KITTI or custom layout, ``config.data.layout``).
        sequences: sequence names.
        config: the pipeline config (``data`` and ``shards`` used; all recorded).
        out: shard folder (created).
        masks: mask folder in the official layout, or None to build without masks.
        executor: runs one task per shard (e.g. ``dask_client.get_executor()``);
            None runs them in this process, in order.
        progress: called with ``(done, total)`` shards.

    Raises:
        DatasetError: bad input (nothing written), or the first task's bad input.
        ShardBuildError: other task failures (finished shards stay for a resume).
    """
    start = time.monotonic()
    plan = plan_build(dataset, sequences, config, out, masks)
    return run_plan(plan, executor, progress, start)


def run_plan(
    plan: BuildPlan,
    executor: Optional[cf.Executor] = None,
    progress: Optional[Callable[[int, int], None]] = None,
    start: Optional[float] = None,
    force: bool = False,
    fail_fast: bool = False,
) -> BuildSummary:
    """Run a checked :func:`plan_build` (the CLI plans before it starts a cluster).

    Args:
        plan: from :func:`plan_build`.
        executor, progress: as for :func:`build_shards`.
        start: ``time.monotonic()`` the build's clock starts from.
        force: rewrite every shard, valid or not.
        fail_fast: on the first failed shard cancel the rest and raise.
    """
    start = time.monotonic() if start is None else start
    config, out = plan.config, plan.out
    out.mkdir(parents=True, exist_ok=True)
    previous = _previous_hashes(out)
    _clean(out, {t.file for t in plan.tasks})
    tasks = [_with_expected(t, previous.get(t.file), force) for t in plan.tasks]
    dataset, masks = plan.dataset, plan.masks

    results: dict[int, ShardResult] = {}
    failures: list[tuple[ShardTask, BaseException]] = []
    total = len(tasks)
    if progress:
        progress(0, total)
    if executor is None:
        for task in tasks:
            results[task.index] = run_shard_task(task)
            if progress:
                progress(len(results), total)
    else:
        futures = {executor.submit(run_shard_task, task): task for task in tasks}
        for future in cf.as_completed(futures):
            task = futures[future]
            try:
                results[task.index] = future.result()
            except Exception as exc:  # noqa: BLE001 - reported after the other shards finish
                failures.append((task, exc))
                if fail_fast:
                    for other in futures:
                        other.cancel()
                    break
            if progress:
                progress(len(results) + len(failures), total)
    if failures:
        failures.sort(key=lambda item: item[0].index)
        first = failures[0][1]
        if isinstance(first, DatasetError):
            raise first
        listed = "; ".join(f"{t.file}: {type(e).__name__}: {e}" for t, e in failures)
        raise ShardBuildError(f"{len(failures)} of {total} shards failed ({listed}); rerun to resume") from first

    ordered = [results[t.index] for t in tasks]
    sample_records = [r for res in ordered for r in res.samples]
    manifest = build_manifest(
        config=to_plain(config),
        dataset=dataset,
        layout_name=config.data.layout,
        sequences=_sequence_entries(plan, sample_records, masks),
        masks=masks,
        layout=plan.layout,
        shards=[res.shard for res in ordered],
        samples=sample_records,
    )
    manifest_path = write_manifest(out, manifest)
    return BuildSummary(
        out=out,
        manifest=manifest_path,
        shards=len(ordered),
        samples=len(sample_records),
        moving_samples=sum(r.moving_pixels > 0 for r in sample_records),
        rebuilt=tuple(res.shard.file for res in ordered if res.rebuilt),
        reused=tuple(res.shard.file for res in ordered if not res.rebuilt),
        bytes=sum(res.shard.bytes for res in ordered),
        seconds=time.monotonic() - start,
        layout=plan.layout,
        target_note=manifest["targets"]["note"],
    )


def _sequence_entries(plan: BuildPlan, records: Sequence[SampleRecord], masks: Optional[Path]) -> list[dict]:
    entries = []
    ids = contract.sequence_ids([r.name for r in plan.readers])
    for reader, seq_id in zip(plan.readers, ids):
        mine = [r for r in records if r.sequence == reader.name]
        flags = None
        if masks is not None:
            flags = "index_mask.json" if index_mask_path(masks, reader.name).is_file() else "mask non-empty"
        entries.append(
            {
                "name": reader.name,
                "id": seq_id,
                "frames": len(reader.frame_ids),
                "samples": len(mine),
                "moving_samples": sum(r.moving_pixels > 0 for r in mine),
                "stereo": reader.is_stereo,
                "moving_flag_source": flags,
            }
        )
    return entries


def _previous_hashes(out: Path) -> dict[str, tuple[str, str]]:
    """``file -> (key, sha256)`` from an existing manifest (empty when there is none or it is unreadable)."""
    try:
        manifest = contract.load_manifest(out / contract.MANIFEST_NAME)
        return {s["file"]: (s.get("key", ""), s["sha256"]) for s in manifest["shards"]}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _with_expected(task: ShardTask, previous: Optional[tuple[str, str]], force: bool) -> ShardTask:
    expected = previous[1] if previous is not None and previous[0] == task.key else None
    return ShardTask(**{**task.__dict__, "expected_sha256": expected, "force": force})


def _clean(out: Path, planned: set[str]) -> None:
    """Remove the manifest, temp files of interrupted runs and shards the plan no longer has."""
    (out / contract.MANIFEST_NAME).unlink(missing_ok=True)
    remove_temp_files(out)
    for shard in out.glob(contract.SHARD_GLOB):
        if shard.name not in planned:
            shard.unlink()
