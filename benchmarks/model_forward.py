"""Benchmark: MonoRecModel forward at 256 x 512, batch 1, 2 threads.

    python benchmarks/model_forward.py [--repeats 5]

Times the depth-only model (pretrain_mode=1) and the full model (pretrain_mode=0)
in inference mode, split into cost volume and network, and, in the same run,
the depth-only forward with the cost volume computed by the step-by-step
official algorithm (benchmarks/official_baseline.py). The official code's own
depth-only forward took 4.2 s on this kind of machine (issue 3).
"""

from __future__ import annotations

import argparse
import statistics
import sys

import common
import torch
from common import THREADS
from official_baseline import baseline_cost_volume

from monorec import MonoRecModel

OFFICIAL_DEPTH_FORWARD_S = 4.2


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(THREADS)
    keyframe, keyframe_pose, k, frames, poses, intrinsics, _ = common.make_inputs(1)
    sample = {
        "keyframe": keyframe,
        "keyframe_pose": keyframe_pose,
        "keyframe_intrinsics": k,
        "frames": frames,
        "poses": poses,
        "intrinsics": intrinsics,
    }
    torch.manual_seed(0)
    depth_model, full_model = MonoRecModel(pretrain_mode=1).eval(), MonoRecModel(pretrain_mode=0).eval()
    depths = depth_model.depths()

    def with_baseline_cv():
        volume, _ = baseline_cost_volume(keyframe, keyframe_pose, k, frames, poses, intrinsics, depths)
        return depth_model.predict_inverse_depths(keyframe, volume)

    cases = {
        "depth-only (mode 1)": lambda: depth_model(sample),
        "  its cost volume": lambda: depth_model.compute_cost_volume(sample),
        "full (mode 0)": lambda: full_model(sample),
        "depth-only, official-algo. CV": with_baseline_cv,
    }
    with torch.inference_mode():  # alternating after a warm-up (oneDNN primitives), so load hits every case alike
        times, _ = common.alternating_times(cases, args.repeats)
    print(f"MonoRecModel forward, batch 1, 256x512, {THREADS} threads, {args.repeats} alternating runs after a warm-up")
    header = f"{'case':>31} {'median s':>9} {'min s':>7} {'official 4.2 s / (median, min)':>31}"
    common.print_head(header)
    for name, values in times.items():
        median, fastest = statistics.median(values), min(values)
        # The 4.2 s figure is the official depth-only forward; other rows get no ratio.
        ratio = (
            f"{OFFICIAL_DEPTH_FORWARD_S / median:.1f}x, {OFFICIAL_DEPTH_FORWARD_S / fastest:.1f}x"
            if name.startswith("depth-only")
            else ""
        )
        print(f"{name:>31} {median:>9.3f} {fastest:>7.3f} {ratio:>31}")
    ours, base = times["depth-only (mode 1)"], times["depth-only, official-algo. CV"]
    print(
        f"same-run speed-up of the depth-only forward over the official-algorithm cost volume: "
        f"{statistics.median(base) / statistics.median(ours):.1f}x (median), {min(base) / min(ours):.1f}x (min)"
    )
    print(common.load_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
