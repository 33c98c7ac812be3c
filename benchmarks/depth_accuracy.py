"""Accuracy of the classical depth stage, before and after its OpenCV plane sweep, on the same frames.

For each synthetic seed (``datagen synth``, made once under ``--data``) and,
with ``--kitti``, the KITTI example (../shared/data/kitti_example, sequence
07, DVSO poses), every keyframe with a temporal frame gets D_t and D_t^S from
the frozen baseline (benchmarks/depth_classical_baseline.py, "old") and from
``datagen.stages.depth_classical`` ("new", optionally with ``--set``
overrides). Printed per seed: abs_rel against the ground truth on the pixels
each map flags valid (``monorec.metrics.depth_metrics``, 80 m cap, pooled over
the frames) and coverage (valid share of the ground-truth pixels of at most
80 m), old and new, for D_t and D_t^S.

Issue 12's bar: new abs_rel at most 0.005 above old, coverage at most 0.02 below.

    python benchmarks/depth_accuracy.py --seeds 20-22 [--frames 24] [--kitti] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from mask_rule import parse_seeds  # the same seed lists as the mask figures (run from benchmarks/)

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
CONFIG = REPO / "configs" / "classical.yaml"
SIZE = (256, 512)
MAX_DEPTH = 80.0
ABS_REL_SLACK, COVERAGE_SLACK = 0.005, 0.02  # issue 12


def frames_of(root: Path, sequence: str, overrides: list[str], only: list[int] | None = None):
    """(config, [(views, gt depth (H, W) metres, 0 = unknown)]) of every keyframe with a temporal frame."""
    from datagen.config import load_pipeline_config
    from datagen.masks.pipeline import neighbour_ids, read_views
    from datagen.readers import open_sequence

    cfg = load_pipeline_config(CONFIG, overrides)
    reader = open_sequence(root, sequence, cfg.data)
    out = []
    for f in only or reader.frame_ids:
        if not neighbour_ids(reader, f, cfg):
            continue
        inv = reader.read_frame(f).gt_inv_depth
        gt = np.where(inv > 0, 1 / np.maximum(inv, 1e-9), 0).astype(np.float32)
        out.append((read_views(reader, f, cfg), gt))
    return cfg, out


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
    p.add_argument("--seeds", type=parse_seeds, default=[])
    p.add_argument("--frames", type=int, default=24)
    p.add_argument("--kitti", action="store_true", help="also the KITTI example (MONOREC_SHARED or ../shared)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="new only")
    p.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "depth-accuracy-data")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()

    import cv2

    sys.path.insert(0, str(HERE))
    import depth_classical_baseline as old

    from datagen.config import load_pipeline_config
    from datagen.stages import depth_classical as new
    from datagen.synth import synthesize
    from datagen.threads import fixed_threads

    scenes = []
    for seed in args.seeds:
        root = args.data / f"seed{seed}-{args.frames}"
        if not (root / "gt" / "00" / "instances.json").exists():
            synthesize(root, frames=args.frames, seed=seed, size=SIZE)
        scenes.append((f"seed {seed}", root, "00", [], None))
    if args.kitti:
        shared = Path(os.environ.get("MONOREC_SHARED", REPO.parent / "shared"))
        scenes.append(("KITTI 07", shared / "data" / "kitti_example", "07", ["data.poses=poses_dvso"], None))
    print(f"config {CONFIG.name}; new with {' '.join(args.overrides) or 'no overrides'}; threads {args.threads}")
    columns = ["D_t abs_rel", "D_t coverage", "D_t^S abs_rel", "D_t^S coverage"]
    print("| scene | frames | " + " | ".join(f"{c} old | new" for c in columns) + " | within bar |")
    print("|---" * 11 + "|")
    ok = True
    with fixed_threads(args.threads):
        for name, root, sequence, base, only in scenes:
            cfg_old, frames = frames_of(root, sequence, base, only)
            cfg_new = load_pipeline_config(CONFIG, base + args.overrides)
            gts = [gt for _, gt in frames]
            t0 = time.perf_counter()
            maps_old = [old.classical_depth(v, cfg_old.cost_volume, cfg_old.depth.classical) for v, _ in frames]
            t1 = time.perf_counter()
            maps_new = [new.classical_depth(v, cfg_new.cost_volume, cfg_new.depth.classical) for v, _ in frames]
            t2 = time.perf_counter()
            a, b = figures(maps_old, gts), figures(maps_new, gts)
            within = all(
                b[k][0] <= a[k][0] + ABS_REL_SLACK and b[k][1] >= a[k][1] - COVERAGE_SLACK
                for k in ("temporal", "static")
            )
            ok &= within
            cells = " | ".join(f"{a[k][i]:.4f} | {b[k][i]:.4f}" for k in ("temporal", "static") for i in (0, 1))
            print(f"| {name} | {len(frames)} | {cells} | {'yes' if within else 'NO'} |", flush=True)
            print(f"  ({name}: old {(t1 - t0) / len(frames):.2f} s/frame, new {(t2 - t1) / len(frames):.2f} s/frame)")
        opencv_threads = cv2.getNumThreads()
    print(f"all within the bar (abs_rel +{ABS_REL_SLACK}, coverage -{COVERAGE_SLACK}): {'yes' if ok else 'NO'}")
    print("OpenCV threads", opencv_threads, "; load average:", " ".join(f"{x:.1f}" for x in os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
