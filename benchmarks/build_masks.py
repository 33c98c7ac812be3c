"""Benchmark: seconds per frame of each build-masks stage and frames/s overall, on the CPU.

Cases, on one synthetic sequence (``datagen synth``, 256 x 512):

1. ``classical``: configs/classical.yaml (files instances, classical depth,
   weight-free SSIM error, the improved moving rule);
2. ``classical-old-depth``: the classical depth stage as it was before its
   OpenCV plane sweep: classical.yaml run by the code of commit bb10e02
   (``--baseline-commit``, checked out in a git worktree; or
   ``--baseline-code DIR``) with that checkout's configs/classical.yaml, in
   a child process that stays up for every repeat (benchmarks/common.py):
   old and new depth in one run, the old pipeline around the old stage;
3. ``maskrcnn``: classical with Mask R-CNN instances (random weights: a
   forward pass costs the same whatever the weights; torchvision's default
   internal size, shorter side 800);
4. ``vgg16``: classical with the VGG-16 perceptual error (random weights);
5. ``maskrcnn+vgg16``: both (the paper's learned parts, classical depth);
6. ``classical-off``: classical with issue 13's options off (far evidence, track pooling);
7. ``movers-options``: classical with issue 26's options on (static residual, mutual matches, IoU-weighted
   track pooling, at least 2 ratios): with ``--cases classical classical-off movers-options`` each
   option set's cost per frame, in seconds and as a fraction of the official cost volume of the same run.

Each case runs ``--repeats`` times in this process (``--workers 0``; the old
code in its child process), each time into a fresh output folder (nothing
cached) and with models built anew; the repeats of the cases alternate, so
machine load hits them alike. Per stage the table gives the median of the per-frame task times over all frames and
repeats; the first task of a model-using stage includes building the model,
which the median leaves out (the ``setup s`` column gives the median of those
first tasks). ``frames/s`` is frames over the run's wall time, median over
repeats, model building included.

Also timed in the same run and thread setting, between the repeats: the
official-algorithm cost volume (benchmarks/official_baseline.py; batch 1,
256 x 512, 2 frames, 32 depth steps). The summary gives, per thread count,
the classical depth stage old and new (s/frame, new / old; goal <= 0.25) and
whole-pipeline seconds per frame (wall time / frames: in-process, setup and
export included) of the old and the new code, and each over the official
cost volume's seconds (goal for the new <= 0.4).

    python benchmarks/build_masks.py [--frames 8] [--repeats 3] [--threads 1 2] [--cases classical vgg16]
        [--baseline-commit REV | --baseline-code DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

import common

CONFIG = Path("configs") / "classical.yaml"  # of this checkout, and of the baseline's
SIZE = (256, 512)
OLD_DEPTH = "classical-old-depth"
CASES = {
    "classical": [],
    OLD_DEPTH: [],
    "maskrcnn": ["instances.backend=maskrcnn", "instances.maskrcnn.random_weights=true"],
    "vgg16": ["perceptual.backend=vgg16", "perceptual.vgg16.random_weights=true"],
    "maskrcnn+vgg16": [
        "instances.backend=maskrcnn",
        "instances.maskrcnn.random_weights=true",
        "perceptual.backend=vgg16",
        "perceptual.vgg16.random_weights=true",
    ],
}
STAGES = ("instances", "depth", "moving", "match", "export", "index")
DEPTH_GOAL = 0.25  # new / old classical depth, s/frame (issue 12)
PIPELINE_GOAL = 0.4  # whole-pipeline s/frame over the official cost volume
OPTIONS_GOAL = 1.5  # classical.yaml as shipped over the same with issue 13's options off, s/frame
# Issue 13's options (far evidence, track pooling) off: the baseline of the 1.5x bar (--cases classical classical-off).
CASES["classical-off"] = ["moving.far_frames=0", "match.track_frames=1"]
# Issue 26's options on top of classical.yaml (off there): what they cost per frame, against the official cost volume.
CASES["movers-options"] = [
    "moving.residual_max_pixels=1000",
    "match.mutual=true",
    "match.weighting=iou",
    "match.min_ratios=2",
]
OPTION_PAIRS = (("classical", "classical-off"), ("movers-options", "classical"))  # (with, without) the options


def run_case(config: str, dataset: str, overrides: list[str], out: str, threads: int) -> dict:
    """One build-masks run in this process with ``threads`` CPU threads per stage task, models built anew.

    Also served to the baseline code (arguments and result are JSON). Returns
    ``{"status", "frames", "wall_s", "seconds": {stage: computed tasks' seconds, in start order}}``.
    """
    from datagen.config import load_pipeline_config
    from datagen.masks.checks import check_all
    from datagen.masks.pipeline import mask_specs, plan_frames
    from datagen.readers import open_sequences
    from datagen.run_resources import run_context
    from workflows import ClusterOptions, RunOptions, RunPlan, run_stages, worker_state
    from workflows.plan import SequencePlan

    worker_state.clear()  # models are built anew, as in a fresh process
    # NOTE: stage tasks run with workflow.threads (datagen/threads.py), not the process's thread count.
    cfg = load_pipeline_config(Path(config), [*overrides, f"workflow.threads={threads}"])
    readers = open_sequences(Path(dataset), ["00"], cfg.data)
    frames, _ = plan_frames(readers, cfg)
    check_all(readers, frames, cfg)
    plan = RunPlan(tuple(SequencePlan(r.name, frames[r.name], r.frame_ids) for r in readers), cfg.data.dilation)
    context = run_context(Path(dataset), ("00",), cfg, Path(out), "cpu")
    with open("/dev/null", "w") as quiet:
        report = run_stages(
            mask_specs(cfg), plan, context, ClusterOptions(workers=0), RunOptions(progress=False), stream=quiet
        )
    done = sorted((o for o in report.outcomes if o.status == "computed"), key=lambda o: o.started)
    seconds = {stage: [o.seconds for o in done if o.id.stage == stage] for stage in STAGES}
    return {"status": report.status, "frames": report.frames, "wall_s": report.wall_s, "seconds": seconds}


def official_cost_volume(threads: int):
    """A timer of the official-algorithm cost volume: batch 1, 256 x 512, 2 frames, 32 steps (seconds per call)."""
    import torch
    from official_baseline import baseline_cost_volume

    inputs = common.make_inputs(1)

    def timed() -> float:
        with common.torch_threads(threads), torch.inference_mode():
            start = time.perf_counter()
            baseline_cost_volume(*inputs)
            return time.perf_counter() - start

    return timed


def measure(
    dataset: Path, cases: list[str], repeats: int, threads: int, tmp: Path, old: Optional[common.BaselineProcess]
):
    """Rows (case, per-stage medians, first-task medians, frames/s, s/frame) and the official cost volume's times.

    ``old`` runs the ``classical-old-depth`` case, with its checkout's configs/classical.yaml.
    """
    per_stage = {c: {s: [] for s in STAGES} for c in cases}
    setup = {c: {s: [] for s in STAGES} for c in cases}
    fps = {c: [] for c in cases}
    spf = {c: [] for c in cases}
    official = official_cost_volume(threads)
    official()  # warm-up
    official_s = []
    for r in range(repeats):
        for case in cases:
            args = (str(dataset), CASES[case], str(tmp / f"{case}-{threads}-{r}"), threads)
            if case == OLD_DEPTH:
                report = old.call("run_case", str(old.code / CONFIG), *args)
            else:
                report = run_case(str(common.REPO / CONFIG), *args)
            if report["status"] != "ok":
                raise RuntimeError(f"{case}: run failed ({report['status']})")
            for stage, done in report["seconds"].items():
                if done:
                    setup[case][stage].append(done[0])
                    per_stage[case][stage].extend(done[1:] or done)
            fps[case].append(report["frames"] / report["wall_s"])
            spf[case].append(report["wall_s"] / report["frames"])
        official_s.append(official())
    med = statistics.median
    rows = [
        (
            c,
            {s: med(v) for s, v in per_stage[c].items() if v},
            {s: med(v) for s, v in setup[c].items() if v},
            med(fps[c]),
            med(spf[c]),
        )
        for c in cases
    ]
    return rows, official_s


def print_table(rows, threads: int, frames: int, repeats: int) -> None:
    print(
        f"\nbuild-masks on the CPU (workflow.threads={threads}), {frames} frames of {SIZE[1]}x{SIZE[0]}, "
        f"{repeats} repeats; seconds per frame (median; index: per sequence)"
    )
    common.print_head(
        f"{'case':<20}" + "".join(f"{s:>10}" for s in STAGES) + f"{'frames/s':>10}   setup s (first task)"
    )
    for case, med, first, fps, _ in rows:
        cells = "".join(f"{med.get(s, float('nan')):>10.3f}" for s in STAGES)
        setup_text = ", ".join(f"{s} {first[s]:.2f}" for s in ("instances", "moving") if s in first)
        print(f"{case:<20}{cells}{fps:>10.2f}   {setup_text}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1, 2],
        help="torch/OpenCV threads per stage task (workflow.threads; the target machine has 2 cores)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cases", nargs="+", default=["classical", OLD_DEPTH], choices=list(CASES))
    common.add_baseline_options(p, common.CLASSICAL_DEPTH_BASELINE)
    args = p.parse_args()
    common.warn_if_other_code()

    from datagen.synth import synthesize

    summary = []
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        old = None
        if OLD_DEPTH in args.cases:
            old = stack.enter_context(common.BaselineProcess(Path(__file__).resolve(), common.baseline_code(args)))
            print(f"{OLD_DEPTH}: the code of {old.code}", flush=True)
        dataset = Path(tmp) / "dataset"
        synthesize(dataset, frames=args.frames, seed=args.seed, size=SIZE)
        for threads in args.threads:
            rows, official_s = measure(dataset, args.cases, args.repeats, threads, Path(tmp), old)
            print_table(rows, threads, args.frames, args.repeats)
            options_ratio(rows)
            options_cost(rows, statistics.median(official_s))
            by_case = {r[0]: r for r in rows}
            summary.append((threads, by_case, statistics.median(official_s)))
    print(f"\nsummary: seconds per frame, medians of {args.repeats} alternating repeats (this run only)")
    head = (
        f"{'threads':>7} {'depth old':>10} {'depth new':>10} {'new/old':>8} {'pipeline old':>13} {'new':>6} "
        f"{'official cv':>12} {'pipeline/official old':>22} {'new':>6}"
    )
    common.print_head(head)
    ok = True
    for threads, by_case, official in summary:
        depth = lambda case: by_case[case][1].get("depth") if case in by_case else None
        pipeline = lambda case: by_case[case][4] if case in by_case else None
        old, new = depth(OLD_DEPTH), depth("classical")
        ratio = new / old if old and new else None
        over = {c: pipeline(c) / official if pipeline(c) else None for c in (OLD_DEPTH, "classical")}
        ok &= (ratio is None or ratio <= DEPTH_GOAL) and (
            over["classical"] is None or over["classical"] <= PIPELINE_GOAL
        )
        cell = lambda x, f: f"{x:{f}}" if x is not None else "-"
        print(
            f"{threads:>7} {cell(old, '>10.3f')} {cell(new, '>10.3f')} {cell(ratio, '>8.3f')} "
            f"{cell(pipeline(OLD_DEPTH), '>13.3f')} {cell(pipeline('classical'), '>6.3f')} {official:>12.3f} "
            f"{cell(over[OLD_DEPTH], '>22.3f')} {cell(over['classical'], '>6.3f')}"
        )
    print(f"goals: depth new/old <= {DEPTH_GOAL}, pipeline/official <= {PIPELINE_GOAL}: {'met' if ok else 'NOT met'}")
    print(common.load_line())
    return 0


def options_ratio(rows) -> None:
    """Seconds per frame of classical.yaml as shipped over the same with issue 13's options off."""
    spf = {case: s for case, _, _, _, s in rows}
    if "classical" in spf and "classical-off" in spf:
        ratio = spf["classical"] / spf["classical-off"]
        print(f"options on / off, seconds per frame (wall): {ratio:.2f} (goal <= {OPTIONS_GOAL})")


def options_cost(rows, official: float) -> None:
    """Per pair of :data:`OPTION_PAIRS` run: what the options add per frame, in s and over the official cost volume.

    Two figures: the wall time per frame (setup and export included) and the
    moving and match stages' task seconds per frame (medians), where the
    options do their work.
    """
    by_case = {case: (med, s) for case, med, _, _, s in rows}
    for with_options, without in OPTION_PAIRS:
        if with_options not in by_case or without not in by_case:
            continue
        (med_on, wall_on), (med_off, wall_off) = by_case[with_options], by_case[without]
        stages = sum(med_on.get(s, 0.0) - med_off.get(s, 0.0) for s in ("moving", "match"))
        print(
            f"{with_options} over {without}: wall {wall_on - wall_off:+.3f} s/frame "
            f"({(wall_on - wall_off) / official:+.3f} of the official cost volume's {official:.3f} s), "
            f"moving + match {stages:+.3f} s/frame ({stages / official:+.3f})"
        )


if __name__ == "__main__":
    sys.exit(common.serve({"run_case": run_case}) if sys.argv[1:] == [common.SERVE_FLAG] else main())
