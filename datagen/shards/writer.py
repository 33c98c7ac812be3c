"""One shard file, written atomically.

The shard is written under a temporary name in the same folder
(:func:`base.files.atomic_path`), hashed, and only then fsynced and renamed
to its final name, so a reader never sees a partial shard under a final name.
One call writes one file; the build never gives two processes the same file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from base import atomic_path, sha256_file
from datagen.shards.h5_write import create_h5
from datagen.shards.layout import CHECKSUM_DTYPE, ShardLayout
from monorec import sample_checksum
from monorec import shard_format as contract


@dataclass(frozen=True)
class WrittenShard:
    """A shard on disk under its final name.

    Attributes:
        path: the final file.
        samples: samples it holds.
        sha256: hex SHA-256 of the whole file.
        bytes: file size.
        checksums: per-sample hex SHA-256 (:func:`sample_checksum`), in order.
    """

    path: Path
    samples: int
    sha256: str
    bytes: int
    checksums: tuple[str, ...]


def write_shard(
    path: Path,
    samples: Iterable[Mapping[str, np.ndarray]],
    count: int,
    layout: ShardLayout,
    attrs: Mapping[str, object],
) -> WrittenShard:
    """Write ``count`` samples into a new shard at ``path``, atomically.

    Args:
        path: final file name (replaced if present).
        samples: per-sample arrays (:func:`~datagen.shards.samples.build_sample`),
            consumed one at a time so a shard never sits in memory whole.
        count: number of samples ``samples`` yields.
        layout: datasets, shapes, dtypes and filters.
        attrs: extra file attributes (JSON-serialisable values are stored as JSON text).

    Raises:
        ValueError: ``samples`` yielded another number of samples than ``count``.
    """
    path = Path(path)
    checksums: list[str] = []
    with atomic_path(path) as tmp:
        with create_h5(tmp, path) as h:  # write-through: a full disk fails a write call, never a crash
            h.attrs["schema_version"] = contract.SHARD_SCHEMA_VERSION
            for key, value in attrs.items():
                h.attrs[key] = (
                    value
                    if isinstance(value, (int, float, str))
                    else json.dumps(value, sort_keys=True, allow_nan=False)
                )
            dsets = {}
            for name, (shape, dtype) in layout.sample_shapes().items():
                dsets[name] = h.create_dataset(
                    name,
                    shape=(count, *shape),
                    dtype=dtype,
                    chunks=layout.chunks_of(name, count, shape),
                    # No timestamps in object headers: the same samples give the same bytes.
                    track_times=False,
                    **layout.filter_of(name),
                )
            n = 0
            for arrays in samples:
                if n >= count:
                    raise ValueError(f"more than the {count} samples announced for {path.name}")
                for name, dset in dsets.items():
                    dset[n] = arrays[name]
                checksums.append(sample_checksum({k: arrays[k] for k in dsets}))
                n += 1
            if n != count:
                raise ValueError(f"{path.name}: {n} samples written, {count} announced")
            h.create_dataset(
                contract.SAMPLE_SHA256,
                data=np.array([c.encode() for c in checksums], dtype=CHECKSUM_DTYPE),
                chunks=layout.chunks_of(contract.SAMPLE_SHA256, count, ()),
                track_times=False,
                **layout.filter_of(contract.SAMPLE_SHA256),
            )
        digest = sha256_file(tmp)
        size = tmp.stat().st_size
    return WrittenShard(path, count, digest, size, tuple(checksums))
