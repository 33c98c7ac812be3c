"""The shards of a dataset as open HDF5 files in the reading process, and the checked reads of a sample.

Files are opened lazily in the process that reads them and reopened when the
process id changes, so handles never cross a fork (HDF5 state is not
fork-safe); the object pickles without them (spawn). Each open shard is an
*entry*: its large per-sample datasets, its small per-sample arrays (read
once, a few kB), its path, and whether its image chunks can be read raw.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Sequence

import h5py
import numpy as np

from monorec.shard_format import (
    GT_DEPTH,
    IMAGE_CRC32,
    IMAGES,
    MVOBJ_IGNORE,
    MVOBJ_MASK,
    SAMPLE_SHA256,
    SPARSE_DEPTH,
    ShardError,
    check_shard_file,
    image_crc32,
    sample_checksum,
)

# Per-sample datasets read one sample at a time (one chunk each); the others are read whole when a shard opens.
LARGE_DATASETS = (IMAGES, SPARSE_DEPTH, GT_DEPTH, MVOBJ_MASK, MVOBJ_IGNORE)


class OpenShards:
    """The open shard files of one dataset in this process.

    Args:
        paths: the shard files.
        counts: samples per shard (checked when a file opens).
        datasets: the manifest's dataset table (checked when a file opens).
    """

    def __init__(self, paths: Sequence[Path], counts: Sequence[int], datasets: dict) -> None:
        self.paths, self.counts, self.datasets = list(paths), list(counts), datasets
        self._pid: Optional[int] = None
        self._open: dict[int, dict] = {}
        self._inherited: list[dict] = []

    def __getstate__(self) -> dict:
        # h5py handles cannot be pickled (spawn) and must not travel anyway.
        return {**self.__dict__, "_open": {}, "_inherited": [], "_pid": None}

    def entry(self, shard: int) -> dict:
        """The open datasets of one shard in this process (opened on first use)."""
        pid = os.getpid()
        if self._pid != pid:
            # NOTE: handles inherited through fork are parked, never used or
            # closed here (HDF5 state is not fork-safe); this process opens its own.
            self._inherited.append(self._open)
            self._open = {}
            self._pid = pid
        entry = self._open.get(shard)
        if entry is None:
            entry = self._open[shard] = self._open_shard(shard)
        return entry

    def _open_shard(self, shard: int) -> dict:
        path = self.paths[shard]
        try:
            handle = h5py.File(path, "r")
        except OSError as exc:
            raise ShardError(f"cannot open the shard: {exc}", path) from None
        check_shard_file(handle, path, self.counts[shard], self.datasets)
        entry = {"file": handle, "path": path, "small": {}}
        try:
            for name in self.datasets:
                if name in LARGE_DATASETS:
                    entry[name] = handle[name]
                else:  # small per-sample arrays are read once (a few kB per shard)
                    entry["small"][name] = handle[name][()]
        except OSError as exc:
            raise ShardError(f"cannot read the per-sample arrays ({exc}): the shard is damaged", path) from None
        images = entry[IMAGES]
        # Uncompressed, unfiltered, one sample per chunk: the chunk's bytes are the sample's images.
        entry["raw_chunks"] = (
            images.chunks == (1, *images.shape[1:]) and not images.compression and not images.fletcher32
        )
        return entry


def read_images(entry: dict, i: int, verify_crc: bool) -> np.ndarray:
    """Sample ``i``'s images: the raw chunk where it is the bytes of the images, checked against their CRC-32.

    Returns:
        (V, 3, H, W) uint8 (schema 1: (V, H, W, 3)).

    Raises:
        OSError: the read failed, or the bytes do not match the stored CRC-32.
    """
    dset = entry[IMAGES]
    if entry["raw_chunks"]:
        images = np.empty(dset.shape[1:], dset.dtype)
        dset.id.read_direct_chunk((i,) + (0,) * (dset.ndim - 1), out=images.reshape(-1).view(np.uint8))
    else:
        images = dset[i]
    if verify_crc and image_crc32(images) != int(entry["small"][IMAGE_CRC32][i]):
        raise OSError("its images do not match the CRC-32 stored for them")
    return images


def verify_sample_sha256(entry: dict, i: int, read: dict, datasets: dict) -> None:
    """Schema 1: sample ``i``'s arrays must hash to its stored SHA-256 (reads what ``read`` lacks).

    Raises:
        OSError: they do not.
    """
    arrays = {}
    for name in datasets:
        if name == SAMPLE_SHA256:
            continue
        if name in entry["small"]:
            arrays[name] = entry["small"][name][i]
        else:
            arrays[name] = read[name] if read.get(name) is not None else entry[name][i]
    stored = entry["small"][SAMPLE_SHA256][i].decode()
    if sample_checksum(arrays) != stored:
        raise OSError("its arrays do not match the SHA-256 stored for it")
