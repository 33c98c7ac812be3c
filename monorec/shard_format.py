"""The shard contract: names, schema versions, the manifest and the checks a reader makes.

``datagen build-shards`` writes a folder of ``shard-NNNNN.h5`` files and a
``manifest.json`` (layout in docs/shards.md). This module is the *reading*
side of that contract and owns its names and schema version, so the trainer
needs nothing from ``datagen`` (``monorec`` imports neither ``datagen`` nor
``workflows``); the writer imports the names from here (through
:mod:`monorec.data`, which re-exports them).

Schema versions (every older one is still read):

- 1: images ``(N, V, H, W, 3)``; no per-chunk checksums (the per-sample
  SHA-256 only).
- 2: images ``(N, V, 3, H, W)`` (the network's channel order: a sample's
  images are read without a transpose) with their CRC-32 per sample
  (``image_crc32``, checked on every read); every other dataset chunked with
  HDF5's ``fletcher32`` checksum, so a damaged chunk fails its read; an
  optional ``mvobj_ignore`` dataset.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from pathlib import Path
from typing import Mapping, Optional, Union

import h5py
import numpy as np

from base import MAX_IMAGE_SIDE

SHARD_SCHEMA_VERSION = 2  # bump when a reader of the old version would misread new files
MANIFEST_NAME = "manifest.json"
SHARD_PATTERN = "shard-{index:05d}.h5"
SHARD_GLOB = "shard-*.h5"

# Per-sample datasets of a shard; the first axis is the sample index.
IMAGES = "images"  # (N, V, 3, H, W) uint8 (schema 1: (N, V, H, W, 3)): views in manifest order
POSES = "poses"  # (N, V, 4, 4) float32 camera-to-world, same view order
INTRINSICS = "intrinsics"  # (N, 4, 4) float32, pixels of the target image (shared by all views)
SPARSE_DEPTH = "sparse_depth"  # (N, H, W) float32 DVSO inverse depth, 1/m, 0 = unknown
GT_DEPTH = "gt_depth"  # (N, H, W) float32 LiDAR/GT inverse depth, 1/m, 0 = unknown
MVOBJ_MASK = "mvobj_mask"  # (N, H, W) uint8 0/1 auxiliary moving-object mask
MVOBJ_IGNORE = "mvobj_ignore"  # (N, H, W) uint8 0/1 pixels of undecided instances (schema 2, optional)
MOVING = "moving"  # (N,) uint8 0/1: the frame has a moving object (index_mask.json)
MOVING_PIXELS = "moving_pixels"  # (N,) int64 mask pixels set
FRAME_ID = "frame_id"  # (N,) int64 keyframe id
SEQUENCE_INDEX = "sequence_index"  # (N,) int32 index into the manifest's sequence list
HAS_SPARSE = "has_sparse_depth"  # (N,) uint8 0/1: the keyframe had a DVSO file
HAS_GT = "has_gt_depth"  # (N,) uint8 0/1: the keyframe had a GT depth file
IMAGE_CRC32 = "image_crc32"  # (N,) uint32 zlib CRC-32 of the sample's image bytes (V, 3, H, W), schema 2
SAMPLE_SHA256 = "sample_sha256"  # (N,) S64: hex SHA-256 of the sample's other arrays

KEYFRAME_VIEW = "keyframe"
STEREO_VIEW = "stereo"

# Axis order of one sample's images, recorded in the manifest's layout ("image_axes").
CHANNELS_FIRST = "VCHW"  # schema 2
CHANNELS_LAST = "VHWC"  # schema 1 (no "image_axes" entry)
# Per-chunk checksum of the datasets but images, recorded in the manifest's layout ("chunk_checksum").
FLETCHER32 = "fletcher32"
NO_CHUNK_CHECKSUM = "none"  # schema 1: reads are checked against the per-sample SHA-256 instead
# Checksum of the images ("image_checksum"): crc32 (image_crc32, schema 2), fletcher32 (HDF5's), or none.
CRC32 = "crc32"


class ShardError(ValueError):
    """A manifest or shard that cannot be read as this version's layout; names the file.

    Args:
        message: what is wrong.
        path: the file; the message is prefixed with it. None when ``message``
            already names it (an error re-raised from a DataLoader worker).
    """

    def __init__(self, message: str, path: Union[str, Path, None] = None):
        self.path = Path(path) if path is not None else None
        super().__init__(f"{path}: {message}" if path is not None else message)


def view_name(offset: int) -> str:
    """Name of the temporal view at ``offset`` (``frame-1``, ``frame+1``)."""
    return f"frame{offset:+d}"


def sequence_ids(names: list[str]) -> list[int]:
    """The ``sequence`` value of each name: ``int(name)`` if numeric, else its index.

    NOTE: the official loader uses ``int(name)``; docs/design.md maps names that are
    not numbers to their position in the manifest's sequence list.
    """
    return [int(n) if n.isdigit() else i for i, n in enumerate(names)]


def image_axes(layout: Mapping) -> str:
    """``VCHW`` (schema 2) or ``VHWC`` (schema 1) for a manifest's ``layout``."""
    return layout.get("image_axes", CHANNELS_LAST)


def chunk_checksum(layout: Mapping) -> str:
    """``fletcher32`` (schema 2: HDF5 checks every chunk it reads) or ``none`` (schema 1)."""
    return layout.get("chunk_checksum", NO_CHUNK_CHECKSUM)


def image_checksum(layout: Mapping) -> str:
    """How the images are checked: ``crc32`` (schema 2), ``fletcher32`` or ``none`` (schema 1)."""
    return layout.get("image_checksum", NO_CHUNK_CHECKSUM)


def image_crc32(images: np.ndarray) -> int:
    """The (zlib) CRC-32 of a sample's images, (V, 3, H, W) uint8 in C order (the bytes of its chunk)."""
    return zlib.crc32(np.ascontiguousarray(images).data)


def load_manifest(path: Union[str, Path]) -> dict:
    """Read and check ``manifest.json`` (the file, or the shard folder holding it).

    Raises:
        FileNotFoundError: no manifest there (message names the file).
        ShardError: not valid JSON, missing keys, or a newer schema version.
    """
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST_NAME
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no shard manifest (run `datagen build-shards` to make one)") from None
    except OSError as exc:
        raise ShardError(f"cannot read the manifest: {exc.strerror or exc}", path) from None
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ShardError(f"the manifest is not valid JSON: {exc}", path) from None
    if not isinstance(manifest, dict):
        raise ShardError("the manifest is not a JSON object", path)
    version = manifest.get("schema_version")
    if not isinstance(version, int):
        raise ShardError("the manifest has no integer schema_version", path)
    if version > SHARD_SCHEMA_VERSION:
        raise ShardError(
            f"schema version {version} is newer than this version reads ({SHARD_SCHEMA_VERSION}); "
            "upgrade monorec-datagen or rebuild the shards",
            path,
        )
    for key in ("layout", "shards", "samples", "sequences"):
        if key not in manifest:
            raise ShardError(f"the manifest has no '{key}' entry", path)
    layout = manifest["layout"]
    for key in ("target_size", "views", "frame_offsets", "dilation", "datasets"):
        if key not in layout:
            raise ShardError(f"the manifest's layout has no '{key}' entry", path)
    hw = layout["target_size"]  # what training and evaluation allocate per image: bounded before anything is read
    if not (isinstance(hw, list) and len(hw) == 2 and all(type(s) is int and 0 < s <= MAX_IMAGE_SIDE for s in hw)):
        raise ShardError(
            f"the manifest's layout target_size must be [H, W], each side 1 to {MAX_IMAGE_SIDE} px "
            f"(the image size limit), got {hw}",
            path,
        )
    return manifest


def check_shard_file(handle: h5py.File, path: Union[str, Path], count: int, datasets: dict) -> None:
    """Check a shard's schema version and dataset shapes and dtypes against the manifest.

    Args:
        handle: the open shard.
        path: its file (for messages).
        count: samples the manifest lists for it.
        datasets: ``manifest["layout"]["datasets"]``: name -> ``{"shape": per-sample shape, "dtype": str}``.

    Raises:
        ShardError: naming the shard file and the first dataset that differs.
    """
    version = handle.attrs.get("schema_version")
    if version is None:
        raise ShardError("not a shard: no schema_version attribute", path)
    if int(version) > SHARD_SCHEMA_VERSION:
        raise ShardError(
            f"shard schema version {int(version)} is newer than this version reads ({SHARD_SCHEMA_VERSION})", path
        )
    for name, spec in datasets.items():
        if name not in handle:
            raise ShardError(f"dataset '{name}' is missing", path)
        dset = handle[name]
        want = (count, *spec["shape"])
        if tuple(dset.shape) != want:
            raise ShardError(f"dataset '{name}' has shape {tuple(dset.shape)}, the manifest says {want}", path)
        if np.dtype(dset.dtype) != np.dtype(spec["dtype"]):
            raise ShardError(f"dataset '{name}' has dtype {dset.dtype}, the manifest says {spec['dtype']}", path)


def check_shard_sizes(root: Union[str, Path], manifest: Optional[dict] = None) -> None:
    """Check that every shard the manifest lists exists with the size it records (a stat per file).

    A truncated, replaced or half-copied shard is found before training
    starts; ``datagen verify`` checks every byte.

    Args:
        root: the shard folder.
        manifest: its manifest (read from ``root`` when None).

    Raises:
        ShardError: naming every shard that is missing or has another size.
    """
    root = Path(root)
    manifest = load_manifest(root) if manifest is None else manifest
    bad = []
    for entry in manifest["shards"]:
        path = root / entry["file"]
        want = entry.get("bytes")
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            bad.append(f"{entry['file']} is missing")
            continue
        if want is not None and size != int(want):
            bad.append(f"{entry['file']} has {size} bytes, the manifest says {int(want)}")
    if bad:
        raise ShardError(
            "the shards do not match the manifest (" + "; ".join(bad) + "): rebuild them with "
            "`datagen build-shards` (`datagen verify` checks every byte)",
            root / MANIFEST_NAME,
        )


def sample_checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """Hex SHA-256 of a sample's arrays: name, dtype, shape and bytes, names sorted.

    The writer stores it per sample (``sample_sha256`` and the manifest);
    ``datagen verify`` and :class:`monorec.data.ShardDataset` (schema 1 shards)
    check a sample read back against it. ``sample_sha256`` itself is skipped.
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        if name == SAMPLE_SHA256:
            continue
        arr = np.asarray(arrays[name])
        digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
        digest.update(np.ascontiguousarray(arr).data)
    return digest.hexdigest()
