"""Training samples from HDF5 shards: the manifest contract and :class:`ShardDataset`.

``datagen build-shards`` writes a folder of ``shard-NNNNN.h5`` files and a
``manifest.json`` (layout in docs/shards.md). This module is the *reading*
side of that contract and owns its names and schema version, so the trainer
needs nothing from ``datagen`` (``monorec`` imports neither ``datagen`` nor
``workflows``); the writer imports the names from here.

:class:`ShardDataset` returns exactly what the official MonoRec KITTI loader
returns (same keys, dtypes and shapes), so a MonoRec trainer consumes it
unchanged.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Literal, Optional, Union

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from monorec.frames import frame_offsets

# ------------------------------------------------------------------ the contract

SHARD_SCHEMA_VERSION = 1  # bump when a reader of the old version would misread new files
MANIFEST_NAME = "manifest.json"
SHARD_PATTERN = "shard-{index:05d}.h5"
SHARD_GLOB = "shard-*.h5"

# Per-sample datasets of a shard; the first axis is the sample index.
IMAGES = "images"  # (N, V, H, W, 3) uint8: views in manifest order (keyframe, temporal frames, stereo)
POSES = "poses"  # (N, V, 4, 4) float32 camera-to-world, same view order
INTRINSICS = "intrinsics"  # (N, 4, 4) float32, pixels of the target image (shared by all views)
SPARSE_DEPTH = "sparse_depth"  # (N, H, W) float32 DVSO inverse depth, 1/m, 0 = unknown
GT_DEPTH = "gt_depth"  # (N, H, W) float32 LiDAR/GT inverse depth, 1/m, 0 = unknown
MVOBJ_MASK = "mvobj_mask"  # (N, H, W) uint8 0/1 auxiliary moving-object mask
MOVING = "moving"  # (N,) uint8 0/1: the frame has a moving object (index_mask.json)
MOVING_PIXELS = "moving_pixels"  # (N,) int64 mask pixels set
FRAME_ID = "frame_id"  # (N,) int64 keyframe id
SEQUENCE_INDEX = "sequence_index"  # (N,) int32 index into the manifest's sequence list
HAS_SPARSE = "has_sparse_depth"  # (N,) uint8 0/1: the keyframe had a DVSO file
HAS_GT = "has_gt_depth"  # (N,) uint8 0/1: the keyframe had a GT depth file
SAMPLE_SHA256 = "sample_sha256"  # (N,) S64: hex SHA-256 of the sample's other arrays

KEYFRAME_VIEW = "keyframe"
STEREO_VIEW = "stereo"

# Official normalisation of images: uint8 / 255 - 0.5 in [-0.5, 0.5].
PIXEL_SCALE = 255.0
PIXEL_SHIFT = 0.5
# Official colour augmentation (ColorJitterMulti in the official loader).
COLOR_JITTER = {"brightness": 0.2, "contrast": 0.2, "saturation": 0.2, "hue": 0.1}


class ShardError(ValueError):
    """A manifest or shard that cannot be read as this version's layout; names the file."""

    def __init__(self, message: str, path: Union[str, Path]):
        self.path = Path(path)
        super().__init__(f"{path}: {message}")


def view_name(offset: int) -> str:
    """Name of the temporal view at ``offset`` (``frame-1``, ``frame+1``)."""
    return f"frame{offset:+d}"


def sequence_ids(names: list[str]) -> list[int]:
    """The ``sequence`` value of each name: ``int(name)`` if numeric, else its index.

    NOTE: the official loader uses ``int(name)``; docs/design.md maps names that are
    not numbers to their position in the manifest's sequence list.
    """
    return [int(n) if n.isdigit() else i for i, n in enumerate(names)]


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
    return manifest


def check_shard_file(handle: h5py.File, path: Union[str, Path], count: int, datasets: dict) -> None:
    """Check a shard's schema version and dataset shapes and dtypes against the manifest.

    Args:
        handle: the open shard.
        path: its file, named in errors.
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


# ------------------------------------------------------------------ the Dataset

Sample = dict[str, Any]
Target = Literal["sparse", "gt"]


class ShardDataset(Dataset):
    """MonoRec training samples read from HDF5 shards.

    ``__getitem__`` returns ``(sample, target)`` as the official KITTI loader:

    - ``keyframe``: (3, H, W) float32, ``uint8/255 - 0.5``;
      ``keyframe_pose`` (4, 4) float32 camera-to-world; ``keyframe_intrinsics`` (4, 4) float32;
    - ``frames``, ``poses``, ``intrinsics``: lists of ``frame_count`` such tensors
      (offsets ``-(F//2)*d .. (F+1)//2*d``, no 0, as the official loader);
    - ``sequence``, ``image_id``: (1,) int32 (see :func:`sequence_ids`);
    - with ``return_stereo``: ``stereoframe`` (3, H, W), ``stereoframe_pose``, ``stereoframe_intrinsics``;
    - with ``return_mvobj_mask``: ``mvobj_mask`` (1, H, W) float32 0/1;
    - ``target``: (1, H, W) float32 inverse depth (1/m), 0 where unknown.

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
        target: ``"sparse"``: DVSO inverse depth where present, else GT (the
            official rule with ``dso_depth`` and ``lidar_depth``); ``"gt"``: GT only.
        transform: optional ``f(sample, target) -> (sample, target)`` applied last.
        color_augmentation: the official colour jitter (brightness, contrast and
            saturation 0.2, hue 0.1), one draw per sample applied to all its images.
        check_shards: open every shard once at construction (then close it) to
            check its schema and shapes, so bad files fail here and not in a worker.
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
    ):
        path = Path(path)
        self.root = path if path.is_dir() else path.parent
        self.manifest_path = self.root / MANIFEST_NAME
        manifest = load_manifest(self.manifest_path)
        layout = manifest["layout"]
        self.target_size = tuple(layout["target_size"])
        self.views: list[str] = list(layout["views"])
        self.datasets: dict = layout["datasets"]
        if target not in ("sparse", "gt"):
            raise ValueError(f"target must be 'sparse' or 'gt', got {target!r}")
        self.target = target
        self.return_stereo = return_stereo
        self.return_mvobj_mask = return_mvobj_mask
        self.transform = transform
        self.color_augmentation = color_augmentation
        self.frame_count = frame_count
        self._frame_views = self._select_frames(frame_count, layout)
        if return_stereo and STEREO_VIEW not in self.views:
            raise ShardError(
                "the shards have no stereo frames (monocular dataset); pass return_stereo=False", self.manifest_path
            )
        if return_mvobj_mask and MVOBJ_MASK not in self.datasets:
            raise ShardError(
                "the shards were built without masks (--no-masks); pass return_mvobj_mask=False", self.manifest_path
            )
        if target == "gt" and GT_DEPTH not in self.datasets:
            warnings.warn(f"{self.manifest_path}: the shards hold no GT depth; every target is all zeros", stacklevel=2)
        if SPARSE_DEPTH not in self.datasets and GT_DEPTH not in self.datasets:
            warnings.warn(
                f"{self.manifest_path}: the shards hold no depth targets; every target is all zeros", stacklevel=2
            )

        self.shard_paths = [self.root / s["file"] for s in manifest["shards"]]
        self.shard_counts = [int(s["samples"]) for s in manifest["shards"]]
        shard_of = {s["file"]: i for i, s in enumerate(manifest["shards"])}
        for p in self.shard_paths:
            if not p.is_file():
                raise ShardError("shard listed in the manifest is missing", p)
        names = [s["name"] for s in manifest["sequences"]]
        self.sequence_names = names
        self._sequence_ids = sequence_ids(names)
        self.samples: list[dict] = manifest["samples"]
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
        self._index = index
        if check_shards:
            for p, n in zip(self.shard_paths, self.shard_counts):
                try:
                    with h5py.File(p, "r") as h:
                        check_shard_file(h, p, n, self.datasets)
                except OSError as exc:
                    raise ShardError(f"cannot open the shard: {exc}", p) from None
        self._pid: Optional[int] = None
        self._open: dict[int, dict] = {}
        self._inherited: list[dict] = []
        self._jitter = None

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

    def __len__(self) -> int:
        return len(self._index)

    # ------------------------------------------------------------- file access

    def __getstate__(self) -> dict:
        # h5py handles cannot be pickled (spawn) and must not travel anyway.
        state = self.__dict__.copy()
        state["_open"] = {}
        state["_inherited"] = []
        state["_pid"] = None
        state["_jitter"] = None
        return state

    def _shard(self, shard: int) -> dict:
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
            path = self.shard_paths[shard]
            try:
                handle = h5py.File(path, "r")
            except OSError as exc:
                raise ShardError(f"cannot open the shard: {exc}", path) from None
            check_shard_file(handle, path, self.shard_counts[shard], self.datasets)
            entry = {"file": handle, "path": path}
            for name in (IMAGES, SPARSE_DEPTH, GT_DEPTH, MVOBJ_MASK):
                if name in self.datasets:
                    entry[name] = handle[name]
            # Small per-sample arrays are read once (a few kB per shard).
            for name in (POSES, INTRINSICS, FRAME_ID, SEQUENCE_INDEX):
                entry[name] = handle[name][()]
            self._open[shard] = entry
        return entry

    # ---------------------------------------------------------------- samples

    def __getitem__(self, item: int) -> tuple[Sample, torch.Tensor]:
        if item < 0:
            item += len(self)
        if not 0 <= item < len(self):
            raise IndexError(f"sample {item} out of range (dataset has {len(self)})")
        shard, i = self._index[item]
        entry = self._shard(shard)
        try:
            images = torch.from_numpy(entry[IMAGES][i])  # (V, H, W, 3) uint8
            depth = {name: entry[name][i] for name in (SPARSE_DEPTH, GT_DEPTH) if name in entry}
            mask = entry[MVOBJ_MASK][i] if self.return_mvobj_mask else None
        except OSError as exc:
            raise ShardError(f"cannot read sample {i}: {exc}", entry["path"]) from None

        images = images.permute(0, 3, 1, 2)  # (V, 3, H, W)
        if self.color_augmentation:
            images = self._augment(images)
        # One strided copy into a contiguous float32 (V, 3, H, W), then in place: the official x/255 - 0.5.
        images = images.to(torch.float32, memory_format=torch.contiguous_format).div_(PIXEL_SCALE).sub_(PIXEL_SHIFT)
        # Copies: the per-shard arrays are cached, a caller's in-place edit must not reach them.
        poses = torch.from_numpy(entry[POSES][i].copy())
        intrinsics = torch.from_numpy(entry[INTRINSICS][i].copy())

        key = self.views.index(KEYFRAME_VIEW)
        sample: Sample = {
            "keyframe": images[key],
            "keyframe_pose": poses[key],
            "keyframe_intrinsics": intrinsics,
            "frames": [images[v] for v in self._frame_views],
            "poses": [poses[v] for v in self._frame_views],
            "intrinsics": [intrinsics for _ in self._frame_views],
            "sequence": torch.tensor([self._sequence_ids[int(entry[SEQUENCE_INDEX][i])]], dtype=torch.int32),
            "image_id": torch.tensor([int(entry[FRAME_ID][i])], dtype=torch.int32),
        }
        if self.return_stereo:
            s = self.views.index(STEREO_VIEW)
            sample["stereoframe"] = images[s]
            sample["stereoframe_pose"] = poses[s]
            sample["stereoframe_intrinsics"] = intrinsics
        if mask is not None:
            sample["mvobj_mask"] = torch.from_numpy(mask.astype(np.float32))[None]
        target = torch.from_numpy(self._target(depth))[None]
        if self.transform is not None:
            sample, target = self.transform(sample, target)
        return sample, target

    def _target(self, depth: dict[str, np.ndarray]) -> np.ndarray:
        """(H, W) float32 inverse depth: the official DVSO-else-LiDAR rule, or GT only."""
        gt = depth.get(GT_DEPTH)
        if self.target == "gt":
            return gt if gt is not None else np.zeros(self.target_size, np.float32)
        sparse = depth.get(SPARSE_DEPTH)
        if sparse is None:
            return gt if gt is not None else np.zeros(self.target_size, np.float32)
        if gt is None:
            return sparse
        return np.where(sparse == 0, gt, sparse).astype(np.float32)

    def _augment(self, images: torch.Tensor) -> torch.Tensor:
        """One colour-jitter draw applied to every (3, H, W) uint8 image of the sample."""
        import torchvision.transforms.functional as TF
        from torchvision.transforms import ColorJitter

        if self._jitter is None:
            self._jitter = ColorJitter(**COLOR_JITTER)
        j = self._jitter
        order, b, c, s, h = j.get_params(j.brightness, j.contrast, j.saturation, j.hue)
        ops = {
            0: (TF.adjust_brightness, b),
            1: (TF.adjust_contrast, c),
            2: (TF.adjust_saturation, s),
            3: (TF.adjust_hue, h),
        }
        out = images
        for k in order.tolist():
            fn, value = ops[k]
            if value is not None:
                out = fn(out, value)
        return out
