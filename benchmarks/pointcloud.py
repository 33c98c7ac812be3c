"""Point-cloud fusion: seconds per frame at 256 x 512, and peak memory against the points written.

Two implementations fuse the same frames of a ``datagen synth`` sequence
(its GT depth and GT moving masks stand in for D_t^S and the aux masks, so
that the timing is the fusion alone and no build-masks run is needed):

* ``streaming``: this project's (:func:`monorec.cloud_fusion.frame_points` of
  :func:`datagen.cloud.run_frames.run_frame`, :class:`monorec.ply.PlyWriter`): per frame, select,
  back-project, append to the body file; the header and body are joined at the end;
* ``voxel``: streaming with ``--voxel 0.05`` (one key per point written is kept);
* ``official``: the official ``create_pointcloud.py`` / ``PLYSaver`` way,
  re-implemented step by step: the same selection and back-projection, every
  point appended as six Python floats to one ``array('f')`` kept in memory,
  written (float colours) at the end.

Each (implementation, frame count) runs in a fresh process; peak memory is
the largest resident set (``/proc/self/statm``, sampled after every frame and
after writing) less its value after the first frame (imports, reader and
torch warm-up excluded), so it shows what grows with the cloud. Seconds per frame are medians over the frames
(reading the inputs included, the same for both). With ``--masks OUT
--dataset DIR`` the whole ``datagen pointcloud`` command is also timed on an
existing build-masks run (the stage cache read included).

    python benchmarks/pointcloud.py [--frames 24 96] [--work DIR] [--masks OUT --dataset DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from array import array
from pathlib import Path

import numpy as np
import torch

from datagen.cloud.run_frames import run_frame
from datagen.config import load_pipeline_config
from datagen.readers import open_sequence
from datagen.synth import synthesize
from monorec.cloud_fusion import frame_points
from monorec.geometry import backproject
from monorec.ply import PlyWriter
from monorec.pointcloud import CloudOptions, keep_pixels

ROOT = Path(__file__).resolve().parents[1]
SIZE = (256, 512)
SEED = 5
IMPLEMENTATIONS = ("streaming", "official", "voxel")
VOXEL = 0.05  # metres, for the "voxel" row (streaming with down-sampling: 8 bytes of key per point kept)
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    """This process's resident set now, MB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


def inputs(dataset: Path, frame_id: int, reader):
    """GT depth (metres, 0 unknown), GT moving mask, image, intrinsics, pose of one frame."""
    frame = reader.read_frame(frame_id, stereo=False)
    inv = frame.gt_inv_depth
    depth = np.where(inv > 0, 1 / np.maximum(inv, 1e-12), 0).astype(np.float32)
    moving = np.load(dataset / "gt" / "00" / "moving" / f"{frame_id:06d}.npy")
    return depth, moving, frame.image, reader.intrinsics, frame.pose


def fuse_streaming(dataset: Path, reader, frames: int, out: Path, times: list, voxel=None) -> int:
    options = CloudOptions(voxel=voxel)
    with PlyWriter(out, voxel) as writer:
        for f in range(frames):
            start = time.perf_counter()
            depth, moving, image, k, pose = inputs(dataset, f, reader)
            writer.add(*frame_points(run_frame(f, depth, depth > 0, moving, image, k, pose), options))
            times.append(time.perf_counter() - start)
            times.append(("rss", rss_mb()))
    times.append(("rss", rss_mb()))
    return writer.count


def fuse_official(dataset: Path, reader, frames: int, out: Path, times: list) -> int:
    """The official PLYSaver's memory model: every point as six Python floats in one array, written at the end."""
    options = CloudOptions()
    data = array("f")
    for f in range(frames):
        start = time.perf_counter()
        depth, moving, image, k, pose = inputs(dataset, f, reader)
        d = torch.from_numpy(depth)[None, None]
        keep = keep_pixels(d, options, d > 0, torch.from_numpy(moving)[None, None])
        coords = backproject(d, torch.from_numpy(k)[None])
        pose_t = torch.from_numpy(pose)
        world = pose_t[:3, :3] @ coords + pose_t[:3, 3:]
        colour = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))).float().reshape(1, 3, -1)
        batch = torch.cat([world, colour], dim=1).permute(0, 2, 1)
        chosen = batch[keep.reshape(1, -1, 1).expand(-1, -1, 6)]
        data.extend(chosen.tolist())
        times.append(time.perf_counter() - start)
        times.append(("rss", rss_mb()))
    count = len(data) // 6
    with open(out, "wb") as fh:
        props = "".join(f"property float {n}\n" for n in ("x", "y", "z", "red", "green", "blue"))
        head = f"ply\nformat binary_little_endian 1.0\nelement vertex {count}\n{props}end_header\n"
        fh.write(head.encode("ascii"))
        data.tofile(fh)
    times.append(("rss", rss_mb()))
    return count


def child(impl: str, frames: int, dataset: Path, out: Path) -> None:
    torch.set_num_threads(1)
    cfg = load_pipeline_config(ROOT / "configs" / "classical.yaml")
    reader = open_sequence(dataset, "00", cfg.data)
    times: list = []
    start = time.perf_counter()
    if impl == "official":
        points = fuse_official(dataset, reader, frames, out, times)
    else:
        points = fuse_streaming(dataset, reader, frames, out, times, VOXEL if impl == "voxel" else None)
    total = time.perf_counter() - start
    rss = [v[1] for v in times if isinstance(v, tuple)]
    seconds = [v for v in times if not isinstance(v, tuple)]
    print(
        json.dumps(
            {
                "impl": impl,
                "frames": frames,
                "points": points,
                "s_per_frame": statistics.median(seconds),
                "total_s": total,
                "growth_mb": max(rss) - rss[0],
                "file_mb": out.stat().st_size / 2**20,
            }
        )
    )


def command_seconds(masks: Path, dataset: Path, work: Path) -> tuple[float, int, int]:
    """Seconds per frame of ``datagen pointcloud`` on an existing run (in this process, after one warm-up)."""
    from datagen.cli import main

    argv = ["pointcloud", "--dataset", str(dataset), "--sequences", "00", "--masks", str(masks)]
    assert main(argv + ["--out", str(work / "warm.ply"), "--frames", "0:1"]) == 0
    start = time.perf_counter()
    assert main(argv + ["--out", str(work / "cmd.ply")]) == 0
    seconds = time.perf_counter() - start
    from datagen.out.mask_files import list_masks
    from monorec.ply import read_ply

    frames = len(list_masks(masks, "00"))
    return seconds / frames, frames, len(read_ply(work / "cmd.ply"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[24, 96])
    parser.add_argument("--work", type=Path, default=None, help="where the synthetic scene is kept (reused)")
    parser.add_argument("--masks", type=Path, default=None, help="a build-masks OUT to time the command on")
    parser.add_argument("--dataset", type=Path, default=None, help="its dataset")
    parser.add_argument("--child", nargs=4, metavar=("IMPL", "FRAMES", "DATASET", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        impl, frames, dataset, out = args.child
        child(impl, int(frames), Path(dataset), Path(out))
        return
    work = args.work or Path(tempfile.mkdtemp(prefix="cloud-bench-"))
    dataset = work / "dataset"
    needed = max(args.frames)
    if not (dataset / "gt" / "00" / "moving" / f"{needed - 1:06d}.npy").is_file():
        print(f"rendering {needed} frames at {SIZE[0]}x{SIZE[1]} (seed {SEED}) into {dataset} ...", file=sys.stderr)
        synthesize(dataset, frames=needed, seed=SEED, size=SIZE)
    rows = []
    for frames in args.frames:
        for impl in IMPLEMENTATIONS:
            cmd = [sys.executable, __file__, "--child", impl, str(frames), str(dataset), str(work / f"{impl}.ply")]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"\nfusion at {SIZE[0]}x{SIZE[1]}, depth 3-20 m, official ROI, moving pixels removed; one thread per process")
    head = f"{'impl':<10} {'frames':>6} {'points':>9} {'s/frame':>8} {'total s':>8} {'peak growth MB':>15}"
    head += f" {'B/point':>8} {'file MB':>8}"
    print(head + "\n" + "-" * len(head))
    for r in rows:
        per_point = r["growth_mb"] * 2**20 / max(r["points"], 1)
        print(
            f"{r['impl']:<10} {r['frames']:>6} {r['points']:>9} {r['s_per_frame']:>8.4f} {r['total_s']:>8.2f} "
            f"{r['growth_mb']:>15.1f} {per_point:>8.1f} {r['file_mb']:>8.1f}"
        )
    for frames in args.frames:
        s, o, _ = (next(r for r in rows if r["impl"] == i and r["frames"] == frames) for i in IMPLEMENTATIONS)
        print(
            f"{frames} frames: official / streaming s/frame {o['s_per_frame'] / s['s_per_frame']:.2f}, "
            f"peak growth {o['growth_mb']:.1f} MB vs {s['growth_mb']:.1f} MB"
        )
    if args.masks is not None:
        per_frame, frames, points = command_seconds(args.masks, args.dataset, work)
        print(f"datagen pointcloud on {args.masks}: {frames} frames, {points} points, {per_frame:.3f} s per frame")


if __name__ == "__main__":
    main()
