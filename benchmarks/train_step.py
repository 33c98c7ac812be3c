"""Training throughput per stage: one optimisation step (forward passes, loss, backward, Adam).

    python benchmarks/train_step.py [--size 256x512] [--batch 2] [--steps 5] [--device cpu] [--threads N]
        [--baseline-code DIR]

Prints, per stage, the median and minimum step time over ``--steps`` timed
steps (after one warm-up step) and the training samples per second of the
median. The batch is random images with small camera motion: the work of a
step does not depend on the pixels (the cost volumes always sweep every depth).

``--baseline-code DIR`` (a checkout of older code, e.g. ``git worktree add
/tmp/f473c1c f473c1c``) times that code's step beside this one's: each runs
in its own child process (this script, ``PYTHONPATH`` = its checkout), the
two alternate step by step (ABBA order) and the table gives both medians and
their ratio, with the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from monorec.training.config import TRAIN_STAGES, load_train_config
from monorec.training.schedule import build_optimizer
from monorec.training.stages import STAGES

try:
    from monorec.training.run import build_model
except ImportError:  # code before 0b16862 (f473c1c): the training run was monorec/train.py
    from monorec.train import build_model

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


def stage_step(stage: str, sample: dict, target: torch.Tensor, device: torch.device):
    """A function running one optimisation step of ``stage`` (model and optimizer built once)."""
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
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    for name in cfg.model.freeze:  # as the trainer: frozen modules stay in eval mode (MaskModule dropout)
        getattr(model, f"{'att' if name == 'mask' else 'depth'}_module").eval()
    optimizer = build_optimizer(model, cfg.optimizer)
    ratio = MOVING_FRACTION if spec.uses_mask_loss else None

    def step() -> tuple[float, float]:
        """(wall, CPU) seconds of one step; CPU time (all threads) is the steadier on a shared machine."""
        if device.type == "cuda":
            torch.cuda.synchronize()
        start, start_cpu = time.perf_counter(), time.process_time()
        optimizer.zero_grad(set_to_none=True)
        spec.loss(spec.predict(model, sample), sample, target, cfg.loss, ratio)["loss"].backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        return time.perf_counter() - start, time.process_time() - start_cpu

    return step


def time_stage(stage: str, sample: dict, target: torch.Tensor, steps: int, device: torch.device) -> list[float]:
    step = stage_step(stage, sample, target, device)
    step()  # the first step warms up allocators and kernels
    return [step()[0] for _ in range(steps)]


# ------------------------------------------------ this code against older code (--baseline-code)

SERVE_FLAG = "--serve-steps"


def serve_steps(args: argparse.Namespace) -> None:
    """Child side of :class:`StepProcess`: build a stage (with its warm-up step) or time one step, per input line."""
    device = torch.device(args.device)
    height, width = (int(v) for v in args.size.split("x"))
    sample, target = random_batch(args.batch, height, width, device)
    step = None
    for line in sys.stdin:
        stage = line.strip()
        if stage:  # a stage name: build it and warm up
            step = None  # free the previous stage's model first
            step = stage_step(stage, sample, target, device)
            step()
            seconds = (0.0, 0.0)
        else:
            seconds = step()
        print(json.dumps(seconds), flush=True)


class StepProcess:
    """A child process timing training steps with the code of ``code`` (its ``PYTHONPATH``)."""

    def __init__(self, code: Path, args: argparse.Namespace):
        options = ["--size", args.size, "--batch", str(args.batch), "--device", args.device]
        options += ["--threads", str(args.threads)] if args.threads else []
        env = {**os.environ, "PYTHONPATH": str(code)}
        self.proc = subprocess.Popen(
            [sys.executable, __file__, SERVE_FLAG, *options],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
        )

    def ask(self, line: str) -> list[float]:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        reply = self.proc.stdout.readline()
        if not reply:
            raise RuntimeError(f"the step process ended (exit {self.proc.wait()})")
        return json.loads(reply)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def alternate_steps(stage: str, codes: dict[str, Path], args: argparse.Namespace) -> dict[str, list]:
    """(wall, CPU) seconds of ``args.steps`` steps of each code, alternating (ABBA).

    Each stage gets fresh processes, as a training run of one stage would: the
    memory allocator's state after other stages changes step times by up to 30%.
    """
    procs = {name: StepProcess(code, args) for name, code in codes.items()}
    try:
        for proc in procs.values():
            proc.ask(stage)
        times = {name: [] for name in procs}
        for i in range(args.steps):
            for name in ("new", "old") if i % 4 in (0, 3) else ("old", "new"):
                times[name].append(procs[name].ask(""))
        return times
    finally:
        for proc in procs.values():
            proc.close()


def compare(args: argparse.Namespace) -> None:
    """Time this code and ``args.baseline_code`` alternately, stage by stage; print medians and their ratio."""
    codes = {"new": Path(__file__).resolve().parents[1], "old": args.baseline_code.resolve()}
    print(
        f"training step, {args.size}, batch {args.batch}, {args.device}, {args.threads or 'default'} threads, "
        f"{args.steps} alternating steps each after 1 warm-up; new = {codes['new']}, old = {codes['old']}"
    )
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("wall and CPU (all threads) seconds per step, medians")
    print(f"{'stage':<18} {'new s':>8} {'old s':>8} {'new/old':>8} {'new CPU':>8} {'old CPU':>8} {'new/old':>8}")
    for stage in args.stages:
        times = alternate_steps(stage, codes, args)
        new, old, new_cpu, old_cpu = (
            statistics.median(t[i] for t in times[name]) for i in (0, 1) for name in ("new", "old")
        )
        print(
            f"{stage:<18} {new:>8.3f} {old:>8.3f} {new / old:>8.3f} "
            f"{new_cpu:>8.3f} {old_cpu:>8.3f} {new_cpu / old_cpu:>8.3f}",
            flush=True,
        )
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x512", help="HxW (multiples of 32)")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5, help="timed steps per stage")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--stages", nargs="+", default=list(TRAIN_STAGES), choices=TRAIN_STAGES)
    parser.add_argument("--baseline-code", type=Path, default=None, metavar="DIR", help="older checkout to time beside")
    parser.add_argument(SERVE_FLAG, action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.serve_steps:
        return serve_steps(args)
    if args.baseline_code is not None:
        return compare(args)
    height, width = (int(v) for v in args.size.split("x"))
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
