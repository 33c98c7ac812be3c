"""Benchmark: the whole ``datagen build-masks`` command, as a user runs it, over the official cost volume (issue 24).

``ratio`` section: the command (the ``datagen`` console script in a child
process, start-up, checks, report and export included) on ``--frames`` (24)
synthetic frames of 256 x 512 with configs/classical.yaml as shipped (far
evidence and track pooling on), ``--workers 0``, default threads; for this
checkout and a baseline (``--baseline-commit``, default f473c1c, each with
its own configs/classical.yaml), alternating, with the official-algorithm
cost volume (benchmarks/official_baseline.py: batch 1, 256 x 512, 2 frames,
32 steps, default threads) timed in this process between the runs. Medians
of ``--repeats``. Printed per code: seconds per frame of the whole command
and over the cost volume (goal <= 0.15); per stage, its task seconds per
frame over the cost volume beside issue 24's budget; the fixed cost (wall
minus the tasks' seconds: imports, checks, the report); and ``datagen
--help``'s wall seconds.

``scaling`` section: the command at ``--scaling-frames`` (48) frames,
``--workers 2`` against ``--workers 1``, this checkout, median of
``--repeats`` alternating runs (goal >= 1.7), outputs compared.

    python benchmarks/whole_command.py [--sections ratio scaling] [--repeats 3] [--baseline-code /tmp/f473c1c]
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
from typing import Optional, Sequence

import command_timing
import common

BASELINE = "f473c1c"  # main when issue 24 was filed
SIZE = (256, 512)
# Issue 24's budgets: a stage's task seconds per frame over the official cost volume's seconds.
BUDGETS = {"instances": 0.005, "depth": 0.05, "moving": 0.05, "match": 0.01, "export": 0.015}
MATCH_STAGES = ("links", "tracks", "match")  # the match of this checkout is three stages; f473c1c's is one
ORDER = ("instances", "depth", "moving", *MATCH_STAGES, "export", "index")
RATIO_GOAL = 0.15
SCALING_GOAL = 1.7
FIXED_GOAL_S = 1.0
HELP_GOAL_S = 0.5


def official_timer():
    """Seconds of one official-algorithm cost volume (batch 1, 256 x 512, 2 frames, 32 steps), default threads."""
    import torch
    from official_baseline import baseline_cost_volume

    inputs = common.make_inputs(1)

    def timed() -> float:
        with torch.inference_mode():
            start = time.perf_counter()
            baseline_cost_volume(*inputs)
            return time.perf_counter() - start

    timed()  # warm-up
    return timed


def help_seconds(code_dir: Path) -> float:
    """Wall seconds of ``datagen --help`` with ``code_dir``'s code."""
    env = {**os.environ, "PYTHONPATH": str(code_dir)}
    start = time.perf_counter()
    subprocess.run([*command_timing.datagen_command(code_dir), "--help"], capture_output=True, env=env, check=True)
    return time.perf_counter() - start


def stage_seconds(out: Path, frames: int) -> dict[str, float]:
    """Task seconds per frame of each stage of the run in ``out`` (the match's stages also summed as ``match``)."""
    report = json.loads((out / "run-report.json").read_text())
    per_frame = {stage: s["task_s"] / frames for stage, s in report["stages"].items()}
    if "links" in per_frame:
        per_frame["match"] = sum(per_frame.get(s, 0.0) for s in MATCH_STAGES)
    return per_frame


def ratio_section(root: Path, frames: int, repeats: int, codes: dict[str, Path]) -> dict:
    """Alternating runs of each code and the official cost volume; the medians, printed and returned."""
    dataset = root / f"synth-{frames}"
    if not dataset.is_dir():
        from datagen.synth import synthesize

        synthesize(dataset, frames=frames, seed=0, size=SIZE)
    official = official_timer()
    runs: dict[str, list] = {code: [] for code in codes}
    cv: list[float] = []
    for _ in range(repeats):
        for code, code_dir in codes.items():
            out = root / f"ratio-{code}"
            run = command_timing.time_command(code, code_dir, dataset, out, 0, SIZE, frames)
            runs[code].append((run.wall_s, stage_seconds(out, frames), run.task_s, help_seconds(code_dir)))
            cv.append(official())
    med = statistics.median
    cv_s = med(cv)
    print(f"\nwhole command, {frames} frames {SIZE[1]}x{SIZE[0]}, --workers 0, {repeats} repeats; {common.load_line()}")
    print(f"official cost volume {cv_s:.3f} s (median of {len(cv)}, between the runs)")
    figures = {"official_cv_s": cv_s, "codes": {}}
    for code, rows in runs.items():
        wall = med(r[0] for r in rows)
        per_frame = wall / frames
        fixed = med(r[0] - r[2] for r in rows)
        help_s = med(r[3] for r in rows)
        stages = {s: med(r[1].get(s, 0.0) for r in rows) for s in rows[0][1]}
        figures["codes"][code] = {"s_per_frame": per_frame, "ratio": per_frame / cv_s, "fixed_s": fixed}
        figures["codes"][code].update(help_s=help_s, stages=stages)
        print(
            f"{code:>4}: {per_frame:.3f} s/frame = {per_frame / cv_s:.3f}x the cost volume (goal <= {RATIO_GOAL}); "
            f"fixed {fixed:.2f} s (goal <= {FIXED_GOAL_S}); datagen --help {help_s:.2f} s (goal <= {HELP_GOAL_S})"
        )
    common.print_head(f"{'stage':<10}" + "".join(f"{c + ' s/fr':>12}{c + ' /cv':>10}" for c in runs) + f"{'budget':>9}")
    seen = dict.fromkeys(s for rows in runs.values() for s in rows[0][1])
    for stage in sorted(seen, key=lambda s: ORDER.index(s) if s in ORDER else len(ORDER)):
        cells = ""
        for code in runs:
            value = figures["codes"][code]["stages"].get(stage)
            cells += f"{'-':>12}{'-':>10}" if value is None else f"{value:>12.4f}{value / cv_s:>10.4f}"
        budget = f"{BUDGETS[stage]:>9.3f}" if stage in BUDGETS else f"{'':>9}"
        print(f"{stage:<10}{cells}{budget}")
    return figures


def scaling_section(root: Path, frames: int, repeats: int, code_dir: Path) -> dict:
    """``--workers 2`` against ``--workers 1`` on ``frames`` frames, median of ``repeats`` alternating runs."""
    dataset = root / f"synth-{frames}"
    if not dataset.is_dir():
        from datagen.synth import synthesize

        synthesize(dataset, frames=frames, seed=0, size=SIZE)
    walls: dict[int, list[float]] = {1: [], 2: []}
    outputs = {}
    for _ in range(repeats):
        for workers in (1, 2):
            out = root / f"scaling-{workers}w"
            run = command_timing.time_command("new", code_dir, dataset, out, workers, SIZE, frames)
            walls[workers].append(run.wall_s)
            got = command_timing.output_bytes(out)
            if outputs.setdefault("first", got) != got:
                raise RuntimeError(f"--workers {workers}: outputs differ from the first run's")
    one, two = statistics.median(walls[1]), statistics.median(walls[2])
    print(f"\nwhole command, {frames} frames, median of {repeats} alternating runs; {common.load_line()}")
    print(f"--workers 1 {one:.1f} s, --workers 2 {two:.1f} s: x{one / two:.2f} (goal >= {SCALING_GOAL})")
    print(f"runs: 1 worker {[round(w, 1) for w in walls[1]]}, 2 workers {[round(w, 1) for w in walls[2]]}")
    return {"workers_1_s": walls[1], "workers_2_s": walls[2], "speedup": one / two}


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sections", nargs="+", choices=("ratio", "scaling"), default=["ratio", "scaling"])
    p.add_argument("--frames", type=int, default=24, help="frames of the ratio runs")
    p.add_argument("--scaling-frames", type=int, default=48, help="frames of the scaling runs")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--root", type=Path, default=common.REPO / "out" / "bench" / "whole-command")
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    common.add_baseline_options(p, BASELINE)
    args = p.parse_args(argv)
    common.warn_if_other_code()
    args.root.mkdir(parents=True, exist_ok=True)
    figures = {}
    if "ratio" in args.sections:
        codes = {"new": common.REPO}
        baseline = common.baseline_code(args)
        if baseline is not None:
            codes = {"old": baseline, **codes}
        figures["ratio"] = ratio_section(args.root, args.frames, args.repeats, codes)
    if "scaling" in args.sections:
        figures["scaling"] = scaling_section(args.root, args.scaling_frames, args.repeats, common.REPO)
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
