"""Benchmark: seconds and peak memory per cost volume, monorec vs the official algorithm.

    python benchmarks/cost_volume.py [--repeats 3] [--batches 1 4] [--device cpu|cuda]

Timing runs both implementations alternately in one subprocess per batch size
(2 threads), so that varying machine load affects both alike; the speed-up is
given for the median and the minimum wall time and for CPU time. Peak resident
memory (``ru_maxrss``) comes from a separate single-run subprocess per case;
with ``--device cuda`` the inputs and both implementations live on the GPU,
every timed call ends with ``torch.cuda.synchronize()``, and the memory
columns are the peak of ``torch.cuda.max_memory_allocated`` instead (without a
CUDA device the option is refused with exit code 2). Inputs: 2 frames,
32 depth steps, 256 x 512, seeded synthetic textures with KITTI-like intrinsics
and forward motion. The outputs of both implementations are compared (max abs
difference of the cost volume and of the single-frame volumes) in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import common
import torch
from common import HEIGHT, THREADS, WIDTH
from official_baseline import baseline_cost_volume

TOLERANCE = 1e-3


def _implementations(batch: int, device: str = "cpu"):
    from monorec.cost_volume import compute_cost_volume

    args = common.make_inputs(batch, device=device)

    def ours():
        cv = compute_cost_volume(*args)
        return cv.cost_volume, cv.single_frame_cvs

    return {"baseline": lambda: baseline_cost_volume(*args), "monorec": ours}


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _time_worker(batch: int, repeats: int, device: str) -> None:
    """Both implementations in one process, alternating, so machine load hits both alike."""
    torch.set_num_threads(THREADS)
    with torch.inference_mode():
        wall, cpu = common.alternating_times(_implementations(batch, device), repeats, lambda: _sync(device))
    print(json.dumps({"wall": wall, "cpu": cpu}))


def _memory_worker(impl: str, batch: int, out_file: str, device: str) -> None:
    """One run of one implementation: its peak memory in KiB (resident, or CUDA allocated), and its outputs."""
    import resource

    torch.set_num_threads(THREADS)
    fn = _implementations(batch, device)[impl]
    if device == "cuda":
        torch.cuda.synchronize()
        rss_inputs = torch.cuda.memory_allocated() // 1024
        torch.cuda.reset_peak_memory_stats()
    else:
        rss_inputs = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with torch.inference_mode():
        cost_volume, single = fn()
    if device == "cuda":
        torch.cuda.synchronize()
        peak = torch.cuda.max_memory_allocated() // 1024
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    cpu = lambda t: t.detach().cpu()
    torch.save({"cost_volume": cpu(cost_volume), "single_frame_cvs": [cpu(x) for x in single]}, out_file)
    print(json.dumps({"peak_kib": peak, "inputs_kib": rss_inputs}))


def _subprocess(device: str, *worker_args) -> dict:
    cmd = [sys.executable, __file__, "--device", device, "--worker", *map(str, worker_args)]
    env = dict(os.environ, OMP_NUM_THREADS=str(THREADS))
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        print("--device cuda: no CUDA device is available here (torch.cuda.is_available() is False)", file=sys.stderr)
        return 2
    if args.worker:
        kind, *rest = args.worker
        if kind == "time":
            _time_worker(int(rest[0]), int(rest[1]), args.device)
        else:
            _memory_worker(rest[0], int(rest[1]), rest[2], args.device)
        return 0

    memory = "peak CUDA" if args.device == "cuda" else "peak RSS"
    device = torch.cuda.get_device_name() if args.device == "cuda" else f"CPU, {THREADS} threads"
    print(
        f"cost volume on {device}, {HEIGHT}x{WIDTH}, 2 frames, 32 depth steps, {args.repeats} timed runs "
        f"each (alternating implementations, after one warm-up); {memory} memory from a separate single-run process"
    )
    header = (
        f"{'batch':>5} {'implementation':>15} {'median s':>9} {'min s':>7} {'CPU s':>7} {memory + ' MiB':>13} "
        f"{'+over inputs':>13} {'speed-up (median/min/CPU)':>26}"
    )
    common.print_head(header)
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for batch in args.batches:
            timing = _subprocess(args.device, "time", batch, args.repeats)
            memory = {
                impl: _subprocess(args.device, "memory", impl, batch, Path(tmp) / f"{impl}.pt")
                for impl in ("baseline", "monorec")
            }
            stats = {
                impl: (
                    statistics.median(timing["wall"][impl]),
                    min(timing["wall"][impl]),
                    statistics.median(timing["cpu"][impl]),
                )
                for impl in memory
            }
            for impl, label in (("baseline", "official algo."), ("monorec", "monorec")):
                median, fastest, cpu = stats[impl]
                ratios = "/".join(f"{b / m:.1f}" for b, m in zip(stats["baseline"], stats[impl]))
                m = memory[impl]
                print(
                    f"{batch:>5} {label:>15} {median:>9.3f} {fastest:>7.3f} {cpu:>7.2f} {m['peak_kib'] / 1024:>13.0f} "
                    f"{(m['peak_kib'] - m['inputs_kib']) / 1024:>13.0f} {ratios:>25}x"
                )
            a, b = (torch.load(Path(tmp) / f"{impl}.pt") for impl in ("baseline", "monorec"))
            cv_diff = (a["cost_volume"] - b["cost_volume"]).abs().max().item()
            sf_diff = max((x - y).abs().max().item() for x, y in zip(a["single_frame_cvs"], b["single_frame_cvs"]))
            equal = cv_diff <= TOLERANCE and sf_diff <= TOLERANCE
            ok &= equal
            print(
                f"{'':>5} outputs: max |diff| cost volume {cv_diff:.2e}, single-frame {sf_diff:.2e} "
                f"({'equal' if equal else 'DIFFERENT'} within {TOLERANCE:g})"
            )
    print(common.load_line())
    assert ok, "monorec and the official algorithm disagree"
    return 0


if __name__ == "__main__":
    sys.exit(main())
