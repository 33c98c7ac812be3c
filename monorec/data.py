"""Training samples from HDF5 shards: :class:`ShardDataset`.

:class:`ShardDataset` returns exactly what the official MonoRec KITTI loader
returns (same keys, dtypes and shapes), so a MonoRec trainer consumes it
unchanged; with ``images="uint8"`` the images stay uint8 and
:func:`to_network` converts a batch wherever it is, to the same bits.

This module also re-exports the shard contract (:mod:`monorec.shard_format`:
names, schema version, manifest checks) and the network conversion
(:mod:`monorec.network_input`), the names the writer and other readers use.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Callable, Literal, Optional, Union

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from monorec.batch_slots import leaf_at
from monorec.frames import frame_offsets
from monorec.network_input import (  # noqa: F401 - re-exported
    COLOR_JITTER,
    IMAGE_KEYS,
    PIXEL_SCALE,
    PIXEL_SHIFT,
    SampleColorJitter,
    images_to_network,
    to_network,
    uint8_to_float,
)
from monorec.shard_files import OpenShards, read_images, verify_sample_sha256
from monorec.shard_format import (  # noqa: F401 - re-exported: the contract's names
    CHANNELS_FIRST,
    CHANNELS_LAST,
    CRC32,
    FLETCHER32,
    FRAME_ID,
    GT_DEPTH,
    HAS_GT,
    HAS_SPARSE,
    IMAGE_CRC32,
    IMAGES,
    INTRINSICS,
    KEYFRAME_VIEW,
    MANIFEST_NAME,
    MOVING,
    MOVING_PIXELS,
    MVOBJ_IGNORE,
    MVOBJ_MASK,
    NO_CHUNK_CHECKSUM,
    POSES,
    SAMPLE_SHA256,
    SEQUENCE_INDEX,
    SHARD_GLOB,
    SHARD_PATTERN,
    SHARD_SCHEMA_VERSION,
    SPARSE_DEPTH,
    STEREO_VIEW,
    ShardError,
    check_shard_file,
    check_shard_sizes,
    chunk_checksum,
    image_axes,
    image_checksum,
    image_crc32,
    load_manifest,
    sample_checksum,
    sequence_ids,
    view_name,
)

Sample = dict[str, Any]
Target = Literal["sparse", "gt"]
ImagesAs = Literal["float", "uint8"]
MAX_DEFAULT_WORKERS = 4
TARGET_DATASET = {"sparse": SPARSE_DEPTH, "gt": GT_DEPTH}


def default_loader_workers(limit: int = MAX_DEFAULT_WORKERS) -> int:
    """DataLoader workers by default: the CPUs this process may use, at most ``limit`` (and at least 1)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(limit, cpus))


class ShardDataset(Dataset):
    """MonoRec training samples read from HDF5 shards.

    ``__getitem__`` returns ``(sample, target)`` as the official KITTI loader:

    - ``keyframe``: (3, H, W) float32, ``uint8/255 - 0.5`` (uint8 with ``images="uint8"``);
      ``keyframe_pose`` (4, 4) float32 camera-to-world; ``keyframe_intrinsics`` (4, 4) float32;
    - ``frames``, ``poses``, ``intrinsics``: lists of ``frame_count`` such tensors
      (offsets ``-(F//2)*d .. (F+1)//2*d``, no 0, as the official loader);
    - ``sequence``, ``image_id``: (1,) int32 (see :func:`sequence_ids`);
    - with ``return_stereo``: ``stereoframe`` (3, H, W), ``stereoframe_pose``, ``stereoframe_intrinsics``;
    - with ``return_mvobj_mask``: ``mvobj_mask`` (1, H, W) float32 0/1;
    - with the ignore mask: ``mvobj_ignore`` (1, H, W) float32 0/1, the pixels of undecided instances;
    - ``target``: (1, H, W) float32 inverse depth (1/m), 0 where unknown.

    Every read is checked: in schema 2 shards a sample's images are read as
    their raw chunk and compared with their stored CRC-32, every other chunk
    carries HDF5's ``fletcher32`` checksum (HDF5 verifies each chunk it
    reads); schema 1 shards are checked against the stored per-sample SHA-256.
    A damaged sample raises :class:`ShardError` naming the shard and the sample.

    HDF5 files are opened lazily in the process that reads them, and reopened
    when the process id changes, so handles never cross a fork; the object
    pickles without them (spawn).

    Args:
        path: the shard folder (holding ``manifest.json``) or the manifest file.
        frame_count: temporal frames per sample; their offsets must be among
            the stored ones (e.g. 2 from shards built with 4).
        return_stereo: add the stereo frame (shards from a monocular dataset have none).
        return_mvobj_mask: add the auxiliary mask (shards built with ``--no-masks`` have none).
        only_moving: keep only samples whose mask is non-empty (from the manifest).
        target: ``"sparse"``: DVSO inverse depth only, 0 where DVSO has no value
            (the paper trains without LiDAR; official ``dso_depth: true,
            lidar_depth: false``); ``"gt"``: LiDAR / GT only (validation, evaluation).
        transform: optional ``f(sample, target) -> (sample, target)`` applied last.
        color_augmentation: the official colour jitter (brightness, contrast and
            saturation 0.2, hue 0.1), one draw per sample applied to all its
            images, on the uint8 pixels (before either image format).
        check_shards: open every shard once at construction (then close it) to
            check its schema and shapes, so bad files fail here and not in a worker.
        images: ``"float"``: the official float32 images; ``"uint8"``: (3, H, W)
            uint8 images, everything else unchanged; :func:`to_network` turns a
            batch of them into the float images, bit for bit.
        return_mvobj_ignore: add ``mvobj_ignore``: None = when the shards carry
            it and masks are returned; True = required; False = never.
        check_reads: check the images' CRC-32 (schema 2) or, in schema 1
            shards, each sample against its stored SHA-256; False skips both
            (fletcher32 chunks are always checked by HDF5).
    """

    def __init__(
        self,
        path: Union[str, Path],
        frame_count: int = 2,
        return_stereo: bool = True,
        return_mvobj_mask: bool = True,
        only_moving: bool = False,
        target: Target = "sparse",
        transform: Optional[Callable[[Sample, torch.Tensor], tuple[Sample, torch.Tensor]]] = None,
        color_augmentation: bool = False,
        check_shards: bool = True,
        images: ImagesAs = "float",
        return_mvobj_ignore: Optional[bool] = None,
        check_reads: bool = True,
    ):
        if target not in TARGET_DATASET:
            raise ValueError(f"target must be 'sparse' or 'gt', got {target!r}")
        if images not in ("float", "uint8"):
            raise ValueError(f"images must be 'float' or 'uint8', got {images!r}")
        path = Path(path)
        self.root = path if path.is_dir() else path.parent
        self.manifest_path = self.root / MANIFEST_NAME
        manifest = load_manifest(self.manifest_path)
        layout = manifest["layout"]
        self.target_size = tuple(layout["target_size"])
        self.views: list[str] = list(layout["views"])
        self.datasets: dict = layout["datasets"]
        self.channels_first = image_axes(layout) == CHANNELS_FIRST
        no_checksums = chunk_checksum(layout) == NO_CHUNK_CHECKSUM and image_checksum(layout) == NO_CHUNK_CHECKSUM
        self.verify_samples = check_reads and no_checksums
        self.verify_crc = check_reads and image_checksum(layout) == CRC32
        self.target = target
        self.images = images
        self.return_stereo = return_stereo
        self.return_mvobj_mask = return_mvobj_mask
        self.transform = transform
        self.color_augmentation = color_augmentation
        self.frame_count = frame_count
        self._frame_views = self._select_frames(frame_count, layout)
        self.return_mvobj_ignore = self._check_views(return_stereo, return_mvobj_mask, return_mvobj_ignore)
        self._target_name = TARGET_DATASET[target]
        if self._target_name not in self.datasets:
            what = "DVSO depth (the sparse target is DVSO only)" if target == "sparse" else "GT depth"
            warnings.warn(f"{self.manifest_path}: the shards hold no {what}; every target is all zeros", stacklevel=2)
        self.shard_paths = [self.root / s["file"] for s in manifest["shards"]]
        self.shard_counts = [int(s["samples"]) for s in manifest["shards"]]
        self.sequence_names = [s["name"] for s in manifest["sequences"]]
        self._sequence_ids = sequence_ids(self.sequence_names)
        self.samples: list[dict] = manifest["samples"]
        self.targets_summary: dict = manifest.get("targets", {})
        self._index = self._index_samples(manifest["shards"], only_moving)
        if check_shards:
            self._check_shard_files()
        self._files = OpenShards(self.shard_paths, self.shard_counts, self.datasets)
        self._jitter: Optional[SampleColorJitter] = None

    def _check_views(self, stereo: bool, mvobj_mask: bool, mvobj_ignore: Optional[bool]) -> bool:
        """Refuse views and masks the shards lack; return whether ``mvobj_ignore`` is returned."""
        if stereo and STEREO_VIEW not in self.views:
            raise ShardError(
                "the shards have no stereo frames (monocular dataset); pass return_stereo=False", self.manifest_path
            )
        if mvobj_mask and MVOBJ_MASK not in self.datasets:
            raise ShardError(
                "the shards were built without masks (--no-masks); pass return_mvobj_mask=False", self.manifest_path
            )
        has_ignore = MVOBJ_IGNORE in self.datasets
        if mvobj_ignore and not has_ignore:
            raise ShardError(
                "the shards carry no mvobj_ignore (build the masks with export.ignore_mask: true, then the shards)",
                self.manifest_path,
            )
        return has_ignore and (mvobj_ignore if mvobj_ignore is not None else mvobj_mask)

    def _index_samples(self, shards: list[dict], only_moving: bool) -> list[tuple[int, int]]:
        """``(shard number, index in the shard)`` of each selected sample; a missing shard is an error."""
        for p in self.shard_paths:
            if not p.is_file():
                raise ShardError("shard listed in the manifest is missing", p)
        shard_of = {s["file"]: i for i, s in enumerate(shards)}
        index = []
        for s in self.samples:
            if only_moving and int(s["moving_pixels"]) <= 0:
                continue
            if s["shard"] not in shard_of:
                raise ShardError(
                    f"sample {s.get('sequence')}/{s.get('frame_id')} names unknown shard {s['shard']}",
                    self.manifest_path,
                )
            index.append((shard_of[s["shard"]], int(s["index"])))
        return index

    def _check_shard_files(self) -> None:
        """Open every shard once to check its schema and shapes (bad files fail here, not in a worker)."""
        for p, n in zip(self.shard_paths, self.shard_counts):
            try:
                with h5py.File(p, "r") as h:
                    check_shard_file(h, p, n, self.datasets)
            except OSError as exc:
                raise ShardError(f"cannot open the shard: {exc}", p) from None

    # -------------------------------------------------------------- selection

    def _select_frames(self, frame_count: int, layout: dict) -> list[int]:
        """View indices of the requested temporal frames (a subset of the stored ones)."""
        stored = list(layout["frame_offsets"])
        wanted = frame_offsets(frame_count, int(layout["dilation"]))
        missing = [o for o in wanted if o not in stored]
        if missing:
            raise ShardError(
                f"frame_count={frame_count} needs frame offsets {wanted} but the shards hold {stored}",
                self.manifest_path,
            )
        return [self.views.index(view_name(o)) for o in wanted]

    @property
    def moving_pixel_ratio(self) -> float:
        """Fraction of mask pixels set over the selected samples (for the mask-loss class weights)."""
        if not self._index:
            return 0.0
        chosen = {(self.shard_paths[s].name, i) for s, i in self._index}
        moving = total = 0
        for rec in self.samples:
            if (rec["shard"], int(rec["index"])) in chosen:
                moving += int(rec["moving_pixels"])
                total += int(rec["image_pixels"])
        return moving / total if total else 0.0

    @property
    def sparse_depth_samples(self) -> int:
        """Samples whose keyframe had DVSO depth (0: the ``sparse`` target is all zeros)."""
        if SPARSE_DEPTH not in self.datasets:
            return 0
        return sum(bool(s.get("has_sparse_depth", True)) for s in self.samples)

    def __len__(self) -> int:
        return len(self._index)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_jitter": None}  # the open files drop their handles themselves

    def _shard(self, shard: int) -> dict:
        """The open datasets of one shard in this process (:class:`monorec.shard_files.OpenShards`)."""
        return self._files.entry(shard)

    # ---------------------------------------------------------------- samples

    def __getitem__(self, item: int) -> tuple[Sample, torch.Tensor]:
        images, sample, target = self._read(item)
        if self.images == "float":
            images = uint8_to_float(images)
        for (_, key, *index), view in self.image_paths().items():
            if index:  # ("frames", j)
                sample[key][index[0]] = images[view]
            else:
                sample[key] = images[view]
        if self.transform is not None:
            sample, target = self.transform(sample, target)
        return sample, target

    def _read(self, item: int) -> tuple[torch.Tensor, Sample, torch.Tensor]:
        """Sample ``item``: its (V, 3, H, W) uint8 images (jittered), the sample without images, the target."""
        if item < 0:
            item += len(self)
        if not 0 <= item < len(self):
            raise IndexError(f"sample {item} out of range (dataset has {len(self)})")
        shard, i = self._index[item]
        entry = self._shard(shard)
        small = entry["small"]
        try:
            raw = read_images(entry, i, self.verify_crc)  # (V, 3, H, W) uint8; schema 1: (V, H, W, 3)
            depth = entry[self._target_name][i] if self._target_name in entry else None
            mask = entry[MVOBJ_MASK][i] if self.return_mvobj_mask else None
            ignore = entry[MVOBJ_IGNORE][i] if self.return_mvobj_ignore else None
            if self.verify_samples:
                verify_sample_sha256(entry, i, {IMAGES: raw, self._target_name: depth, MVOBJ_MASK: mask}, self.datasets)
        except OSError as exc:
            raise ShardError(
                f"sample {i} ({self._describe(small, i)}) cannot be read ({exc}): the shard is damaged; "
                "`datagen verify` lists its bad samples, `datagen build-shards` rebuilds it",
                entry["path"],
            ) from None

        images = torch.from_numpy(raw)
        if not self.channels_first:
            images = images.permute(0, 3, 1, 2).contiguous()  # schema 1 -> (V, 3, H, W)
        if self.color_augmentation:
            images = self._augment(images)
        # Copies: the per-shard arrays are cached, a caller's in-place edit must not reach them.
        poses = torch.from_numpy(small[POSES][i].copy())
        intrinsics = torch.from_numpy(small[INTRINSICS][i].copy())

        key = self.views.index(KEYFRAME_VIEW)
        sample: Sample = {  # the images (None here) are placed by the caller, as float or uint8
            "keyframe": None,
            "keyframe_pose": poses[key],
            "keyframe_intrinsics": intrinsics,
            "frames": [None for _ in self._frame_views],
            "poses": [poses[v] for v in self._frame_views],
            "intrinsics": [intrinsics for _ in self._frame_views],
            "sequence": torch.tensor([self._sequence_ids[int(small[SEQUENCE_INDEX][i])]], dtype=torch.int32),
            "image_id": torch.tensor([int(small[FRAME_ID][i])], dtype=torch.int32),
        }
        if self.return_stereo:
            s = self.views.index(STEREO_VIEW)
            sample["stereoframe"] = None
            sample["stereoframe_pose"] = poses[s]
            sample["stereoframe_intrinsics"] = intrinsics
        if mask is not None:
            sample["mvobj_mask"] = torch.from_numpy(mask.astype(np.float32))[None]
        if ignore is not None:
            sample["mvobj_ignore"] = torch.from_numpy(ignore.astype(np.float32))[None]
        target = torch.from_numpy(depth if depth is not None else np.zeros(self.target_size, np.float32))[None]
        return images, sample, target

    def image_paths(self) -> dict[tuple, int]:
        """Where each image goes in ``(sample, target)``: path (``(0, "frames", 1)``) -> view index in the shard."""
        paths = {(0, "keyframe"): self.views.index(KEYFRAME_VIEW)}
        paths.update({(0, "frames", j): v for j, v in enumerate(self._frame_views)})
        if self.return_stereo:
            paths[(0, "stereoframe")] = self.views.index(STEREO_VIEW)
        return paths

    def read_into(self, item: int, out: dict[tuple, torch.Tensor]) -> None:
        """Write sample ``item`` into preallocated tensors instead of new ones (:class:`ShardLoader`'s workers).

        The values are exactly those of ``self[item]``, the images converted
        straight into their place. ``transform`` cannot run this way.

        Args:
            item: sample index.
            out: path into ``(sample, target)`` (``(0, "keyframe")``,
                ``(0, "poses", 1)``, ``(1,)`` for the target) -> tensor of that
                entry's shape and dtype, for every tensor of the sample.
        """
        if self.transform is not None:
            raise ValueError("a dataset with a transform cannot be read into preallocated batches; use a DataLoader")
        images, sample, target = self._read(item)
        where = self.image_paths()
        for path, dst in out.items():
            view = where.get(path)
            if view is None:
                dst.copy_(leaf_at((sample, target), path))
            elif self.images == "float":
                uint8_to_float(images[view], out=dst)
            else:
                dst.copy_(images[view])

    def _describe(self, small: dict, i: int) -> str:
        """``sequence 00, frame 4`` of sample ``i`` of a shard (from its small arrays)."""
        try:
            return f"sequence {self.sequence_names[int(small[SEQUENCE_INDEX][i])]}, frame {int(small[FRAME_ID][i])}"
        except (KeyError, IndexError):
            return "unknown frame"

    def _augment(self, images: torch.Tensor) -> torch.Tensor:
        """One colour-jitter draw applied to every (3, H, W) uint8 image of the sample."""
        if self._jitter is None:
            self._jitter = SampleColorJitter()
        return self._jitter(images)
