"""Training throughput per stage: one optimisation step (forward passes, loss, backward, Adam).

    python benchmarks/train_step.py [--size 256x512] [--batch 2] [--steps 5] [--device cpu] [--threads N]
                                    [--nproc N] [--ddp] [--baseline-commit REV | --baseline-code DIR]

Prints, per stage, the median and minimum step time over ``--steps`` timed
steps (after one warm-up step) and the training samples per second of the
median. The batch is random images with small camera motion: the work of a
step does not depend on the pixels (the cost volumes always sweep every depth).

``--nproc N`` runs N ranks through torchrun's launcher (``elastic_launch``),
each with the trainer's DDP wrapper (:mod:`monorec.training.distributed`:
gloo on the CPU, nccl on CUDA, one GPU per rank) on ``--batch / N`` samples:
``--batch`` is the global batch, a step's time is the slowest rank's, and
samples/s counts the global batch. ``--nproc 1`` is the trainer's one
process (no process group); ``--ddp`` puts even one rank in DDP. CPU ranks
get ``--threads`` threads each (default: the CPUs shared by the ranks).

``--baseline-commit REV`` (checked out once in a git worktree,
benchmarks/common.py) or ``--baseline-code DIR`` (a checkout you made, e.g.
``git worktree add /tmp/f473c1c f473c1c``) times that code's step beside this
one's (one process, no DDP): each runs in its own child process (this
script, ``PYTHONPATH`` = its checkout), fresh for every stage, the two
alternate step by step (ABBA order) and the table gives both medians (wall
and CPU time of all threads) and their ratios, with the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import uuid
from pathlib import Path
from typing import Callable, Optional

import common
import torch

from monorec.training import config as train_config
from monorec.training.config import TRAIN_STAGES, load_train_config
from monorec.training.schedule import build_optimizer
from monorec.training.stages import STAGES

try:
    from monorec.training.run import build_model
except ImportError:  # code before 0b16862 (f473c1c, a --baseline-commit): the training run was the module monorec.train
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


def stage_step(
    stage: str, sample: dict, target: torch.Tensor, device: torch.device, ddp: bool = False
) -> Callable[[], tuple[float, float]]:
    """A function running one optimisation step of ``stage`` (model and optimizer built once).

    It returns the step's (wall, CPU) seconds; CPU time (all threads) is the
    steadier on a shared machine.
    """
    # A random encoder: the step's work is the same as with ImageNet weights, and nothing is downloaded.
    random_encoder = getattr(train_config, "RANDOM_ENCODER", "null")  # f473c1c: null meant a random one
    cfg = load_train_config(
        None,
        [
            f"stage={stage}",
            "model.augmentation=none",
            f"model.pretrained_resnet={random_encoder}",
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
    if ddp:
        from monorec.training import distributed  # not in older code (--baseline-commit)

        forward = distributed.wrap(model, spec.predict, device)
    else:
        forward = lambda batch: spec.predict(model, batch)

    def step() -> tuple[float, float]:
        if device.type == "cuda":
            torch.cuda.synchronize()
        start, start_cpu = time.perf_counter(), time.process_time()
        optimizer.zero_grad(set_to_none=True)
        spec.loss(forward(sample), sample, target, cfg.loss, ratio)["loss"].backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        return time.perf_counter() - start, time.process_time() - start_cpu

    return step


def time_stage(
    stage: str, sample: dict, target: torch.Tensor, steps: int, device: torch.device, ddp: bool = False
) -> list[float]:
    """Wall seconds of ``steps`` steps of ``stage``, after one warm-up step (allocators, kernels)."""
    step = stage_step(stage, sample, target, device, ddp)
    step()
    return [step()[0] for _ in range(steps)]


# ------------------------------------------------ this code against older code (--baseline-commit/-code)

_served: dict = {}  # the child's stage: its step function


def serve_build(stage: str, size: str, batch: int, device: str, threads: Optional[int]) -> None:
    """Child side: build ``stage`` (freeing the one before) and run its warm-up step."""
    if threads:
        torch.set_num_threads(threads)
    _served.clear()
    height, width = common.parse_size(size)
    sample, target = random_batch(batch, height, width, torch.device(device))
    _served["step"] = stage_step(stage, sample, target, torch.device(device))
    _served["step"]()


def serve_step() -> list[float]:
    """Child side: (wall, CPU) seconds of one step of the stage built last."""
    return list(_served["step"]())


def alternate_steps(stage: str, codes: dict[str, Path], args: argparse.Namespace) -> dict[str, list]:
    """(wall, CPU) seconds of ``args.steps`` steps of each code, alternating (ABBA).

    Each stage gets fresh processes, as a training run of one stage would: the
    memory allocator's state after other stages changes step times by up to 30%.
    """
    script = Path(__file__).resolve()
    with common.BaselineProcess(script, codes["new"]) as new, common.BaselineProcess(script, codes["old"]) as old:
        procs = {"new": new, "old": old}
        for proc in procs.values():
            proc.call("build", stage, args.size, args.batch, args.device, args.threads)
        times: dict[str, list] = {name: [] for name in procs}
        for i in range(args.steps):
            for name in ("new", "old") if i % 4 in (0, 3) else ("old", "new"):
                times[name].append(procs[name].call("step"))
        return times


def compare(args: argparse.Namespace, old_code: Path) -> None:
    """Time this code and ``old_code`` alternately, stage by stage; print medians and their ratio."""
    codes = {"new": common.REPO, "old": old_code}
    print(
        f"training step, {args.size}, batch {args.batch}, {args.device}, {args.threads or 'default'} threads, "
        f"{args.steps} alternating steps each after 1 warm-up; new = {codes['new']}, old = {codes['old']}"
    )
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("wall and CPU (all threads) seconds per step, medians")
    common.print_head(
        f"{'stage':<18} {'new s':>8} {'old s':>8} {'new/old':>8} {'new CPU':>8} {'old CPU':>8} {'new/old':>8}"
    )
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
    print(common.load_line())


# ------------------------------------------------ several ranks (--nproc, --ddp)


def rank_times(args: argparse.Namespace) -> dict[str, list[float]]:
    """One rank of ``--nproc``: its step times per stage, on its share of the global batch, through DDP."""
    from monorec.training import distributed
    from monorec.training.launch import cpu_threads

    ranks = distributed.from_environment()
    device = torch.device(args.device, ranks.local_rank) if args.device == "cuda" else torch.device("cpu")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    torch.set_num_threads(args.threads or cpu_threads(args.nproc))
    height, width = common.parse_size(args.size)
    sample, target = random_batch(args.batch // args.nproc, height, width, device)
    # torchrun's environment (env://); one rank too, with --ddp
    torch.distributed.init_process_group(
        distributed.backend(device), device_id=device if device.type == "cuda" else None
    )
    try:
        return {stage: time_stage(stage, sample, target, args.steps, device, ddp=True) for stage in args.stages}
    finally:
        torch.distributed.destroy_process_group()


def launch_ranks(args: argparse.Namespace) -> dict[str, list[float]]:
    """Step times per stage of ``--nproc`` ranks (torchrun's launcher): each step's slowest rank."""
    from torch.distributed.launcher.api import LaunchConfig, elastic_launch

    config = LaunchConfig(
        min_nodes=1,
        max_nodes=1,
        nproc_per_node=args.nproc,
        run_id=str(uuid.uuid4()),
        rdzv_backend="c10d",
        rdzv_endpoint="localhost:0",
        max_restarts=0,
    )
    per_rank = elastic_launch(config, rank_times)(args)
    return {stage: [max(times) for times in zip(*(r[stage] for r in per_rank.values()))] for stage in args.stages}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="256x512", help="HxW (multiples of 32)")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5, help="timed steps per stage")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    parser.add_argument("--stages", nargs="+", default=list(TRAIN_STAGES), choices=TRAIN_STAGES)
    parser.add_argument("--nproc", type=int, default=1, help="ranks (processes) sharing the global --batch")
    parser.add_argument("--ddp", action="store_true", help="DDP even with --nproc 1 (a process group of one)")
    common.add_baseline_options(parser)
    args = parser.parse_args()
    if args.batch % args.nproc:
        parser.error(f"--batch {args.batch} is the global batch: it must be a multiple of --nproc {args.nproc}")
    common.warn_if_other_code()
    old_code = common.baseline_code(args)
    if old_code is not None:
        if args.nproc > 1 or args.ddp:
            parser.error("--baseline-commit/--baseline-code time one process: leave out --nproc and --ddp")
        return compare(args, old_code)
    height, width = common.parse_size(args.size)
    device = torch.device(args.device)
    if args.nproc > 1 or args.ddp:
        from monorec.training import distributed
        from monorec.training.launch import cpu_threads

        threads = args.threads or cpu_threads(args.nproc)
        where = f"{args.nproc} rank(s), DDP on {distributed.backend(device)}"
        what = torch.cuda.get_device_name() if device.type == "cuda" else f"CPU, {threads} thread(s) per rank"
        print(f"training step, {height}x{width}, global batch {args.batch}, {where}, {what}, {args.steps} steps")
        all_times = launch_ranks(args)
    else:
        if args.threads:
            torch.set_num_threads(args.threads)
        sample, target = random_batch(args.batch, height, width, device)
        what = torch.cuda.get_device_name() if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
        print(f"training step, {height}x{width}, batch {args.batch}, 1 process, {what}, {args.steps} steps")
        all_times = None
    print(f"{'stage':<18} {'median s':>9} {'min s':>8} {'samples/s':>10}  (after 1 warm-up step)")
    for stage in args.stages:
        times = all_times[stage] if all_times else time_stage(stage, sample, target, args.steps, device)
        median = statistics.median(times)
        print(f"{stage:<18} {median:>9.3f} {min(times):>8.3f} {args.batch / median:>10.2f}", flush=True)


if __name__ == "__main__":
    if sys.argv[1:] == [common.SERVE_FLAG]:
        sys.exit(common.serve({"build": serve_build, "step": serve_step}))
    main()
