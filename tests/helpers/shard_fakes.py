"""Helpers for the shard tests: depth PNGs, masks, and samples built straight from the readers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Optional

import numpy as np
import torch
from PIL import Image

from datagen.out.record import OutputRecord, file_entry, relative_name
from helpers.fakes import write_kitti

LIDAR_SCALE = 256.0
DENSITY = 0.3  # fraction of source pixels with a depth value
FAKE_CONFIG_HASH = "fake0config0hash"  # the config hash write_masks records its masks under


def write_depth(
    root: Path,
    seq: str,
    frames: Iterable[int],
    size=(40, 100),
    folder="image_depth_annotated",
    seed: int = 1,
    density: float = DENSITY,
) -> None:
    """uint16 depth PNGs (values 1..65535, 0 = no measurement) for ``frames``."""
    rng = np.random.default_rng(seed)
    out = root / "sequences" / seq / folder
    out.mkdir(parents=True, exist_ok=True)
    for f in frames:
        v = rng.integers(256, 65535, size=size).astype(np.uint16)
        v[rng.random(size) > density] = 0
        Image.fromarray(v).save(out / f"{f:06d}.png")


def write_masks(
    root: Path,
    seq: str,
    frames: Iterable[int],
    hw=(32, 64),
    moving=(),
    seed: int = 2,
    index_mask: bool = True,
    config_hash: Optional[str] = FAKE_CONFIG_HASH,
) -> Path:
    """Masks in the official layout: a block of moving pixels for frames in ``moving``.

    Like a ``build-masks`` run, the files are entries of ``root/record.json``
    (added to what it holds), written by the run of ``config_hash``; None
    writes no record (masks of some other tool).
    """
    rng = np.random.default_rng(seed)
    d = root / "sequences" / seq / "mvobj_mask"
    d.mkdir(parents=True, exist_ok=True)
    flags = {}
    written = {}
    for f in frames:
        m = np.zeros(hw, bool)
        if f in moving:
            y, x = rng.integers(0, hw[0] // 2), rng.integers(0, hw[1] // 2)
            m[y : y + hw[0] // 4, x : x + hw[1] // 4] = True
        np.save(d / f"{f:06d}.npy", m)
        flags[str(int(f))] = bool(m.any())
        written[("export", seq, int(f))] = d / f"{f:06d}.npy"
    if index_mask:
        (root / "sequences" / seq / "index_mask.json").write_text(json.dumps(flags))
        written[("index", seq, None)] = root / "sequences" / seq / "index_mask.json"
    if config_hash is not None:
        record_masks(root, written, config_hash)
    return root


def record_masks(root: Path, written: dict, config_hash: str = FAKE_CONFIG_HASH) -> None:
    """Add files to ``root/record.json`` as a build-masks run of ``config_hash`` would: owner -> path (or paths).

    An owner's earlier entries are replaced (a frame's mask and ignore mask are one owner's: give both).
    """
    record = OutputRecord.load(root)
    for owner, paths in written.items():
        paths = [paths] if isinstance(paths, (str, Path)) else paths
        entries = {relative_name(root, path): file_entry(Path(path).read_bytes()) for path in paths}
        record.put(owner, entries, config_hash)
    record.config_hash = config_hash
    record.save()


def fake_dataset(tmp: Path, frames=range(6), stereo: bool = True, sparse=(), gt=(), seq: str = "00") -> Path:
    """A tiny KITTI dataset (100 x 40 source images) with optional DVSO and GT depth frames."""
    root = write_kitti(tmp / "ds", seq=seq, frames=tuple(frames), stereo=stereo)
    if sparse:
        write_depth(root, seq, sparse, size=(20, 50), folder="image_depth_sparse", seed=3)
    if gt:
        write_depth(root, seq, gt, folder="image_depth_annotated", seed=4)
    return root


def to_network(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 -> (3, H, W) float32 ``/255 - 0.5`` exactly as the official loader."""
    return torch.tensor(image.astype(np.float32)).permute(2, 0, 1) / 255 - 0.5


def reader_sample(
    reader,
    frame_id: int,
    frame_count: int = 2,
    dilation: int = 1,
    stereo: bool = True,
    masks: Optional[Path] = None,
    target: str = "sparse",
    sequence_id: Optional[int] = None,
):
    """The official ``(sample, target)`` of a keyframe, built directly by the readers."""
    key = reader.read_frame(frame_id, stereo=stereo)
    ids = reader.temporal_ids(frame_id, frame_count, dilation)
    assert len(ids) == frame_count
    k = torch.from_numpy(key.intrinsics)
    sample = {
        "keyframe": to_network(key.image),
        "keyframe_pose": torch.from_numpy(key.pose),
        "keyframe_intrinsics": k,
        "frames": [to_network(reader.read_image(i)) for i in ids],
        "poses": [torch.from_numpy(reader.pose(i)) for i in ids],
        "intrinsics": [k for _ in ids],
        "sequence": torch.tensor([int(reader.name) if sequence_id is None else sequence_id], dtype=torch.int32),
        "image_id": torch.tensor([frame_id], dtype=torch.int32),
    }
    if stereo:
        sample["stereoframe"] = to_network(key.stereo_image)
        sample["stereoframe_pose"] = torch.from_numpy(key.stereo_pose)
        sample["stereoframe_intrinsics"] = k
    if masks is not None:
        m = np.load(masks / "sequences" / reader.name / "mvobj_mask" / f"{frame_id:06d}.npy")
        sample["mvobj_mask"] = torch.tensor(m, dtype=torch.float32).unsqueeze(0)
    h, w = reader.target_hw
    # sparse = DVSO only (the paper trains without LiDAR), gt = LiDAR / GT only.
    depth = key.gt_inv_depth if target == "gt" else key.sparse_inv_depth
    depth = torch.from_numpy(depth) if depth is not None else torch.zeros(h, w)
    return sample, depth.unsqueeze(0)


def assert_samples_equal(a, b) -> None:
    """Same keys, and every tensor equal in dtype, shape and value."""
    sa, ta = a
    sb, tb = b
    assert sorted(sa) == sorted(sb)
    for key in sa:
        xa, xb = sa[key], sb[key]
        if isinstance(xa, list):
            assert len(xa) == len(xb), key
            pairs = zip(xa, xb)
        else:
            pairs = [(xa, xb)]
        for u, v in pairs:
            assert u.dtype == v.dtype and u.shape == v.shape, (key, u.dtype, v.dtype, u.shape, v.shape)
            assert torch.equal(u, v), key
    assert ta.dtype == tb.dtype and ta.shape == tb.shape
    assert torch.equal(ta, tb)


def flip_byte(path: Path, offset: int) -> None:
    """Flip the lowest bit of one byte of a file."""
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x01
    path.write_bytes(bytes(data))


def image_chunk_offset(path: Path, index: int) -> int:
    """File offset of sample ``index``'s image chunk in a shard."""
    import h5py

    from monorec import data as contract

    with h5py.File(path, "r") as h:
        return h[contract.IMAGES].id.get_chunk_info(index).byte_offset


def to_schema_1(src: Path, dst: Path) -> Path:
    """A copy of a schema-2 shard folder as schema 1 wrote it: (V, H, W, 3) images, no per-chunk checksums or CRCs.

    Large datasets keep one sample per chunk and their compression, the small
    ones are contiguous; per-sample SHA-256, shard hashes and sizes are
    recomputed as the schema-1 writer did.
    """
    import h5py

    from base.files import sha256_file
    from monorec import data as contract

    manifest = json.loads((src / contract.MANIFEST_NAME).read_text())
    layout = manifest["layout"]
    for key in ("image_axes", "chunk_checksum", "image_checksum", "ignore"):
        layout.pop(key, None)
    layout["datasets"].pop(contract.IMAGE_CRC32, None)
    for spec in layout["datasets"].values():
        spec.pop("checksum", None)
    v, c, h, w = layout["datasets"][contract.IMAGES]["shape"]
    layout["datasets"][contract.IMAGES]["shape"] = [v, h, w, c]
    dst.mkdir(parents=True)
    checksums = {}
    for entry in manifest["shards"]:
        with h5py.File(src / entry["file"], "r") as old, h5py.File(dst / entry["file"], "w") as new:
            for key, value in old.attrs.items():
                new.attrs[key] = value
            new.attrs["schema_version"] = 1
            arrays = {n: old[n][()] for n in old if n not in (contract.SAMPLE_SHA256, contract.IMAGE_CRC32)}
            arrays[contract.IMAGES] = np.ascontiguousarray(arrays[contract.IMAGES].transpose(0, 1, 3, 4, 2))
            for name, arr in arrays.items():
                large = old[name].chunks[0] == 1 and arr.ndim > 1
                new.create_dataset(
                    name,
                    data=arr,
                    chunks=(1, *arr.shape[1:]) if large else None,
                    compression=old[name].compression if large else None,
                    compression_opts=old[name].compression_opts if large else None,
                    track_times=False,
                )
            sums = [contract.sample_checksum({n: a[i] for n, a in arrays.items()}) for i in range(entry["samples"])]
            new.create_dataset(contract.SAMPLE_SHA256, data=np.array([s.encode() for s in sums], dtype="S64"))
            checksums.update({(entry["file"], i): s for i, s in enumerate(sums)})
        entry["sha256"], entry["bytes"] = sha256_file(dst / entry["file"]), (dst / entry["file"]).stat().st_size
    for rec in manifest["samples"]:
        rec["sha256"] = checksums[(rec["shard"], rec["index"])]
    manifest["schema_version"] = 1
    (dst / contract.MANIFEST_NAME).write_text(json.dumps(manifest, indent=1))
    return dst
