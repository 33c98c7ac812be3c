"""``datagen build-masks``: auxiliary moving-object masks in the official MonoRec layout.

Validates everything first (config, dataset metadata, stereo, instance PNGs,
weights, depth checkpoint: exit code 2, nothing written), then runs the five
stages of :mod:`datagen.masks.pipeline` through :func:`workflows.run_stages`
(cached and resumable; ``--workers 0`` in this process, otherwise dask), and
writes ``OUT/summary.json``. A frame whose stage raises is reported with
frame, stage and error, the other frames complete, and the exit code is 1.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from datagen.cli.common import CommandError, add_config_options, add_dataset_options, config_from_args
from datagen.masks import outputs
from datagen.masks.checks import check_all
from datagen.masks.pipeline import STAGES, backends, mask_specs, plan_frames
from datagen.masks.summary import FrameProblem, RunSummary, write_summary
from datagen.readers import open_sequences
from datagen.report.html_page import finish_run
from datagen.run_resources import run_context
from datagen.stages.types import MatchResult
from monorec.config import config_hash
from workflows import RunPlan, run_stages
from workflows.cli_options import add_cluster_options, cluster_from_args, run_options_from_args
from workflows.plan import SequencePlan
from workflows.status import FAILED, SKIPPED

DEVICES = ("auto", "cpu", "cuda")
NO_MASK = np.zeros((0, 0), bool)  # the summary counts records only


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``build-masks`` subcommand to ``sub``."""
    p = sub.add_parser(
        "build-masks",
        help="make auxiliary moving-object masks (official MonoRec layout)",
        description="Instances, temporal and static depth, perceptual errors, the 2-of-3 moving-pixel rule and "
        "temporal matching; writes OUT/sequences/<seq>/mvobj_mask/*.npy, index_mask.json, aux/*.json and "
        "previews, and OUT/summary.json (docs/mask-layout.md).",
    )
    add_dataset_options(p)
    add_config_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument(
        "--frames",
        type=parse_frames,
        default=None,
        metavar="FIRST:LAST",
        help="frame ids to process, both ends included",
    )
    p.add_argument(
        "--device", choices=DEVICES, default=None, help="where models run (default: the config's runtime.device)"
    )
    add_cluster_options(p)
    p.set_defaults(func=run)


def parse_frames(text: str) -> tuple[int, int]:
    """``"168:170"`` -> (168, 170)."""
    first, sep, last = text.partition(":")
    try:
        a, b = int(first), int(last)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST frame ids such as 168:170, got {text!r}") from None
    if not sep or a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST with 0 <= FIRST <= LAST, got {text!r}")
    return a, b


def resolve_device(requested: str) -> str:
    """``auto`` -> ``cuda`` when a GPU is visible, else ``cpu``; ``cuda`` without a GPU is an error."""
    import torch

    if requested == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if requested == "cuda" and not torch.cuda.is_available():
        raise CommandError("--device cuda but torch sees no GPU")
    return requested


def run(args: argparse.Namespace) -> int:
    """Run ``datagen build-masks``: plan the frames, run the mask stages, write the summary.

    Returns:
        The run report's exit code (0 when every task succeeded).

    Raises:
        CommandError: no frame in the requested range has a temporal frame.
    """
    cfg = config_from_args(args)
    device = resolve_device(args.device or cfg.runtime.device)
    readers = open_sequences(args.dataset, args.sequences, cfg.data)
    frames, skipped = plan_frames(readers, cfg, args.frames)
    if not any(frames.values()):
        what = f"in {args.frames[0]}:{args.frames[1]}" if args.frames else "in the dataset"
        raise CommandError(f"no frame to process {what} (with at least one temporal frame)")
    for warning in check_all(readers, frames, cfg):
        print(warning, file=sys.stderr)
    cluster = cluster_from_args(args, device)  # bad flags: ClusterError, exit code 2 (run_guarded)
    plan = RunPlan(
        tuple(SequencePlan(r.name, frames[r.name], r.frame_ids) for r in readers), dilation=cfg.data.dilation
    )
    context = run_context(args.dataset, [r.name for r in readers], cfg, args.out, device)
    options = run_options_from_args(args, cfg.workflow.retries, cfg.workflow.work_dir)
    for problem in skipped:
        print(f"skipped: sequence {problem.sequence}, frame {problem.frame_id}: {problem.error}", file=sys.stderr)
    started = time.time()
    report = run_stages(mask_specs(cfg), plan, context, cluster, options)
    summary = run_summary(report, plan, skipped, cfg, device, Path(args.out), time.time() - started)
    write_summary(args.out, summary)
    report_html = finish_run(args.out, cfg)  # OUT/run-config.yaml and OUT/report.html
    print(format_summary(summary, Path(args.out)) + f"\nreport        {report_html}")
    return report.exit_code


def run_summary(report, plan: RunPlan, skipped, cfg, device: str, out: Path, seconds: float) -> RunSummary:
    """The run summary: frames written, instances by decision, failures, skips, seconds per stage."""
    summary = RunSummary(skipped=list(skipped))
    for seq in plan.sequences:
        for frame_id in seq.frames:
            path = outputs.aux_json_path(out, seq.name, frame_id)
            if not path.is_file() or not outputs.mask_path(out, seq.name, frame_id).is_file():
                continue
            doc = outputs.read_aux(out, seq.name, frame_id)
            summary.add_frame(MatchResult(mask=NO_MASK, records=outputs.records_from_aux(doc)))
    for o in report.outcomes:
        frame = -1 if o.id.frame is None else o.id.frame
        if o.status == FAILED:
            error = f"{o.error.type}: {o.error.message}" if o.error else ""
            summary.failures.append(FrameProblem(o.id.sequence, frame, o.id.stage, error))
        elif o.status == SKIPPED:
            summary.skipped.append(FrameProblem(o.id.sequence, frame, o.id.stage, o.reason or ""))
    for name in STAGES:
        stats = report.stages.get(name)
        summary.add_seconds(name, stats.task_s if stats else 0.0)
    summary.info.update(
        status=report.status,
        device=device,
        backends=backends(cfg),
        config_hash=config_hash(cfg),
        wall_s=seconds,
        frames_planned=plan.frame_count,
    )
    return summary


def format_summary(summary: RunSummary, out: Path) -> str:
    """The lines build-masks prints after the run."""
    d = summary.as_dict()
    per_frame = d["stage_seconds_per_frame"]
    times = ", ".join(f"{k} {v:.2f}" for k, v in per_frame.items()) or "nothing computed"
    lines = [
        f"masks         {d['frames']} frames in {out / outputs.SEQUENCES_DIR} (mvobj_mask/, index_mask.json, aux/)",
        f"instances     {d['instances']} seen: {d['accepted']} moving, {d['static']} static, "
        f"{d['undecided']} undecided",
        f"s per frame   {times}",
        f"summary       {outputs.summary_path(out)}",
    ]
    if d["skipped"]:
        lines.append(
            f"skipped       {len(d['skipped'])}: "
            + "; ".join(f"{p['sequence']}/{p['frame_id']} ({p['stage']}: {p['error']})" for p in d["skipped"][:5])
        )
    if d["failures"]:
        lines.append(f"FAILED        {len(d['failures'])} task(s):")
        lines += [
            f"  sequence {p['sequence']}, frame {p['frame_id']}, stage {p['stage']}: {p['error']}"
            for p in d["failures"]
        ]
    return "\n".join(lines)
