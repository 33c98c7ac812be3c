"""Scaling of a StageSpec pipeline: frames/s on 1 and 2 dask workers, memory, dask's overhead.

For each sequence length it runs the same pipeline, on the same frames, with
a fresh cache each time:

* in-process (``--workers 0``), in a child process so its peak memory is its own;
* a LocalCluster of 1 and of 2 single-threaded worker processes.

and prints frames/s, the 2-vs-1-worker ratio (goal >= 1.7 on 2 cores), the
peak resident memory of each worker process (``VmHWM`` from /proc; goal:
flat in sequence length) and dask's overhead against in-process for one
worker. The cluster is started and the workers' imports done before the
clock starts, so the figures are the steady state (cluster start-up is
printed separately). Every run's outputs are checked to be byte-identical
to the in-process run's.

The ``command`` section times the whole ``datagen build-masks`` command as a
user runs it (the console script in a child process, cluster start, setup,
export and exit included) with ``--workers 1`` and ``--workers 2`` on a
``--command-frames`` synthetic sequence (configs/classical.yaml), and prints
beside the 2-vs-1 ratio the ceilings measured in the same run: two
independent CPU-bound processes (throughput) and the real depth stage in two
plain processes (per task). ``--baseline-commit REV`` (checked out in a git
worktree, benchmarks/common.py) or ``--baseline-code DIR`` (a checkout of
older code) times that code's command in the same run, interleaved, for a
before/after comparison; outputs of every run must be byte-identical.

The ``tls`` section times the same whole command with ``--workers 2`` on
the local cluster as it runs by default (TLS with the run's own
certificate) and with ``--insecure-listen`` (plain TCP), alternating,
``--tls-repeats`` times each (3), and prints the median wall time of each
and their ratio (goal: TLS at most x1.05), with the load average before and
after; the outputs of both must be byte-identical.

Pipelines are registered in ``PIPELINES``: ``build-masks`` (the real stages
of ``datagen build-masks`` with configs/classical.yaml, the default) and
``toy`` (tests/workflows/toy_run.py, the five-stage toy with the shape of
build-masks; its workers import it by name, so tests/workflows goes on
``PYTHONPATH``), both on a ``datagen synth`` sequence. Every configuration runs
its stages with ``workflow.threads`` (1) torch/OpenCV threads, so in-process
and on a worker the same work is done the same way.

    python benchmarks/scaling.py --frames 20 80
    PYTHONPATH=tests/workflows python benchmarks/scaling.py --pipeline toy --frames 20 80
    python benchmarks/scaling.py --sections command --command-frames 48 [--baseline-commit REV | --baseline-code DIR]
    python benchmarks/scaling.py --sections tls --tls-frames 24 [--tls-repeats 3]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import multiprocessing
import shutil
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import command_timing
import common

from workflows import ClusterOptions, RunContext, RunOptions, RunPlan, run_stages

REPO = common.REPO

SEQUENCE = "00"
SEED = 7  # synthetic scene of the benchmark
DEFAULT_SIZE = (256, 512)
DEFAULT_FRAMES = (20, 80)
TOY_WORK_REPEATS = 60  # extra smoothing passes per frame: ~0.1 s of numpy per frame at 256x512
RATIO_GOAL = 1.7
KIB = 1024
CONTROL_LOOPS = 5_000_000  # pure-Python loop of the machine check, ~1 s
DEFAULT_REPEATS = 2  # best of N: the figures are taken on a shared, noisy machine
COMMAND_FRAMES = 48
CEILING_SHARE = 0.9  # the command's 2-vs-1 goal: min(RATIO_GOAL, CEILING_SHARE x the machine's ceiling)
TLS_FRAMES = 24
TLS_REPEATS = 3  # median of 3 runs per mode
TLS_GOAL = 1.05  # the local cluster with TLS: at most this times the wall time without
TLS_MODES = {"tls": (), "plain": ("--insecure-listen",)}  # the default, and plain TCP


@dataclass(frozen=True)
class Pipeline:
    """What to benchmark: stage specs, the config, and a dataset with one sequence."""

    specs: list
    config: Any
    dataset: Path
    resources: dict


def _synthetic_dataset(root: Path, frames: int, size: tuple[int, int]) -> Path:
    """A ``datagen synth`` sequence, rendered once and kept for later runs."""
    from datagen.synth import synthesize

    dataset = root / f"synth-{frames}-{size[0]}x{size[1]}-seed{SEED}"
    done = dataset / "done"
    if not done.is_file():
        shutil.rmtree(dataset, ignore_errors=True)
        print(f"rendering {frames} synthetic frames at {size[1]}x{size[0]} (once) ...", flush=True)
        synthesize(dataset, frames=frames, seed=SEED, size=size, sequence=SEQUENCE)
        done.touch()
    return dataset


def toy_pipeline(root: Path, frames: int, size: tuple[int, int]) -> Pipeline:
    """tests/workflows/toy_run.py's stages, on a toy dataset (tests/workflows on PYTHONPATH)."""
    try:
        from toy_data import TOY_RESOURCES, toy_config, write_toy_dataset
        from toy_run import toy_specs
    except ModuleNotFoundError as e:
        raise SystemExit(
            f"--pipeline toy: {e.name} not found: run PYTHONPATH=tests/workflows python benchmarks/scaling.py ..."
        ) from None

    dataset = root / f"toy-{frames}-{size[0]}x{size[1]}"
    if not (dataset / "done").is_file():
        shutil.rmtree(dataset, ignore_errors=True)
        write_toy_dataset(dataset, SEQUENCE, frames=tuple(range(frames)), size=size)
        (dataset / "done").touch()
    return Pipeline(toy_specs(work_repeats=TOY_WORK_REPEATS), toy_config(), dataset, TOY_RESOURCES)


def build_masks_pipeline(root: Path, frames: int, size: tuple[int, int]) -> Pipeline:
    """The five stages of ``datagen build-masks`` with configs/classical.yaml (no weights needed)."""
    from datagen.config import load_pipeline_config
    from datagen.masks.pipeline import mask_specs
    from datagen.run_resources import RESOURCES

    cfg = load_pipeline_config(
        REPO / "configs" / "classical.yaml", [f"data.target_size=[{size[0]}, {size[1]}]", "runtime.device=cpu"]
    )
    return Pipeline(mask_specs(cfg), cfg, _synthetic_dataset(root, frames, size), RESOURCES)


PIPELINES: dict[str, Callable[[Path, int, tuple[int, int]], Pipeline]] = {
    "toy": toy_pipeline,
    "build-masks": build_masks_pipeline,
}


def _spin(loops: int) -> float:
    start = time.perf_counter()
    total = 0
    for i in range(loops):
        total += i * i
    return time.perf_counter() - start


def parallel_ceiling() -> float:
    """Speed-up of 2 independent CPU-bound processes over 1, on this machine now.

    The 2-worker ratio cannot exceed what the machine gives two processes
    with no shared work at all (other load, shared or throttled cores).
    """
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        list(pool.map(_spin, [1, 1]))  # start both processes first
        one = pool.submit(_spin, CONTROL_LOOPS).result()
        two = list(pool.map(_spin, [CONTROL_LOOPS, CONTROL_LOOPS]))
    return 2 * one / max(two)


def peak_rss_mib() -> float:
    """This process's peak resident memory (VmHWM), MiB; Linux only."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / KIB
    return float("nan")


def _warm_up(pipeline_name: str) -> None:
    """Imports a worker needs (torch via monorec, the readers, the pipeline's stages), before timing."""
    if pipeline_name == "toy":
        import toy_data  # noqa: F401
        import toy_run  # noqa: F401
    import datagen.masks.pipeline  # noqa: F401
    import datagen.readers  # noqa: F401
    import datagen.stages.depth_classical  # noqa: F401
    import datagen.stages.moving  # noqa: F401
    import datagen.stages.perceptual  # noqa: F401
    import workflows.task_runner  # noqa: F401


def _run(pipeline: Pipeline, out: Path, frames: int, cluster: ClusterOptions) -> float:
    """Seconds of one run on a fresh cache."""
    shutil.rmtree(out, ignore_errors=True)
    available = _available(pipeline.dataset)
    plan = RunPlan.from_frame_ids({SEQUENCE: available}, (available[0], available[frames - 1]))
    context = RunContext(pipeline.dataset, (SEQUENCE,), pipeline.config, out, resources=pipeline.resources)
    start = time.perf_counter()
    report = run_stages(pipeline.specs, plan, context, cluster, RunOptions(progress=False), stream=_Silent())
    seconds = time.perf_counter() - start
    if report.status != "ok":
        raise RuntimeError(f"benchmark run failed: {report.to_json()['failures'][:1]}")
    return seconds


def _available(dataset: Path) -> list[int]:
    folder = dataset / "sequences" / SEQUENCE
    return sorted(int(p.stem) for p in (*(folder / "image_2").glob("*.png"), *(folder / "left").glob("*.npy")))


class _Silent:
    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass


def _in_process_child(
    pipeline_name: str, root: str, longest: int, frames: int, size: tuple[int, int], out: str
) -> tuple[float, float]:
    """Runs in a fresh process: (seconds, peak MiB)."""
    pipeline = PIPELINES[pipeline_name](Path(root), longest, size)
    _warm_up(pipeline_name)
    seconds = _run(pipeline, Path(out), frames, ClusterOptions(workers=0))
    return seconds, peak_rss_mib()


def _on_cluster(
    pipeline_name: str, pipeline: Pipeline, out: Path, frames: int, workers: int
) -> tuple[float, list[float], float]:
    """(seconds, peak MiB per worker, cluster start seconds) on a fresh LocalCluster."""
    from distributed import Client

    from workflows.cluster import local_cluster

    start = time.perf_counter()
    cluster = local_cluster(workers)
    try:
        with Client(cluster, set_as_default=False) as client:
            client.wait_for_workers(workers)
            client.run(_warm_up, pipeline_name)
            startup = time.perf_counter() - start
            seconds = _run(pipeline, out, frames, ClusterOptions(scheduler=cluster.scheduler_address))
            peaks = sorted(client.run(peak_rss_mib).values())
    finally:
        cluster.close()
    return seconds, peaks, startup


def _outputs(out: Path) -> dict[str, bytes]:
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.relative_to(out).parts[0] != ".work" and p.name != "run-report.json"
    }


def measure(
    pipeline_name: str, root: Path, frame_counts: Sequence[int], size: tuple[int, int], repeats: int = 1
) -> list[dict]:
    """One row per (frames, config): best time of ``repeats`` runs, peak memory per process."""
    longest = max(frame_counts)
    pipeline = PIPELINES[pipeline_name](root, longest, size)  # one dataset; shorter runs use its first frames
    rows = []
    spawn = multiprocessing.get_context("spawn")
    for frames in frame_counts:
        ref_out = root / f"out-{frames}-inprocess"
        best: dict[str, dict] = {}
        for _ in range(repeats):
            with concurrent.futures.ProcessPoolExecutor(1, mp_context=spawn) as pool:
                seconds, peak = pool.submit(
                    _in_process_child, pipeline_name, str(root), longest, frames, size, str(ref_out)
                ).result()
            _keep_best(
                best,
                {"frames": frames, "config": "in-process", "seconds": seconds, "peaks_mib": [peak], "startup_s": 0.0},
            )
            expected = _outputs(ref_out)
            for workers in (1, 2):
                out = root / f"out-{frames}-{workers}w"
                seconds, peaks, startup = _on_cluster(pipeline_name, pipeline, out, frames, workers)
                if _outputs(out) != expected:
                    raise RuntimeError(f"{workers}-worker outputs differ from the in-process run ({frames} frames)")
                _keep_best(
                    best,
                    {
                        "frames": frames,
                        "config": f"{workers} worker(s)",
                        "seconds": seconds,
                        "peaks_mib": peaks,
                        "startup_s": startup,
                    },
                )
        rows.extend(best.values())
    return rows


def _keep_best(best: dict, row: dict) -> None:
    if row["config"] not in best or row["seconds"] < best[row["config"]]["seconds"]:
        best[row["config"]] = row


def measure_command(
    root: Path, frames: int, size: tuple[int, int], repeats: int, codes: dict[str, Path]
) -> tuple[dict, float, float, float]:
    """Best (lowest wall) run per (code, workers); the throughput ceiling; the depth ceiling (s alone, ratio)."""
    dataset = _synthetic_dataset(root, frames, size)
    before = parallel_ceiling()
    depth_alone, depth_ratio = command_timing.depth_ceiling(dataset, size, root / "ceiling-out")
    best: dict = {}
    reference: dict[str, dict] = {}  # per code: each code's own config and masks
    for _ in range(repeats):
        for code, code_dir in codes.items():  # interleaved: drift of the machine's load hits both alike
            for workers in (1, 2):
                out = root / f"cmd-{code}-{workers}w"
                run = command_timing.time_command(code, code_dir, dataset, out, workers, size, frames)
                got = command_timing.output_bytes(out)
                reference.setdefault(code, got)
                if got != reference[code]:
                    raise RuntimeError(f"{code} --workers {workers}: outputs differ from the first run's")
                key = (code, workers)
                if key not in best or run.wall_s < best[key].wall_s:
                    best[key] = run
    ceiling = min(before, parallel_ceiling())
    return best, ceiling, depth_alone, depth_ratio


def print_command(best: dict, ceiling: float, depth_alone: float, depth_ratio: float, frames: int, size, load) -> dict:
    stages = [
        s
        for s in ("instances", "depth", "moving", "match", "export", "index")
        if any(s in r.per_task_s for r in best.values())
    ]
    print(
        f"\nwhole command: datagen build-masks, configs/classical.yaml, {frames} frames of {size[1]}x{size[0]}, "
        f"{multiprocessing.cpu_count()} CPU cores; load average {load[0]:.2f} before, {load[1]:.2f} after"
    )
    print(
        f"machine: 2 independent CPU-bound processes give x{ceiling:.2f} the throughput of 1; the depth stage of one "
        f"frame takes {depth_alone:.2f} s alone and x{depth_ratio:.2f} that per task in 2 plain processes at once"
    )
    head = f"{'code':<6} {'workers':>7} {'wall s':>8} {'setup s':>8} {'task s':>8}  s per task: " + " ".join(
        f"{s:>9}" for s in stages
    )
    print(head)
    print("-" * len(head))
    for (code, workers), r in sorted(best.items()):
        cells = " ".join(f"{r.per_task_s.get(s, float('nan')):>9.3f}" for s in stages)
        print(f"{code:<6} {workers:>7} {r.wall_s:>8.2f} {r.setup_s:>8.2f} {r.task_s:>8.1f}  {'':>11} {cells}")
    goal = min(RATIO_GOAL, CEILING_SHARE * ceiling)
    summary = {"ceiling": ceiling, "depth_ceiling": depth_ratio, "goal": goal}
    for code in sorted({c for c, _ in best}):
        one, two = best[(code, 1)], best[(code, 2)]
        ratio = one.wall_s / two.wall_s
        per_task = (two.task_s / two.tasks) / (one.task_s / one.tasks)
        depth = two.per_task_s["depth"] / one.per_task_s["depth"]
        verdict = "meets" if ratio >= goal else "below"
        print(
            f"{code}: 2 vs 1 workers, whole command x{ratio:.2f} ({verdict} the goal x{goal:.2f} = min({RATIO_GOAL}, "
            f"{CEILING_SHARE} x {ceiling:.2f})); mean s per task x{per_task:.2f}, depth x{depth:.2f} "
            f"(machine: x{depth_ratio:.2f}); setup {one.setup_s:.2f} s / {two.setup_s:.2f} s"
        )
        summary[code] = {
            "ratio": ratio,
            "per_task": per_task,
            "depth_per_task": depth,
            "setup_1": one.setup_s,
            "setup_2": two.setup_s,
            "wall_1": one.wall_s,
            "wall_2": two.wall_s,
        }
    return summary


def measure_tls(root: Path, frames: int, size: tuple[int, int], repeats: int) -> dict:
    """Median wall seconds of ``build-masks --workers 2`` with TLS and without; the load; the ratio."""
    dataset = _synthetic_dataset(root, frames, size)
    load_before = command_timing.load_average() or float("nan")
    walls: dict[str, list[float]] = {mode: [] for mode in TLS_MODES}
    reference = None
    for repeat in range(repeats):
        order = list(TLS_MODES) if repeat % 2 == 0 else list(reversed(TLS_MODES))  # drift hits both alike
        for mode in order:
            out = root / f"tls-{mode}"
            run = command_timing.time_command(mode, REPO, dataset, out, 2, size, frames, TLS_MODES[mode])
            got = command_timing.output_bytes(out)
            reference = got if reference is None else reference
            if got != reference:
                raise RuntimeError(f"--workers 2 ({mode}): outputs differ from the first run's")
            walls[mode].append(run.wall_s)
    load = (load_before, command_timing.load_average() or float("nan"))
    medians = {mode: statistics.median(w) for mode, w in walls.items()}
    ratio = medians["tls"] / medians["plain"]
    print(
        f"\nlocal cluster TLS: datagen build-masks --workers 2, {frames} frames of {size[1]}x{size[0]}, "
        f"median of {repeats}; load average {load[0]:.2f} before, {load[1]:.2f} after"
    )
    for mode, w in walls.items():
        print(f"{mode:<6} median {medians[mode]:>8.2f} s   runs " + ", ".join(f"{x:.2f}" for x in w))
    verdict = "meets" if ratio <= TLS_GOAL else "above"
    print(f"TLS vs plain TCP: x{ratio:.3f} the wall time ({verdict} the goal x{TLS_GOAL})")
    return {"walls": walls, "medians": medians, "ratio": ratio, "goal": TLS_GOAL, "load": list(load)}


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pipeline", choices=sorted(PIPELINES), default="build-masks")
    p.add_argument("--frames", type=int, nargs="+", default=list(DEFAULT_FRAMES), help="sequence lengths to compare")
    p.add_argument("--size", default=f"{DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}", help="HxW")
    p.add_argument("--root", type=Path, default=REPO / "out" / "bench" / "scaling", help="datasets and outputs")
    p.add_argument("--repeats", type=int, default=DEFAULT_REPEATS, help="best of N runs per configuration")
    p.add_argument("--sections", nargs="+", choices=("stages", "command", "tls"), default=["stages", "command", "tls"])
    p.add_argument("--command-frames", type=int, default=COMMAND_FRAMES, help="frames of the whole-command runs")
    p.add_argument("--tls-frames", type=int, default=TLS_FRAMES, help="frames of the TLS-vs-plain runs")
    p.add_argument("--tls-repeats", type=int, default=TLS_REPEATS, help="runs per mode (the median is kept)")
    common.add_baseline_options(p)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    common.warn_if_other_code()
    size = common.parse_size(args.size)
    args.root.mkdir(parents=True, exist_ok=True)
    figures: dict = {}
    if "command" in args.sections:
        codes = {"new": REPO}
        baseline = common.baseline_code(args)
        if baseline is not None:
            codes = {"old": baseline, **codes}
        load_before = command_timing.load_average() or float("nan")
        best, ceiling, alone, ratio = measure_command(args.root, args.command_frames, size, args.repeats, codes)
        load = (load_before, command_timing.load_average() or float("nan"))
        figures["command"] = print_command(best, ceiling, alone, ratio, args.command_frames, size, load)
    if "tls" in args.sections:
        figures["tls"] = measure_tls(args.root, args.tls_frames, size, args.tls_repeats)
    if "stages" in args.sections:
        figures["stages"] = stage_section(args, size)
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


def stage_section(args: argparse.Namespace, size: tuple[int, int]) -> dict:
    ceiling_before = parallel_ceiling()
    rows = measure(args.pipeline, args.root, args.frames, size, args.repeats)
    ceiling = min(ceiling_before, parallel_ceiling())
    print(
        f"\n{args.pipeline} pipeline, {size[1]}x{size[0]}, {multiprocessing.cpu_count()} CPU cores, "
        f"best of {args.repeats}"
    )
    print(
        f"machine check: 2 independent CPU-bound processes give x{ceiling:.2f} the throughput of 1 "
        "(the ceiling for 2 workers)"
    )
    print(
        f"{'frames':>6}  {'config':<12} {'seconds':>8} {'frames/s':>9}  "
        f"{'peak MiB per process':<22} {'cluster start s':>15}"
    )
    for r in rows:
        peaks = ", ".join(f"{m:.0f}" for m in r["peaks_mib"])
        print(
            f"{r['frames']:>6}  {r['config']:<12} {r['seconds']:>8.2f} {r['frames'] / r['seconds']:>9.2f}  "
            f"{peaks:<22} {r['startup_s']:>15.2f}"
        )
    summary = {}
    for frames in args.frames:
        by = {r["config"]: r for r in rows if r["frames"] == frames}
        one, two, inproc = by["1 worker(s)"], by["2 worker(s)"], by["in-process"]
        ratio = one["seconds"] / two["seconds"]
        overhead = one["seconds"] / inproc["seconds"] - 1
        summary[frames] = {"ratio_2_vs_1": ratio, "dask_overhead_1_worker": overhead, "machine_ceiling": ceiling}
        verdict = "meets" if ratio >= RATIO_GOAL else "below"
        print(
            f"{frames} frames: 2 vs 1 workers x{ratio:.2f} ({verdict} the {RATIO_GOAL} goal; "
            f"machine ceiling x{ceiling:.2f}); "
            f"dask overhead at 1 worker {overhead:+.1%}"
        )
    return {"rows": rows, "summary": summary}


if __name__ == "__main__":
    sys.exit(main())
