"""What a shard holds: the datasets, their per-sample shapes, dtypes, chunks and filters.

The names and the schema version belong to the reading side
(:mod:`monorec.data`); this module decides, for one build, which datasets
exist and how they are stored (docs/shards.md gives the measurements behind
the defaults). Schema 2: images channel-first ``(V, 3, H, W)``, every dataset
chunked with HDF5's ``fletcher32`` checksum (the large ones one sample per
chunk, the small ones one chunk per shard).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from monorec import shard_format as contract

# Per-sample datasets written by every build (name -> dtype); shapes below.
BASE_DTYPES = {
    contract.IMAGES: np.uint8,
    contract.POSES: np.float32,
    contract.INTRINSICS: np.float32,
    contract.MOVING: np.uint8,
    contract.MOVING_PIXELS: np.int64,
    contract.FRAME_ID: np.int64,
    contract.SEQUENCE_INDEX: np.int32,
    contract.HAS_SPARSE: np.uint8,
    contract.HAS_GT: np.uint8,
    contract.IMAGE_CRC32: np.uint32,
}
CHECKSUM_DTYPE = "S64"  # hex SHA-256
RGB = 3
# Per-sample (H, W) datasets: one sample per chunk, the target filter.
LARGE = (contract.SPARSE_DEPTH, contract.GT_DEPTH, contract.MVOBJ_MASK, contract.MVOBJ_IGNORE)


@dataclass(frozen=True)
class ShardLayout:
    """The datasets of every shard of one build.

    Attributes:
        target_hw: (H, W) of images, masks and depth targets, pixels.
        frame_offsets: frame-id offsets of the temporal frames, official order.
        dilation: the ``data.dilation`` the offsets were made with.
        stereo: the stereo frame is stored (False for a monocular dataset).
        masks: auxiliary masks are stored (False with ``--no-masks``).
        sparse_depth, gt_depth: that depth target is stored (some sample has one).
        image_compression: HDF5 filter of ``images``: ``none``, ``lzf`` or ``gzip``.
        target_compression: filter of depth targets and masks (mostly zeros).
        compression_level: gzip level for either.
        ignore: the ignore masks of undecided instances are stored (``mvobj_ignore``).
        fletcher32: every chunk but the images' carries HDF5's fletcher32
            checksum, checked on every read (False only to measure its cost).
        image_check: how the images are checked on read: ``crc32`` (their
            CRC-32 in ``image_crc32``: the reader reads the raw chunk and hashes
            it, cheaper than HDF5's filter path), ``fletcher32`` (HDF5's, as the
            other datasets) or ``none`` (only to measure: with ``fletcher32``
            off too, readers check the per-sample SHA-256).
    """

    target_hw: tuple[int, int]
    frame_offsets: tuple[int, ...]
    dilation: int
    stereo: bool
    masks: bool
    sparse_depth: bool
    gt_depth: bool
    image_compression: str = "none"
    target_compression: str = "gzip"
    compression_level: int = 1
    ignore: bool = False
    fletcher32: bool = True
    image_check: str = contract.CRC32

    @property
    def views(self) -> list[str]:
        """Names of the stored images, in storage order."""
        names = [contract.KEYFRAME_VIEW] + [contract.view_name(o) for o in self.frame_offsets]
        return names + ([contract.STEREO_VIEW] if self.stereo else [])

    def sample_shapes(self) -> dict[str, tuple[tuple[int, ...], Any]]:
        """Per-sample ``name -> (shape, dtype)`` of every checksummed dataset."""
        h, w = self.target_hw
        v = len(self.views)
        shapes = {
            contract.IMAGES: (v, RGB, h, w),
            contract.POSES: (v, 4, 4),
            contract.INTRINSICS: (4, 4),
            contract.MOVING: (),
            contract.MOVING_PIXELS: (),
            contract.FRAME_ID: (),
            contract.SEQUENCE_INDEX: (),
            contract.HAS_SPARSE: (),
            contract.HAS_GT: (),
        }
        out = {name: (shape, BASE_DTYPES[name]) for name, shape in shapes.items()}
        if self.sparse_depth:
            out[contract.SPARSE_DEPTH] = ((h, w), np.float32)
        if self.gt_depth:
            out[contract.GT_DEPTH] = ((h, w), np.float32)
        if self.masks:
            out[contract.MVOBJ_MASK] = ((h, w), np.uint8)
        if self.ignore:
            out[contract.MVOBJ_IGNORE] = ((h, w), np.uint8)
        if self.image_check == contract.CRC32:
            out[contract.IMAGE_CRC32] = ((), BASE_DTYPES[contract.IMAGE_CRC32])
        elif self.image_check not in (contract.FLETCHER32, contract.NO_CHUNK_CHECKSUM):
            raise ValueError(f"unknown image check {self.image_check!r} (expected crc32, fletcher32 or none)")
        return out

    def filter_of(self, name: str) -> dict[str, Any]:
        """h5py ``create_dataset`` keyword arguments of the filters for ``name`` (compression, checksum)."""
        check = {"fletcher32": True} if self.fletcher32 else {}
        if name == contract.IMAGES:
            image_check = {"fletcher32": True} if self.image_check == contract.FLETCHER32 else {}
            return {**_filter(self.image_compression, self.compression_level), **image_check}
        if name in LARGE:
            return {**_filter(self.target_compression, self.compression_level), **check}
        return check

    def chunks_of(self, name: str, count: int, shape: tuple[int, ...]) -> Optional[tuple[int, ...]]:
        """HDF5 chunk shape of ``name`` in a shard of ``count`` samples (None: contiguous)."""
        per = chunk_samples(name)
        if per:
            return (per, *shape)
        return (count, *shape) if self.fletcher32 else None  # a filter needs chunks: one for the shard

    def manifest_datasets(self) -> dict[str, dict]:
        """``name -> {"shape", "dtype", "chunk_samples", "compression", "checksum"}`` for the manifest."""
        out = {}
        for name, (shape, dtype) in self.sample_shapes().items():
            f = self.filter_of(name)
            out[name] = {
                "shape": list(shape),
                "dtype": np.dtype(dtype).str,
                "chunk_samples": chunk_samples(name),
                "compression": _describe(f),
                "checksum": self.image_check if name == contract.IMAGES else self.chunk_checksum,
            }
        out[contract.SAMPLE_SHA256] = {
            "shape": [],
            "dtype": np.dtype(CHECKSUM_DTYPE).str,
            "chunk_samples": None,
            "compression": "none",
            "checksum": self.chunk_checksum,
        }
        return out

    @property
    def chunk_checksum(self) -> str:
        """The manifest's ``chunk_checksum``: ``fletcher32`` or ``none``."""
        return contract.FLETCHER32 if self.fletcher32 else contract.NO_CHUNK_CHECKSUM

    def as_plain(self) -> dict:
        """The layout as JSON data for the manifest and the shard key."""
        return {
            "target_size": list(self.target_hw),
            "frame_offsets": list(self.frame_offsets),
            "dilation": self.dilation,
            "views": self.views,
            "stereo": self.stereo,
            "masks": self.masks,
            "sparse_depth": self.sparse_depth,
            "gt_depth": self.gt_depth,
            "ignore": self.ignore,
            "image_axes": contract.CHANNELS_FIRST,
            "chunk_checksum": self.chunk_checksum,
            "image_checksum": self.image_check,
            "datasets": self.manifest_datasets(),
        }


def chunk_samples(name: str) -> Optional[int]:
    """Samples per HDF5 chunk: 1 for the large arrays (one chunk read per random sample).

    The small per-sample arrays (poses, ids, flags) are one chunk per shard
    (:meth:`ShardLayout.chunks_of`): the reader loads them whole when it opens a shard.
    """
    return 1 if name in LARGE or name == contract.IMAGES else None


def _filter(kind: str, level: int) -> dict[str, Any]:
    if kind == "none":
        return {}
    if kind == "lzf":
        return {"compression": "lzf"}
    if kind == "gzip":
        return {"compression": "gzip", "compression_opts": level}
    raise ValueError(f"unknown HDF5 compression {kind!r} (expected none, lzf or gzip)")


def _describe(f: dict[str, Any]) -> str:
    if "compression" not in f:
        return "none"
    if f["compression"] == "gzip":
        return f"gzip-{f['compression_opts']}"
    return str(f["compression"])
