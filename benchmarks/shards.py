"""Shards against folders: loader throughput, read checks, bytes per sample, build time, HDF5 filters.

One run, on the same samples:

1. writes a KITTI-layout sequence at KITTI's source size (1226 x 370 PNGs with
   smooth texture plus noise, tuned to KITTI's ~800 kB per PNG and decode
   time; left, right, DVSO-like sparse depth (at most one point per 4 x 4 block,
   as DSO selects them) and annotated-LiDAR-like GT depth) and masks at the
   target size;
2. builds shards from it (in-process, and on 2 dask workers), timing per 100
   samples, and copies with other read checks (fletcher32 on the images too;
   no checksums at all);
3. measures samples/s through ``DataLoader(batch_size=8, num_workers=2,
   shuffle=True)`` from the folders (the readers: PNG decode, crop, resize,
   depth scatter) and from the shards (:class:`monorec.data.ShardDataset`),
   both with the training target (``--target sparse``: DVSO only, as the
   official loader with ``dso_depth``; ``gt``: LiDAR only):
   the float path, and the uint8 path with :func:`monorec.data.to_network`
   on every batch in the main process; each with the shipped read checks
   (the images' CRC-32 over their raw chunk, HDF5's per-chunk fletcher32 on
   the other datasets), fletcher32 on the images too, no checks, and the
   stored per-sample SHA-256 checked on every read; and the shipped checks
   through :class:`monorec.shard_loader.ShardLoader` (same batch size,
   workers and shuffling; samples written in place into reused shared
   memory): float, uint8 with ``to_network`` in the main process, and uint8
   left for the training device;
4. compares HDF5 filters (none, lzf, gzip-1; images and targets) for bytes
   per sample and random single-sample reads, on these samples and, when
   ``../shared/data/kitti_example`` is there, on the real KITTI frame 169,
   and the read checks' cost on single-sample reads.

Numbers are medians over ``--repeats`` timed epochs after one warm-up epoch
(persistent workers; epochs of all loaders alternate, so a noisy machine
slows them alike), from a warm page cache for every source. The "ceiling"
rows send preallocated tensors of a sample's sizes (float32 or uint8 images)
through the same DataLoader: what worker-to-main transfer alone allows.

    python benchmarks/shards.py [--samples 128] [--repeats 5] [--out DIR] [--set shards.target_compression=none ...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import torch
from PIL import Image
from torch.utils.data import DataLoader, Dataset

from datagen.config import load_pipeline_config
from datagen.readers import open_sequence
from datagen.readers.depth_targets import dvso_inverse_depth, lidar_inverse_depth
from datagen.shards import build_shards, plan_build, run_plan
from datagen.shards.layout import ShardLayout
from datagen.shards.manifest import write_manifest
from datagen.shards.samples import cast_to_layout
from datagen.shards.writer import write_shard
from monorec import data as contract
from monorec.data import ShardDataset, to_network
from monorec.frames import frame_offsets
from monorec.shard_loader import ShardLoader
from workflows import ClusterOptions

SOURCE_HW = (370, 1226)  # KITTI 07
TEXTURE_CELLS = (24, 80)  # low-res noise upsampled into smooth texture
TEXTURE_NOISE = 4.0  # per-pixel noise sigma: ~800 kB PNGs, like KITTI's
SHIFT_PER_FRAME = 4  # pixels the texture moves between frames
GT_DENSITY = 0.15  # fraction of source pixels with a LiDAR value
DVSO_BLOCK = 4  # DSO keeps at most one point per block of 4 x 4 pixels (datagen/synth/sparse.py)
DVSO_KEEP = 0.6  # fraction of blocks with a point
KITTI_P2 = (707.0912, 0.0, 601.8873, 0.0, 0.0, 707.0912, 183.1104, 0.0, 0.0, 0.0, 1.0, 0.0)
BASELINE_M = 0.5379045
BATCH, WORKERS = 8, 2
PER_100 = 100
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
MB = 1e6
FILTERS = [("none", "none"), ("lzf", "lzf"), ("gzip", "gzip"), ("none", "lzf"), ("none", "gzip")]
BIG = (contract.IMAGES, contract.SPARSE_DEPTH, contract.GT_DEPTH, contract.MVOBJ_MASK, contract.MVOBJ_IGNORE)
REAL_COPIES = 32  # samples made from the one real KITTI keyframe for the filter table
SHARED = Path(os.environ.get("MONOREC_SHARED", Path(__file__).resolve().parents[2] / "shared"))
KITTI_EXAMPLE = SHARED / "data" / "kitti_example"


# ---------------------------------------------------------------- the dataset


def write_dataset(root: Path, frames: int, seed: int) -> None:
    """A stereo KITTI-layout sequence ``00`` at KITTI's source size."""
    rng = np.random.default_rng(seed)
    h, w = SOURCE_HW
    seq = root / "sequences" / "00"
    for sub in ("image_2", "image_3", "image_depth_annotated", "image_depth_sparse"):
        (seq / sub).mkdir(parents=True, exist_ok=True)
    width = w + SHIFT_PER_FRAME * frames + 16
    cells = (TEXTURE_CELLS[0], TEXTURE_CELLS[1] * width // w)
    low = rng.integers(0, 255, (*cells, 3), dtype=np.uint8)
    pano = np.asarray(Image.fromarray(low).resize((width, h), Image.BICUBIC)).astype(np.float32)
    for f in range(frames):
        for sub, dx in (("image_2", 0), ("image_3", 12)):  # the right view: a small disparity
            x = f * SHIFT_PER_FRAME + dx
            img = np.clip(pano[:, x : x + w] + rng.normal(0, TEXTURE_NOISE, (h, w, 3)), 0, 255).astype(np.uint8)
            Image.fromarray(img).save(seq / sub / f"{f:06d}.png")
        depth = rng.integers(5 * 256, 80 * 256, (h, w)).astype(np.uint16)
        depth[rng.random((h, w)) > GT_DENSITY] = 0
        Image.fromarray(depth).save(seq / "image_depth_annotated" / f"{f:06d}.png")
        Image.fromarray(_dvso_points(rng, h, w)).save(seq / "image_depth_sparse" / f"{f:06d}.png")
    p2 = np.array(KITTI_P2).reshape(3, 4)
    p3 = p2.copy()
    p3[0, 3] = -p2[0, 0] * BASELINE_M
    lines = [f"P{i}: " + " ".join(f"{v:e}" for v in p.ravel()) for i, p in enumerate((p2, p3, p2, p3))]
    (seq / "calib.txt").write_text("\n".join(lines) + "\n")
    (seq / "times.txt").write_text("".join(f"{0.1 * i:e}\n" for i in range(frames)))
    (root / "poses").mkdir(exist_ok=True)
    poses = []
    for f in range(frames):
        pose = np.eye(4)[:3]
        pose[2, 3] = 0.8 * f
        poses.append(" ".join(f"{v:e}" for v in pose.ravel()))
    (root / "poses" / "00.txt").write_text("\n".join(poses) + "\n")


def _dvso_points(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """uint16 DVSO-encoded values at one random pixel of ``DVSO_KEEP`` of the 4 x 4 blocks, 0 elsewhere."""
    bh, bw = h // DVSO_BLOCK, w // DVSO_BLOCK
    keep = rng.random((bh, bw)) < DVSO_KEEP
    ys = np.arange(bh)[:, None] * DVSO_BLOCK + rng.integers(0, DVSO_BLOCK, (bh, bw))
    xs = np.arange(bw)[None, :] * DVSO_BLOCK + rng.integers(0, DVSO_BLOCK, (bh, bw))
    out = np.zeros((h, w), np.uint16)
    out[ys[keep], xs[keep]] = rng.integers(500, 20000, int(keep.sum()))
    return out


def write_masks(root: Path, frames: int, hw: tuple[int, int], seed: int) -> None:
    """Masks in the official layout; every third frame has a moving block.

    Recorded in ``root/record.json`` as one build-masks run's (build-shards packs only recorded masks).
    """
    from datagen.out.record import OutputRecord, file_entry, relative_name

    rng = np.random.default_rng(seed)
    d = root / "sequences" / "00" / "mvobj_mask"
    d.mkdir(parents=True, exist_ok=True)
    flags, written = {}, {}
    for f in range(frames):
        m = np.zeros(hw, bool)
        if f % 3 == 0:
            y, x = rng.integers(0, hw[0] // 2), rng.integers(0, hw[1] // 2)
            m[y : y + hw[0] // 5, x : x + hw[1] // 6] = True
        np.save(d / f"{f:06d}.npy", m)
        flags[str(f)] = bool(m.any())
        written[("export", "00", f)] = d / f"{f:06d}.npy"
    (root / "sequences" / "00" / "index_mask.json").write_text(json.dumps(flags))
    written[("index", "00", None)] = root / "sequences" / "00" / "index_mask.json"
    record = OutputRecord.load(root)
    for owner, path in written.items():
        record.put(owner, {relative_name(root, path): file_entry(path.read_bytes())}, "benchmark")
    record.config_hash = "benchmark"
    record.save()


class FolderDataset(Dataset):
    """The same samples, built per item from the folders by the readers (as the official loader)."""

    def __init__(self, root: Path, masks: Path, data, frame_ids: list[int], target: str):
        self.reader = open_sequence(root, "00", data)
        self.masks = masks
        self.frame_ids = frame_ids
        self.offsets = frame_offsets(data.frame_count, data.dilation)
        self.target = target

    def __len__(self) -> int:
        return len(self.frame_ids)

    def __getitem__(self, i: int):
        r, f = self.reader, self.frame_ids[i]
        key = r.read_frame(f, depth=False)
        net = lambda img: torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).float().div_(255).sub_(0.5)  # noqa: E731
        k = torch.from_numpy(key.intrinsics)
        sample = {
            "keyframe": net(key.image),
            "keyframe_pose": torch.from_numpy(key.pose),
            "keyframe_intrinsics": k,
            "frames": [net(r.read_image(f + o)) for o in self.offsets],
            "poses": [torch.from_numpy(r.pose(f + o)) for o in self.offsets],
            "intrinsics": [k for _ in self.offsets],
            "sequence": torch.tensor([0], dtype=torch.int32),
            "image_id": torch.tensor([f], dtype=torch.int32),
            "stereoframe": net(key.stereo_image),
            "stereoframe_pose": torch.from_numpy(key.stereo_pose),
            "stereoframe_intrinsics": k,
        }
        mask = np.load(self.masks / "sequences" / "00" / "mvobj_mask" / f"{f:06d}.npy")
        sample["mvobj_mask"] = torch.from_numpy(mask.astype(np.float32))[None]
        return sample, torch.from_numpy(self._target(f))[None]

    def _target(self, f: int) -> np.ndarray:
        """The one depth file the target needs (official: ``dso_depth`` or ``lidar_depth``), decoded by the readers."""
        r, src = self.reader, self.reader.source
        if self.target == "gt":
            return lidar_inverse_depth(src.gt_depth[f], r.crop_box, r.target_hw)
        cal = src.calibration
        return dvso_inverse_depth(
            src.sparse_depth[f], r.crop_box, r.target_hw, src.source_hw, cal.fx, r.dvso_baseline_constant
        )


# ---------------------------------------------------------------- measuring


class ViaShardLoader:
    """A dataset the table reads through :class:`monorec.shard_loader.ShardLoader` instead of a DataLoader."""

    def __init__(self, inner: ShardDataset, convert: bool = True):
        self.inner, self.convert = inner, convert


def _loader(dataset, seed: int):
    if isinstance(dataset, ViaShardLoader):
        return ShardLoader(
            dataset.inner,
            batch_size=BATCH,
            shuffle=True,
            num_workers=WORKERS,
            generator=torch.Generator().manual_seed(seed),
        )
    return DataLoader(
        dataset,
        batch_size=BATCH,
        num_workers=WORKERS,
        shuffle=True,
        persistent_workers=True,
        generator=torch.Generator().manual_seed(seed),
    )


def _worker_cpu_s(loader: DataLoader) -> float:
    """CPU seconds (user + system) the loader's live worker processes have used so far (Linux /proc)."""
    if isinstance(loader, ShardLoader):
        procs = [proc for proc, _, _ in loader._workers]
    else:
        procs = getattr(getattr(loader, "_iterator", None), "_workers", [])
    total = 0.0
    for proc in procs:
        try:
            fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return math.nan
        total += (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime, stime
    return total


def _epoch_rate(loader, convert: bool) -> tuple[float, float]:
    """Samples/s of one epoch and CPU ms per sample (main process + workers).

    uint8 batches are turned into network input here (the trainer's work).
    """
    start, cpu, workers = time.perf_counter(), time.process_time(), _worker_cpu_s(loader)
    n = 0
    for sample, _ in loader:
        if convert and sample["keyframe"].dtype == torch.uint8:
            sample = to_network(sample)
        n += len(sample["image_id"])
    used = time.process_time() - cpu + _worker_cpu_s(loader) - workers
    return n / (time.perf_counter() - start), used / n * 1e3


def loader_rates(datasets: dict[str, Dataset], repeats: int, seed: int) -> tuple[dict[str, float], dict[str, float]]:
    """Median samples/s and CPU ms per sample per dataset over ``repeats`` epochs after a warm-up epoch.

    Epochs of the datasets alternate, so a noisy machine slows them alike;
    workers persist, so start-up is not timed. CPU time (main process and
    workers) does not count waiting for a core, so it compares loaders on a
    shared machine where wall-clock rates mostly measure the share they got.
    """
    loaders = {name: _loader(ds, seed) for name, ds in datasets.items()}
    rates: dict[str, list[float]] = {name: [] for name in loaders}
    cpus: dict[str, list[float]] = {name: [] for name in loaders}
    for epoch in range(repeats + 1):
        for name, loader in loaders.items():
            rate, cpu = _epoch_rate(loader, getattr(datasets[name], "convert", True))
            if epoch:
                rates[name].append(rate)
                cpus[name].append(cpu)
    median = lambda d: {name: statistics.median(v) for name, v in d.items()}  # noqa: E731
    return median(rates), median(cpus)


# Read checks compared: (layout changes, check_reads). Shipped: the images' CRC-32, fletcher32 on the rest.
CHECKS = {
    "CRC-32 images + fletcher32 (shipped)": ({}, True),
    "fletcher32 everywhere": ({"image_check": "fletcher32"}, True),
    "no read check": ({"image_check": "none", "fletcher32": False}, False),
    "SHA-256 on read": ({"image_check": "none", "fletcher32": False}, True),
}
SHIPPED = "CRC-32 images + fletcher32 (shipped)"


def rewrite_layout(src: Path, dst: Path, **changes) -> Path:
    """A copy of a shard folder with other layout settings (the same samples, new files and manifest)."""
    layout, samples = read_arrays(src)
    new = ShardLayout(**{**layout.__dict__, **changes})
    manifest = contract.load_manifest(src)
    dst.mkdir(parents=True, exist_ok=True)
    start = 0
    for entry in manifest["shards"]:
        n = int(entry["samples"])
        written = write_shard(
            dst / entry["file"], (cast_to_layout(a, new) for a in samples[start : start + n]), n, new, {}
        )
        entry["sha256"], entry["bytes"] = written.sha256, written.bytes
        start += n
    manifest["layout"] = {**manifest["layout"], **new.as_plain()}
    write_manifest(dst, manifest)
    return dst


def shard_datasets(shards: Path, work: Path, target: str) -> dict[str, Dataset]:
    """The shard loaders of the table: float and uint8 images, each with every way of checking reads."""
    folders = {}
    for check, (changes, _) in CHECKS.items():
        key = tuple(sorted(changes.items()))
        if key not in folders:
            folders[key] = rewrite_layout(shards, work / f"shards-{len(folders)}", **changes) if changes else shards
    out = {}
    for images in ("float", "uint8"):
        name = "float" if images == "float" else "uint8 + to_network"
        for check, (changes, check_reads) in CHECKS.items():
            folder = folders[tuple(sorted(changes.items()))]
            out[f"{name}, {check}"] = ShardDataset(folder, target=target, images=images, check_reads=check_reads)
    return out


class Unconverted(Dataset):
    """A uint8 dataset whose batches the benchmark does not convert: the trainer converts them on its device."""

    convert = False

    def __init__(self, inner: Dataset):
        self.inner = inner

    def __len__(self) -> int:
        return len(self.inner)

    def __getitem__(self, i: int):
        return self.inner[i]


class ToNetwork(Dataset):
    """A uint8 dataset whose items are converted in-process (for the per-item times)."""

    def __init__(self, inner: Dataset):
        self.inner = inner

    def __len__(self) -> int:
        return len(self.inner)

    def __getitem__(self, i: int):
        sample, target = self.inner[i]
        return to_network(sample), target


class SameSizeDataset(Dataset):
    """Preallocated tensors of a sample's sizes: the DataLoader's own ceiling (worker -> main copies)."""

    def __init__(self, like: tuple[dict, torch.Tensor], n: int, convert: bool = True):
        self.sample, self.target, self.n = like[0], like[1], n
        self.convert = convert  # False: uint8 batches are not turned into network input (transfer only)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int):
        return self.sample, self.target


def item_ms(dataset: Dataset, repeats: int) -> float:
    """Median CPU milliseconds of one ``__getitem__`` in this process (1 torch thread, as in a worker)."""
    times = []
    for _ in range(repeats):
        for i in range(len(dataset)):
            start = time.thread_time()
            dataset[i]
            times.append(time.thread_time() - start)
    return statistics.median(times) * 1e3


def read_arrays(shard_dir: Path) -> tuple[ShardLayout, list[dict]]:
    """Every sample's arrays back from a shard folder (for the filter table)."""
    m = contract.load_manifest(shard_dir)
    lay = m["layout"]
    layout = ShardLayout(
        tuple(lay["target_size"]),
        tuple(lay["frame_offsets"]),
        lay["dilation"],
        lay["stereo"],
        lay["masks"],
        lay["sparse_depth"],
        lay["gt_depth"],
        ignore=lay.get("ignore", False),
    )
    names = list(layout.sample_shapes())
    out = []
    for s in m["shards"]:
        with h5py.File(shard_dir / s["file"], "r") as h:
            for i in range(int(s["samples"])):
                out.append({n: h[n][i] for n in names})
    return layout, out


def filter_table(layout: ShardLayout, samples: list[dict], tmp: Path, repeats: int, seed: int) -> list[dict]:
    """Bytes/sample, write and random single-sample read time per (image, target) filter pair."""
    rows = []
    rng = np.random.default_rng(seed)
    big = [
        n
        for n in (contract.IMAGES, contract.SPARSE_DEPTH, contract.GT_DEPTH, contract.MVOBJ_MASK)
        if n in layout.sample_shapes()
    ]
    for image_f, target_f in FILTERS:
        lay = ShardLayout(**{**layout.__dict__, "image_compression": image_f, "target_compression": target_f})
        path = tmp / f"filters-{image_f}-{target_f}.h5"
        start = time.perf_counter()
        write_shard(path, (cast_to_layout(s, lay) for s in samples), len(samples), lay, {})
        write_s = (time.perf_counter() - start) / len(samples)
        reads = []
        with h5py.File(path, "r") as h:
            dsets = [h[n] for n in big]
            for _ in range(repeats):
                for i in rng.permutation(len(samples)):
                    t = time.perf_counter()
                    for d in dsets:
                        d[i]
                    reads.append(time.perf_counter() - t)
            image_bytes = h[contract.IMAGES].id.get_storage_size() / len(samples)
        rows.append(
            {
                "images": _name(image_f),
                "targets": _name(target_f),
                "mb_per_sample": path.stat().st_size / len(samples) / MB,
                "image_mb": image_bytes / MB,
                "write_ms": write_s * 1e3,
                "read_ms": statistics.median(reads) * 1e3,
            }
        )
        path.unlink()
    return rows


def check_table(layout: ShardLayout, samples: list[dict], tmp: Path, repeats: int, seed: int) -> dict[str, float]:
    """Median CPU ms of a random single-sample read (shipped filters) with each read check of ``CHECKS``.

    Reads as :class:`monorec.data.ShardDataset` does: every large dataset;
    unfiltered, uncompressed images as their raw chunk. CPU time of this
    thread (the reads are in the page cache), so waiting for a core on a
    shared machine does not count.
    """
    rng = np.random.default_rng(seed)
    out = {}
    for name, (changes, check_reads) in CHECKS.items():
        lay = ShardLayout(**{**layout.__dict__, **changes})
        path = tmp / "checks.h5"
        write_shard(path, (cast_to_layout(s, lay) for s in samples), len(samples), lay, {})
        names = list(lay.sample_shapes())
        sha = check_reads and lay.image_check == "none" and not lay.fletcher32
        crc = check_reads and lay.image_check == contract.CRC32
        reads = []
        with h5py.File(path, "r") as h:
            small = {n: h[n][()] for n in names if n not in BIG}
            stored = h[contract.SAMPLE_SHA256][()]
            dsets = {n: h[n] for n in names if n in BIG and n != contract.IMAGES}
            images = h[contract.IMAGES]
            raw = images.compression is None and not images.fletcher32
            for _ in range(repeats):
                for i in rng.permutation(len(samples)):
                    t = time.thread_time()
                    if raw:
                        img = np.empty(images.shape[1:], np.uint8)
                        images.id.read_direct_chunk((i, 0, 0, 0, 0), out=img.reshape(-1))
                    else:
                        img = images[i]
                    arrays = {contract.IMAGES: img, **{n: d[i] for n, d in dsets.items()}}
                    if crc:
                        assert contract.image_crc32(img) == small[contract.IMAGE_CRC32][i]
                    if sha:
                        arrays.update({n: a[i] for n, a in small.items()})
                        assert contract.sample_checksum(arrays) == stored[i].decode()
                    reads.append(time.thread_time() - t)
        out[name] = statistics.median(reads) * 1e3
        path.unlink()
    return out


def real_kitti_samples(data) -> tuple[ShardLayout, list[dict]] | None:
    """The real KITTI keyframe 169 (no mask), rolled sideways into distinct copies."""
    if not (KITTI_EXAMPLE / "sequences" / "07").is_dir():
        return None
    from datagen.shards.samples import build_sample

    r = open_sequence(KITTI_EXAMPLE, "07", data)
    layout = ShardLayout(tuple(data.target_size), (-1, 1), 1, True, False, False, True)
    base = build_sample(r, 169, layout, 0)
    out = []
    for k in range(REAL_COPIES):
        s = dict(base)
        s[contract.IMAGES] = np.roll(base[contract.IMAGES], 7 * k, axis=3)  # (V, 3, H, W): sideways
        s[contract.GT_DEPTH] = np.roll(base[contract.GT_DEPTH], 7 * k, axis=1)
        out.append(s)
    return layout, out


def _name(f: str) -> str:
    return "gzip-1" if f == "gzip" else f


def _dir_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


# ---------------------------------------------------------------------- main


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=128, help="training samples (frames = samples + 2)")
    p.add_argument("--repeats", type=int, default=5, help="timed epochs / read passes (median)")
    p.add_argument("--out", type=Path, default=None, help="work folder (default: a temporary one, removed)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--loaders-only", action="store_true", help="skip the HDF5 filter and read-check tables")
    p.add_argument(
        "--target", choices=("sparse", "gt"), default="sparse", help="depth target both loaders read (default sparse)"
    )
    p.add_argument("--no-dask", action="store_true", help="skip the 2-worker dask build")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for the shards built (e.g. shards.target_compression=none); repeatable",
    )
    args = p.parse_args(argv)
    work = args.out or Path(tempfile.mkdtemp(prefix="shards-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # the loader's workers do the work; keep the main process from competing
    try:
        return _run(args, work)
    finally:
        if args.out is None:
            shutil.rmtree(work, ignore_errors=True)


def _run(args, work: Path) -> int:
    frames = args.samples + 2
    cfg = load_pipeline_config(None, ["shards.samples_per_shard=64", *args.overrides])
    root, masks, shards = work / "dataset", work / "masks", work / "shards"
    print(
        f"writing {frames} frames of {SOURCE_HW[1]}x{SOURCE_HW[0]} (left, right, DVSO and GT depth) to {root} ...",
        file=sys.stderr,
    )
    t = time.perf_counter()
    write_dataset(root, frames, args.seed)
    write_masks(masks, frames, tuple(cfg.data.target_size), args.seed)
    print(f"  {time.perf_counter() - t:.1f} s", file=sys.stderr)

    # Build: in-process, then on 2 dask workers (cluster start-up excluded).
    t = time.perf_counter()
    summary = build_shards(root, ["00"], cfg, shards, masks)
    build_1 = time.perf_counter() - t
    build_2 = None if args.no_dask else _dask_build(root, cfg, work / "shards-dask", masks)
    n = summary.samples

    print("loading through DataLoader ...", file=sys.stderr)
    load_before = os.getloadavg()
    ids = [s["frame_id"] for s in contract.load_manifest(shards)["samples"]]
    folder_ds = FolderDataset(root, masks, cfg.data, ids, args.target)
    shard_sets = shard_datasets(shards, work, args.target)
    floats, uint8 = shard_sets[f"float, {SHIPPED}"], shard_sets[f"uint8 + to_network, {SHIPPED}"]
    ceilings = {
        "ceiling, float32 images": SameSizeDataset(floats[0], n),
        "ceiling, uint8 images + to_network": SameSizeDataset(uint8[0], n),
        "ceiling, uint8 images, transfer only": SameSizeDataset(uint8[0], n, convert=False),
    }
    on_device = {f"uint8, {SHIPPED}, to_network left to the training device": Unconverted(uint8)}
    via = {
        f"ShardLoader: float, {SHIPPED}": ViaShardLoader(floats),
        f"ShardLoader: uint8 + to_network, {SHIPPED}": ViaShardLoader(uint8),
        f"ShardLoader: uint8, {SHIPPED}, to_network left to the training device": ViaShardLoader(uint8, False),
    }
    rates, cpus = loader_rates(
        {"folders (readers)": folder_ds, **shard_sets, **on_device, **via, **ceilings}, args.repeats, args.seed
    )
    items = {"folders (readers)": item_ms(folder_ds, 1)}
    for name, ds in shard_sets.items():
        items[name] = item_ms(ToNetwork(ds) if ds.images == "uint8" else ds, 1)
    load_after = os.getloadavg()
    folder_rate = rates["folders (readers)"]
    source_bytes = _dir_bytes(root / "sequences") + _dir_bytes(masks)

    print(
        f"\nshards vs folders: {n} samples of {cfg.data.target_size[1]}x{cfg.data.target_size[0]}, "
        f"{len(contract.load_manifest(shards)['layout']['views'])} images each, from {SOURCE_HW[1]}x{SOURCE_HW[0]} "
        f"PNGs; target {args.target}; DataLoader(batch_size={BATCH}, num_workers={WORKERS}, shuffle=True); "
        f"median of {args.repeats} epochs; {os.cpu_count()} CPUs; load average "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after"
    )
    folder_cpu = cpus["folders (readers)"]
    print(
        "| loader | samples/s | vs folders | CPU ms per sample (main + workers) | vs folders "
        "| CPU ms per item, in-process |"
    )
    print("|---|---|---|---|---|---|")
    for name, rate in rates.items():
        item = f"{items[name]:.1f}" if name in items else "-"
        cpu = cpus[name]
        print(f"| {name} | {rate:.1f} | {rate / folder_rate:.1f}x | {cpu:.1f} | {folder_cpu / cpu:.1f}x | {item} |")
    print("\nread checks: cost against the same loader without checks (samples/s; CPU ms per sample; per item)")
    others = [c for c in CHECKS if c != "no read check"]
    print("| images | " + " | ".join(others) + " |")
    print("|---|" + "---|" * len(others))
    for name in ("float", "uint8 + to_network"):
        base = f"{name}, no read check"
        cells = []
        for check in others:
            key = f"{name}, {check}"
            slower = rates[base] / rates[key] - 1
            cpu = cpus[key] / cpus[base] - 1
            per_item = items[key] / items[base] - 1
            cells.append(f"{100 * slower:+.0f}%; {100 * cpu:+.0f}%; {100 * per_item:+.0f}%")
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\n| measure | shards | folders |")
    print("|---|---|---|")
    print(
        f"| MB on disk per sample | {summary.bytes / n / MB:.2f} | {source_bytes / n / MB:.2f} (source PNGs + masks) |"
    )
    print(f"| build s per 100 samples, 1 process | {build_1 / n * PER_100:.1f} | - |")
    if build_2 is not None:
        print(f"| build s per 100 samples, 2 dask workers | {build_2 / n * PER_100:.1f} | - |")
    if args.loaders_only:
        return 0

    layout, samples = read_arrays(shards)
    tables = [("synthetic", layout, samples)]
    real = real_kitti_samples(cfg.data)
    if real is not None:
        tables.append(("real KITTI 07/169", *real))
    for label, lay, smp in tables:
        rows = filter_table(lay, smp, work, args.repeats, args.seed)
        print(
            f"\nHDF5 filters, {label} samples ({len(smp)}), random single-sample reads of every large "
            f"dataset (images, depth, mask), median of {args.repeats * len(smp)}"
        )
        print("| images | depth+mask | MB/sample | of which images | write ms/sample | read ms/sample |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['images']} | {r['targets']} | {r['mb_per_sample']:.3f} | {r['image_mb']:.3f} | "
                f"{r['write_ms']:.1f} | {r['read_ms']:.2f} |"
            )
        checks = check_table(lay, smp, work, args.repeats, args.seed)
        print(f"\nread checks, {label} samples, shipped filters: random single-sample read, CPU ms (median)")
        print("| " + " | ".join(checks) + " |")
        print("|---|" + "---|" * (len(checks) - 1))
        base = checks["no read check"]
        print("| " + " | ".join(f"{v:.2f} ({100 * (v / base - 1):+.0f}%)" for v in checks.values()) + " |")
    return 0


def _dask_build(root: Path, cfg, out: Path, masks: Path) -> float | None:
    """Seconds to build on a 2-worker LocalCluster (start-up excluded); None without distributed."""
    try:
        from distributed import LocalCluster
    except ImportError:
        return None
    plan = plan_build(root, ["00"], cfg, out, masks)
    with LocalCluster(
        n_workers=WORKERS, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        t = time.perf_counter()
        run_plan(plan, ClusterOptions(scheduler=cluster.scheduler_address), progress=False)
        return time.perf_counter() - t


if __name__ == "__main__":
    sys.exit(main())
