"""The shard plan: check the inputs, decide the layout, cut the samples into shards, key each shard.

The plan is a pure function of the dataset, the config and the masks: the
same command gives the same shards (same samples, same names, same bytes).
It reads metadata only (image and depth-PNG headers, poses, calibration,
which mask files exist and their .npy headers: shape at the target size),
so bad input fails before anything is written.

Each shard gets a *shard key*: a digest of everything its bytes depend on
(layout, ``data`` config, dataset and mask paths, the build's sequences, its
samples, their input files' size and mtime, poses, intrinsics and a TUM-Mono
response table by value).
The key is stored in the shard (attribute ``shard_key``) and names the shard
to the workflow engine (:mod:`datagen.shards.pipeline`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from base import config_hash
from datagen.config import DataConfig, PipelineConfig, ShardsConfig
from datagen.errors import DatasetError
from datagen.out.names import ignore_path, index_mask_path, mask_path
from datagen.readers import SequenceReader, open_sequences
from datagen.readers.depth_targets import check_depth_png_header
from datagen.shards.layout import ShardLayout
from datagen.shards.masks import check_masks_exist, check_recorded, has_ignore_masks
from datagen.shards.samples import SampleKey, plan_samples, sample_inputs
from monorec import frame_offsets
from monorec import shard_format as contract


@dataclass(frozen=True)
class ShardTask:
    """One shard of the plan: small and picklable.

    Attributes:
        index: position of the shard in the plan (``shard-<index>.h5``).
        file: shard file name inside the output folder.
        samples: the shard's samples, in order.
        key: the shard key (module docstring).
        expected_sha256: the shard's hash in the previous manifest when that
            listed it with the same key (a kept shard must still match it).
    """

    index: int
    file: str
    samples: tuple[SampleKey, ...]
    key: str
    expected_sha256: Optional[str] = None


@dataclass(frozen=True)
class ShardBuild:
    """What every shard task of a build needs; the ``config`` of its engine run (small, picklable).

    Attributes:
        data: the readers' section (:mod:`datagen.run_resources` opens readers with ``config.data``).
        shards: the ``shards`` section.
        layout: datasets, shapes and filters of every shard.
        sequences: the build's sequence names (``sequence_index`` indexes this).
        masks: the mask folder, or None without masks.
        out: the shard folder.
        tasks: the shards, by index.
        force: rewrite every shard, valid or not (``--force shards``).
    """

    data: DataConfig
    shards: ShardsConfig
    layout: ShardLayout
    sequences: tuple[str, ...]
    masks: Optional[Path]
    out: Path
    tasks: tuple[ShardTask, ...]
    force: bool = False


@dataclass(frozen=True)
class BuildPlan:
    """The checked inputs and the shards to make (the readers stay in the planning process)."""

    config: PipelineConfig
    dataset: Path
    out: Path
    masks: Optional[Path]
    readers: tuple[SequenceReader, ...]
    samples: tuple[SampleKey, ...]
    layout: ShardLayout
    tasks: tuple[ShardTask, ...]

    def build(self, force: bool = False, previous: Optional[dict[str, tuple[str, str]]] = None) -> ShardBuild:
        """The engine-side description of this plan.

        Args:
            force: rewrite every shard.
            previous: ``file -> (key, sha256)`` of the previous manifest.
        """
        previous = previous or {}
        tasks = tuple(
            ShardTask(t.index, t.file, t.samples, t.key, _expected(previous.get(t.file), t.key)) for t in self.tasks
        )
        names = tuple(r.name for r in self.readers)
        return ShardBuild(self.config.data, self.config.shards, self.layout, names, self.masks, self.out, tasks, force)


def _expected(previous: Optional[tuple[str, str]], key: str) -> Optional[str]:
    return previous[1] if previous is not None and previous[0] == key else None


def _checked_masks(masks: Path, samples: Sequence, target_hw: tuple[int, int], unrecorded: bool) -> bool:
    """Check the masks of ``samples`` (present, of the target size, in the record); True when ignore masks pack."""
    keys = [(s.sequence, s.frame_id) for s in samples]
    check_masks_exist(masks, keys)
    ignore = has_ignore_masks(masks, keys)
    _check_mask_sizes(masks, samples, target_hw, ignore)
    # what the record vouches for, under one config (hold reading_masks(masks) meanwhile)
    check_recorded(masks, keys, ignore, unrecorded)
    return ignore


def plan_build(
    dataset: Path,
    sequences: Sequence[str],
    config: PipelineConfig,
    out: Path,
    masks: Optional[Path],
    *,
    unrecorded_masks: bool = False,
) -> BuildPlan:
    """Check the inputs and plan the shards (reads metadata only).

    Args:
        dataset: dataset root.
        sequences: sequence names, in sample order.
        config: ``data`` (readers, frame count, dilation) and ``shards`` are used.
        out: the shard folder.
        masks: the mask folder (official layout), or None to build without masks.
        unrecorded_masks: take a mask folder without ``record.json`` as it is
            (``--unrecorded-masks``: masks another tool made).

    Raises:
        DatasetError: a bad dataset or sequence name, no samples, mixed stereo
            and monocular sequences, a depth PNG that is not 16-bit (or, TUM
            RGB-D, not of the images' size), a missing mask or one of another
            size (naming the first such file), or masks that the mask folder's
            record does not vouch for (:func:`datagen.shards.masks.check_recorded`).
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
    masks = None if masks is None else Path(masks).resolve()
    ignore = masks is not None and _checked_masks(masks, samples, tuple(data.target_size), unrecorded_masks)
    by_name = {r.name: r for r in readers}
    _check_depth_headers(by_name, samples)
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
        key = shard_key(base, chunk, by_name, layout, masks)
        tasks.append(ShardTask(index, contract.SHARD_PATTERN.format(index=index), chunk, key))
    return BuildPlan(config, dataset, Path(out).resolve(), masks, tuple(readers), tuple(samples), layout, tuple(tasks))


def _check_mask_sizes(masks: Path, samples: Sequence[SampleKey], target_hw: tuple[int, int], ignore: bool) -> None:
    """Every mask (and ignore mask) a sample reads is (H, W) at the target size (.npy headers only).

    Masks of another ``data.target_size`` would otherwise fail each shard
    task late, after the shard folder exists.
    """
    for s in samples:
        for path in (
            mask_path(masks, s.sequence, s.frame_id),
            *([ignore_path(masks, s.sequence, s.frame_id)] * ignore),
        ):
            try:
                shape = np.load(path, mmap_mode="r", allow_pickle=False).shape
            except (OSError, ValueError) as exc:
                raise DatasetError(f"not a mask .npy file: {exc}", path) from None
            if shape != target_hw:
                raise DatasetError(
                    f"mask has shape {shape}, the target size (data.target_size) is {target_hw}: masks of another "
                    "size come from another build-masks config (rebuild them, or set the same data.target_size)",
                    path,
                )


def _check_depth_headers(readers: dict[str, SequenceReader], samples: Sequence[SampleKey]) -> None:
    """Every depth PNG a sample reads is a 16-bit single-channel PNG (headers only)."""
    for s in samples:
        src = readers[s.sequence].source
        if s.frame_id in src.sparse_depth:
            check_depth_png_header(src.sparse_depth[s.frame_id])
        if s.frame_id in src.gt_depth:
            registered = src.source_hw if src.gt_depth_units is not None else None  # TUM RGB-D: the images' size
            check_depth_png_header(src.gt_depth[s.frame_id], registered)


def shard_inputs(reader: SequenceReader, frame_id: int, layout: ShardLayout, masks: Optional[Path]) -> list[Path]:
    """The files one sample of a shard is made of: images, depth PNGs and, with masks, its mask (and ignore) files."""
    paths = sample_inputs(reader, frame_id, layout)
    if masks is not None:
        paths += [mask_path(masks, reader.name, frame_id), index_mask_path(masks, reader.name)]
        if layout.ignore:
            paths.append(ignore_path(masks, reader.name, frame_id))
    return paths


def shard_key(base: dict, chunk, readers: dict, layout: ShardLayout, masks: Optional[Path]) -> str:
    """Digest of everything the shard's bytes depend on.

    Input files enter by size and modification time (cheap: no pixel is
    read), poses and intrinsics by value, so an edited input rebuilds its shard.
    """
    digest = hashlib.sha256(json.dumps(base, sort_keys=True).encode())
    for s in chunk:
        reader = readers[s.sequence]
        digest.update(f"{s.sequence}/{s.frame_id}|".encode())
        for p in shard_inputs(reader, s.frame_id, layout, masks):
            st = p.stat() if p.exists() else None
            digest.update(f"{p}|{st.st_size if st else -1}|{st.st_mtime_ns if st else -1}|".encode())
        for f in [s.frame_id] + [s.frame_id + o for o in layout.frame_offsets]:
            digest.update(reader.pose(f).tobytes())
        digest.update(reader.intrinsics.tobytes())
        if reader.source.response is not None:  # TUM-Mono: pixels go through it (pcalib.txt)
            digest.update(reader.source.response.tobytes())
        if layout.stereo:
            digest.update(reader.stereo_transform.tobytes())
    return digest.hexdigest()
