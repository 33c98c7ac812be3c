"""Benchmark: seconds per frame of each build-masks stage and frames/s overall, on the CPU.

Cases, on one synthetic sequence (``datagen synth``, 256 x 512):

1. ``classical``: configs/classical.yaml (files instances, classical depth,
   weight-free SSIM error, the improved moving rule);
2. ``maskrcnn``: the same with Mask R-CNN instances (random weights: a
   forward pass costs the same whatever the weights; torchvision's default
   internal size, shorter side 800);
3. ``vgg16``: the same with the VGG-16 perceptual error (random weights);
4. ``maskrcnn+vgg16``: both (the paper's learned parts, classical depth).

Each case runs ``--repeats`` times in this process (``--workers 0``), each time
into a fresh output folder (nothing cached) and with models built anew.
Per stage the table gives the median of the per-frame task times over all
frames and repeats; the first task of a model-using stage includes building
the model, which the median leaves out (the ``setup s`` column gives the
median of those first tasks). ``frames/s`` is frames over the run's wall
time, median over repeats, model building included.

    python benchmarks/build_masks.py [--frames 8] [--repeats 3] [--threads 2] [--cases classical vgg16]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "classical.yaml"
SIZE = (256, 512)
CASES = {
    "classical": [],
    "maskrcnn": ["instances.backend=maskrcnn", "instances.maskrcnn.random_weights=true"],
    "vgg16": ["perceptual.backend=vgg16", "perceptual.vgg16.random_weights=true"],
    "maskrcnn+vgg16": [
        "instances.backend=maskrcnn",
        "instances.maskrcnn.random_weights=true",
        "perceptual.backend=vgg16",
        "perceptual.vgg16.random_weights=true",
    ],
}
STAGES = ("instances", "depth", "moving", "match", "export")
# Issue 13's options (far evidence, track pooling) off: the baseline of the 1.5x bar (--cases classical classical-off).
CASES["classical-off"] = ["moving.far_frames=0", "match.track_frames=1"]


def run_case(dataset: Path, overrides: list[str], out: Path, threads: int):
    """One build-masks run in this process with ``threads`` CPU threads per stage task; returns its RunReport."""
    from datagen.config import load_pipeline_config
    from datagen.masks.checks import check_all
    from datagen.masks.pipeline import mask_specs, plan_frames
    from datagen.readers import open_sequences
    from datagen.run_resources import run_context
    from workflows import ClusterOptions, RunOptions, RunPlan, run_stages
    from workflows.plan import SequencePlan

    # NOTE: stage tasks run with workflow.threads (datagen/threads.py), not the process's thread count.
    cfg = load_pipeline_config(CONFIG, [*overrides, f"workflow.threads={threads}"])
    readers = open_sequences(dataset, ["00"], cfg.data)
    frames, _ = plan_frames(readers, cfg)
    check_all(readers, frames, cfg)
    plan = RunPlan(tuple(SequencePlan(r.name, frames[r.name], r.frame_ids) for r in readers), cfg.data.dilation)
    context = run_context(dataset, ("00",), cfg, out, "cpu")
    with open("/dev/null", "w") as quiet:
        return run_stages(
            mask_specs(cfg), plan, context, ClusterOptions(workers=0), RunOptions(progress=False), stream=quiet
        )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument(
        "--threads",
        type=int,
        default=2,
        help="torch/OpenCV threads per stage task (workflow.threads; the target machine has 2 cores)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = p.parse_args()

    import torch

    from datagen.synth import synthesize
    from workflows import worker_state

    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        dataset = Path(tmp) / "dataset"
        synthesize(dataset, frames=args.frames, seed=args.seed, size=SIZE)
        rows = []
        for case in args.cases:
            per_stage = {s: [] for s in STAGES}
            setup = {s: [] for s in STAGES}
            fps = []
            for r in range(args.repeats):
                worker_state.clear()  # models are built anew, as in a fresh process
                report = run_case(dataset, CASES[case], Path(tmp) / f"{case}-{r}", args.threads)
                if report.status != "ok":
                    print(f"{case}: run failed ({report.status})", file=sys.stderr)
                    return 1
                for stage in STAGES:
                    done = sorted(
                        (o for o in report.outcomes if o.id.stage == stage and o.status == "computed"),
                        key=lambda o: o.started,
                    )
                    if done:
                        setup[stage].append(done[0].seconds)
                        per_stage[stage].extend(o.seconds for o in done[1:] or done)
                fps.append(report.frames / report.wall_s)
            rows.append(
                (
                    case,
                    {s: statistics.median(v) for s, v in per_stage.items() if v},
                    {s: statistics.median(v) for s, v in setup.items() if v},
                    statistics.median(fps),
                )
            )
    print(
        f"build-masks on the CPU (workflow.threads={args.threads}), {args.frames} frames of {SIZE[1]}x{SIZE[0]}, "
        f"{args.repeats} repeats; seconds per frame (median; export: one task per frame)"
    )
    head = (
        f"{'case':<16}" + "".join(f"{s:>10}" for s in STAGES) + f"{'frames/s':>10}   setup s (first task, model build)"
    )
    print(head)
    print("-" * len(head))
    for case, med, first, fps in rows:
        cells = "".join(f"{med.get(s, float('nan')):>10.3f}" for s in STAGES)
        setup_text = ", ".join(f"{s} {first[s]:.2f}" for s in ("instances", "moving") if s in first)
        print(f"{case:<16}{cells}{fps:>10.2f}   {setup_text}")
    options_ratio(rows)
    return 0


def options_ratio(rows) -> None:
    """Seconds per frame of classical.yaml as shipped over the same with issue 13's options off (bar: 1.5)."""
    fps = {case: f for case, _, _, f in rows}
    if "classical" in fps and "classical-off" in fps:
        print(f"options on / off, seconds per frame (wall): {fps['classical-off'] / fps['classical']:.2f}")


if __name__ == "__main__":
    sys.exit(main())
