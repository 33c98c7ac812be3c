"""Training throughput per stage: one optimisation step (forward passes, loss, backward, Adam).

    python benchmarks/train_step.py [--size 256x512] [--batch 2] [--steps 5] [--device cpu] [--threads N]

Prints, per stage, the median and minimum step time over ``--steps`` timed
steps (after one warm-up step) and the training samples per second of the
median. The batch is random images with small camera motion: the work of a
step does not depend on the pixels (the cost volumes always sweep every depth).
"""

from __future__ import annotations

import argparse
import statistics
import time

import common
import torch

from monorec.training.config import TRAIN_STAGES, load_train_config
from monorec.training.run import build_model
from monorec.training.schedule import build_optimizer
from monorec.training.stages import STAGES

FOCAL_PER_WIDTH = 0.95  # fx = fy = 0.95 W, roughly KITTI's field of view at 256 x 512
MOTION_M = 0.5  # metres between the keyframe and its temporal frames
BASELINE_M = 0.54  # stereo baseline (KITTI)
MOVING_FRACTION = 0.1  # share of mask pixels set in the random auxiliary mask
SPARSE_FRACTION = 0.05  # share of pixels with a sparse depth target


def random_batch(batch: int, height: int, width: int, device: torch.device) -> tuple[dict, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    image = lambda: torch.rand(batch, 3, height, width, generator=g) - 0.5
    k = torch.eye(4)
    k[0, 0] = k[1, 1] = FOCAL_PER_WIDTH * width
    k[0, 2], k[1, 2] = (width - 1) / 2, (height - 1) / 2
    k = k.expand(batch, 4, 4).clone()

    def pose(x: float = 0.0, z: float = 0.0) -> torch.Tensor:
        p = torch.eye(4)
        p[0, 3], p[2, 3] = x, z
        return p.expand(batch, 4, 4).clone()

    sample = {
        "keyframe": image(),
        "keyframe_pose": pose(),
        "keyframe_intrinsics": k,
        "frames": [image(), image()],
        "poses": [pose(z=-MOTION_M), pose(z=MOTION_M)],
        "intrinsics": [k, k.clone()],
        "stereoframe": image(),
        "stereoframe_pose": pose(x=BASELINE_M),
        "stereoframe_intrinsics": k.clone(),
        "mvobj_mask": (torch.rand(batch, 1, height, width, generator=g) < MOVING_FRACTION).float(),
    }
    target = torch.rand(batch, 1, height, width, generator=g) * 0.3
    target = torch.where(
        torch.rand(target.shape, generator=g) < SPARSE_FRACTION, target + 0.01, torch.zeros_like(target)
    )
    to = lambda v: [x.to(device) for x in v] if isinstance(v, list) else v.to(device)
    return {k: to(v) for k, v in sample.items()}, target.to(device)


def time_stage(stage: str, sample: dict, target: torch.Tensor, steps: int, device: torch.device) -> list[float]:
    cfg = load_train_config(
        None,
        [
            f"stage={stage}",
            "model.augmentation=none",
            *(["model.freeze=[depth]"] if stage.startswith("mask") else []),
            *(["model.freeze=[mask]"] if stage == "depth_refinement" else []),
        ],
    )
    spec = STAGES[stage]
    model = build_model(cfg).to(device).train()
    optimizer = build_optimizer(model, cfg.optimizer)
    ratio = MOVING_FRACTION if spec.uses_mask_loss else None
    times = []
    for i in range(steps + 1):
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        spec.loss(spec.predict(model, sample), sample, target, cfg.loss, ratio)["loss"].backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i:  # the first step warms up allocators and kernels
            times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x512", help="HxW (multiples of 32)")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5, help="timed steps per stage")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--stages", nargs="+", default=list(TRAIN_STAGES), choices=TRAIN_STAGES)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    height, width = common.parse_size(args.size)
    device = torch.device(args.device)
    sample, target = random_batch(args.batch, height, width, device)
    name = torch.cuda.get_device_name() if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
    print(f"training step, {height}x{width}, batch {args.batch}, {name}, {args.steps} steps after 1 warm-up")
    print(f"{'stage':<18} {'median s':>9} {'min s':>8} {'samples/s':>10}")
    for stage in args.stages:
        times = time_stage(stage, sample, target, args.steps, device)
        median = statistics.median(times)
        print(f"{stage:<18} {median:>9.3f} {min(times):>8.3f} {args.batch / median:>10.2f}", flush=True)


if __name__ == "__main__":
    main()
