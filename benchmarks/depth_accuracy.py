"""Accuracy of the classical depth stage, before and after its OpenCV plane sweep, on the same frames.

For each synthetic seed (``datagen synth``, made once under ``--data``) and,
with ``--kitti``, the KITTI example (../shared/data/kitti_example, sequence
07, DVSO poses), every keyframe with a temporal frame gets D_t and D_t^S from
``datagen.stages.depth_classical`` of commit bb10e02, the stage before its
OpenCV plane sweep ("old": ``--baseline-commit``, checked out in a git
worktree, or ``--baseline-code DIR``; run in a child process with that
checkout's configs/classical.yaml, benchmarks/common.py), and of this code
("new", optionally with ``--set`` overrides). Printed per seed: abs_rel against the ground truth on the pixels
each map flags valid (``monorec.metrics.depth_metrics``, 80 m cap, pooled over
the frames) and coverage (valid share of the ground-truth pixels of at most
80 m), old and new, for D_t and D_t^S.

Issue 12's bar: new abs_rel at most 0.005 above old, coverage at most 0.02 below.

    python benchmarks/depth_accuracy.py --seeds 20-22 [--frames 24] [--kitti] [--set KEY=VALUE ...]
        [--baseline-commit REV | --baseline-code DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import common
import numpy as np
import torch

CONFIG = Path("configs") / "classical.yaml"  # of this checkout, and of the baseline's
SIZE = (256, 512)
MAX_DEPTH = 80.0
ABS_REL_SLACK, COVERAGE_SLACK = 0.005, 0.02  # issue 12
MAP_FIELDS = ("temporal", "temporal_valid", "static", "static_valid")  # of a DepthMaps


def frames_of(config: Path, root: Path, sequence: str, overrides: list[str]):
    """(config, [(views, gt depth (H, W) metres, 0 = unknown)]) of every keyframe with a temporal frame."""
    from datagen.config import load_pipeline_config
    from datagen.masks.pipeline import neighbour_ids, read_views
    from datagen.readers import open_sequence

    cfg = load_pipeline_config(config, overrides)
    reader = open_sequence(root, sequence, cfg.data)
    out = []
    for f in reader.frame_ids:
        if not neighbour_ids(reader, f, cfg):
            continue
        inv = reader.read_frame(f).gt_inv_depth
        gt = np.where(inv > 0, 1 / np.maximum(inv, 1e-9), 0).astype(np.float32)
        out.append((read_views(reader, f, cfg), gt))
    return cfg, out


def depth_maps(config: str, root: str, sequence: str, overrides: list[str], threads: int):
    """(the classical stage's DepthMaps of every keyframe of :func:`frames_of`, their gt depths, seconds per frame)."""
    from datagen.stages.depth_classical import classical_depth
    from datagen.threads import fixed_threads

    cfg, frames = frames_of(Path(config), Path(root), sequence, overrides)
    with fixed_threads(threads):
        start = time.perf_counter()
        maps = [classical_depth(v, cfg.cost_volume, cfg.depth.classical) for v, _ in frames]
        seconds = (time.perf_counter() - start) / len(frames)
    return maps, [gt for _, gt in frames], seconds


def saved_depth_maps(config: str, root: str, sequence: str, overrides: list[str], threads: int, out: str) -> float:
    """:func:`depth_maps` for the baseline process: the maps saved to ``out`` (.npz); seconds per frame."""
    maps, _, seconds = depth_maps(config, root, sequence, overrides, threads)
    np.savez(out, **{f"{name}_{i}": getattr(m, name) for i, m in enumerate(maps) for name in MAP_FIELDS})
    return seconds


def loaded_depth_maps(path: Path, frames: int) -> list[SimpleNamespace]:
    """The maps :func:`saved_depth_maps` wrote, as objects with a DepthMaps' fields."""
    with np.load(path) as saved:
        if len(saved.files) != frames * len(MAP_FIELDS):
            raise RuntimeError(f"{path}: maps of {len(saved.files) // len(MAP_FIELDS)} frames, not {frames}")
        return [SimpleNamespace(**{name: saved[f"{name}_{i}"] for name in MAP_FIELDS}) for i in range(frames)]


def figures(maps: list, gts: list) -> dict[str, tuple[float, float]]:
    """{"temporal"|"static": (abs_rel, coverage)} pooled over frames."""
    from monorec.metrics import depth_metrics

    result = {}
    for name in ("temporal", "static"):
        depth = torch.from_numpy(np.stack([getattr(m, name) for m in maps]))[:, None]
        valid = np.stack([getattr(m, f"{name}_valid") for m in maps])
        gt = np.stack(gts)
        target = torch.from_numpy(np.where(valid, gt, 0).astype(np.float32))[:, None]
        known = (gt > 0) & (gt <= MAX_DEPTH)
        result[name] = (
            depth_metrics(depth, target, inverse=False)["abs_rel"],
            float((valid & known).sum() / known.sum()),
        )
    return result


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=common.parse_seeds, default=[])
    p.add_argument("--frames", type=int, default=24)
    p.add_argument("--kitti", action="store_true", help="also the KITTI example (MONOREC_SHARED or ../shared)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="new only")
    p.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "depth-accuracy-data")
    p.add_argument("--threads", type=int, default=1)
    common.add_baseline_options(p, common.CLASSICAL_DEPTH_BASELINE)
    args = p.parse_args()
    common.warn_if_other_code()

    import cv2

    from datagen.synth import synthesize
    from datagen.threads import fixed_threads

    scenes = []
    for seed in args.seeds:
        root = args.data / f"seed{seed}-{args.frames}"
        if not (root / "gt" / "00" / "instances.json").exists():
            synthesize(root, frames=args.frames, seed=seed, size=SIZE)
        scenes.append((f"seed {seed}", root, "00", []))
    if args.kitti:
        shared = Path(os.environ.get("MONOREC_SHARED", common.REPO.parent / "shared"))
        scenes.append(("KITTI 07", shared / "data" / "kitti_example", "07", ["data.poses=poses_dvso"]))
    code = common.baseline_code(args)
    new = " ".join(args.overrides) or "no overrides"
    print(f"config {CONFIG.name}; old: the code of {code}; new with {new}; threads {args.threads}")
    columns = ["D_t abs_rel", "D_t coverage", "D_t^S abs_rel", "D_t^S coverage"]
    common.print_markdown_head(["scene", "frames", *(h for c in columns for h in (f"{c} old", "new")), "within bar"])
    ok = True
    with common.BaselineProcess(Path(__file__).resolve(), code) as old, tempfile.TemporaryDirectory() as tmp:
        for name, root, sequence, base in scenes:
            saved = Path(tmp) / "old.npz"
            old_s = old.call(
                "saved_depth_maps", str(code / CONFIG), str(root), sequence, base, args.threads, str(saved)
            )
            config = str(common.REPO / CONFIG)
            maps_new, gts, new_s = depth_maps(config, str(root), sequence, base + args.overrides, args.threads)
            a, b = figures(loaded_depth_maps(saved, len(gts)), gts), figures(maps_new, gts)
            within = all(
                b[k][0] <= a[k][0] + ABS_REL_SLACK and b[k][1] >= a[k][1] - COVERAGE_SLACK
                for k in ("temporal", "static")
            )
            ok &= within
            cells = " | ".join(f"{a[k][i]:.4f} | {b[k][i]:.4f}" for k in ("temporal", "static") for i in (0, 1))
            print(f"| {name} | {len(gts)} | {cells} | {'yes' if within else 'NO'} |", flush=True)
            print(f"  ({name}: old {old_s:.2f} s/frame, new {new_s:.2f} s/frame)")
    with fixed_threads(args.threads):
        opencv_threads = cv2.getNumThreads()
    print(f"all within the bar (abs_rel +{ABS_REL_SLACK}, coverage -{COVERAGE_SLACK}): {'yes' if ok else 'NO'}")
    print(f"OpenCV threads {opencv_threads}; {common.load_line()}")
    return 0


if __name__ == "__main__":
    sys.exit(common.serve({"saved_depth_maps": saved_depth_maps}) if sys.argv[1:] == [common.SERVE_FLAG] else main())
