"""``datagen build-masks``: auxiliary moving-object masks in the official MonoRec layout.

Validates everything first (sequence names, config, dataset metadata,
stereo, instance PNGs, weights, depth checkpoint: exit code 2, nothing
written), then holds OUT's lock (:mod:`datagen.out.lock`) and runs the
six stages of :mod:`datagen.masks.pipeline` through :func:`workflows.run_stages`
(cached and resumable; ``--workers 0`` in this process, otherwise dask).
OUT is checked against its record (``OUT/record.json``,
:mod:`datagen.masks.output_book`): outputs that are missing, damaged, of
another config or of a failed run are rewritten. A frame whose stage raises
is reported with frame, stage and error, the other frames complete, and the
exit code is 1; so is an OS error while writing (a full disk), with the
path and errno. Only OUT's own folders are written into, cleared and
searched (:mod:`datagen.out.owned`): one that is a symlink is exit code 2,
and files there that the record does not list are kept and reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from base import EXIT_FAILED, CommandError, config_hash, describe_os_error, parse_frames
from datagen.cli.common import add_config_options, add_dataset_options, config_from_args
from datagen.masks.checks import check_all
from datagen.masks.export import EXPORT_STAGE, OUTPUT_STAGES, backends
from datagen.masks.output_book import REPORT_OWNER, OutputBook
from datagen.masks.pipeline import STAGES, mask_specs, plan_frames
from datagen.out import names
from datagen.out.lock import hold_out_lock
from datagen.out.owned import check_not_symlinked, describe_strays, remove_own_temp_files
from datagen.out.summary import FrameProblem, RunSummary
from datagen.readers import open_sequences
from datagen.readers.names import check_sequence_name
from datagen.report.writer import finish_run
from datagen.run_resources import run_context
from workflows import (
    RunHooks,
    RunPlan,
    SequencePlan,
    add_cluster_options,
    check_cluster,
    check_options,
    cluster_from_args,
    run_options_from_args,
    run_stages,
)

DEVICES = ("auto", "cpu", "cuda")
# Device files a GPU driver provides: without any of them torch cannot see a GPU (no torch import needed).
GPU_DEVICE_FILES = ("/dev/nvidiactl", "/dev/nvidia0", "/dev/dxg", "/dev/kfd")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``build-masks`` subcommand to ``sub``."""
    p = sub.add_parser(
        "build-masks",
        help="make auxiliary moving-object masks (official MonoRec layout)",
        description="Instances, temporal and static depth, perceptual errors, the 2-of-3 moving-pixel rule and "
        f"temporal matching; writes OUT/{names.SEQUENCES_DIR}/<seq>/{names.MASK_DIR}/*.npy, {names.INDEX_MASK_FILE}, "
        f"{names.AUX_DIR}/*.json and previews, and OUT/{names.SUMMARY_NAME} (docs/mask-layout.md).",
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
    p.add_argument(
        "--offline",
        action="store_true",
        help="never download pretrained weights (runtime.offline): one missing from torch's hub cache is exit 2",
    )
    p.add_argument(
        "--verify",
        action="store_true",
        help=f"compare the SHA-256 of every file in OUT with OUT/{names.RECORD_NAME}, not only sizes "
        "(rewrites what differs)",
    )
    add_cluster_options(p)
    p.set_defaults(func=run)


def resolve_device(requested: str) -> str:
    """``auto`` -> ``cuda`` when a GPU is visible, else ``cpu``; ``cuda`` without a GPU is an error.

    Without any GPU device file torch cannot see a GPU, so ``auto`` resolves
    to ``cpu`` without importing torch (seconds the command need not spend).
    """
    if requested == "auto" and not any(os.path.exists(f) for f in GPU_DEVICE_FILES):
        return "cpu"
    if requested == "cpu":
        return "cpu"
    import torch

    if requested == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if requested == "cuda" and not torch.cuda.is_available():
        raise CommandError("--device cuda but torch sees no GPU")
    return requested


def run(args: argparse.Namespace) -> int:
    """Run ``datagen build-masks``: plan the frames, run the mask stages, keep OUT's record, write the summary.

    Returns:
        The run report's exit code (0 when every task succeeded), or 1 when a
        write of the run's own files failed.

    Raises:
        CommandError: no frame in the requested range has a temporal frame.
    """
    for name in args.sequences:
        check_sequence_name(name)  # before anything is read or created (DatasetError: exit code 2)
    if args.offline:
        args.overrides = [*args.overrides, "runtime.offline=true"]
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
    check_cluster(cluster)  # a --listen address not of this machine, a scheduler that does not answer: exit 2
    plan = RunPlan(
        tuple(SequencePlan(r.name, frames[r.name], r.frame_ids) for r in readers), dilation=cfg.data.dilation
    )
    out = Path(args.out)
    # Workers get absolute paths: they may not share this process's working directory.
    context = run_context(Path(args.dataset).absolute(), [r.name for r in readers], cfg, out.absolute(), device)
    options = run_options_from_args(args, cfg.workflow.retries, cfg.workflow.work_dir)
    # OUT names its files; it clears its own folders of temporary files (the engine only its work dir).
    options = dataclasses.replace(options, report_path=names.run_report_path(out.absolute()), temp_dirs=())
    specs = mask_specs(cfg)
    check_options(specs, options)  # an unknown --force stage: exit code 2 before OUT is created
    sequences = [r.name for r in readers]
    check_not_symlinked(out, sequences, options.work_dir or names.work_dir_path(out))  # exit code 2, nothing written
    for problem in skipped:
        print(f"skipped: sequence {problem.sequence}, frame {problem.frame_id}: {problem.error}", file=sys.stderr)
    started = time.time()
    done: dict = {}
    try:
        with hold_out_lock(out):
            remove_own_temp_files(out, sequences)  # only in OUT's own folders: a dataset root keeps its *.tmp
            book = OutputBook(out, config_hash(cfg), verify=args.verify)

            def finish(report) -> None:
                book.finish(report)
                done["summary"] = run_summary(report, plan, skipped, cfg, device, book, time.time() - started)
                book.save_summary(done["summary"])

            hooks = RunHooks(check_cached=book.check, prepare=book.prepare, finish=finish)
            report = run_stages(specs, plan, context, cluster, options, hooks=hooks)
            report_html = finish_run(out, cfg)  # OUT/run-config.yaml and OUT/report.html
            book.record.put_written(REPORT_OWNER, [names.run_config_path(out), report_html], book.config_hash)
            book.record.save()
    except OSError as exc:
        print(
            f"error: cannot write {describe_os_error(exc)}; "
            "nothing partial is left under a final name, rerun when fixed",
            file=sys.stderr,
        )
        return EXIT_FAILED
    print(format_summary(done["summary"], out, book) + f"\nreport        {report_html}")
    return report.exit_code


def run_summary(report, plan: RunPlan, skipped, cfg, device: str, book: OutputBook, seconds: float) -> RunSummary:
    """The run summary: frames written, instances by decision, failures, skips, seconds per stage.

    Frames and instances are counted from the export results of this run
    (what OUT now holds), not from the files in OUT.
    """
    summary = RunSummary(skipped=list(skipped))
    planned = {(seq.name, f) for seq in plan.sequences for f in seq.frames}
    for (stage, sequence, frame), result in sorted(book.results.items(), key=lambda kv: str(kv[0])):
        if stage == EXPORT_STAGE and (sequence, frame) in planned:
            summary.add_counts(result["counts"])
    for problems, outcomes in ((summary.failures, report.failed), (summary.skipped, report.skipped)):
        for o in outcomes:
            frame = -1 if o.id.frame is None else o.id.frame
            problems.append(FrameProblem(o.id.sequence, frame, o.id.stage, o.problem))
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
        outputs_rewritten=sum(r["stage"] in OUTPUT_STAGES for r in report.rerun),
        outputs_removed=len(book.removed),
        cache_entries_repaired=len(report.repaired),
    )
    if book.strays:  # only then: the summary of a clean folder keeps its bytes
        summary.info["stray_files"] = book.strays
    return summary


def format_summary(summary: RunSummary, out: Path, book: OutputBook) -> str:
    """The lines build-masks prints after the run."""
    d = summary.as_dict()
    info = d["info"]
    per_frame = d["stage_seconds_per_frame"]
    times = ", ".join(f"{k} {v:.2f}" for k, v in per_frame.items()) or "nothing computed"
    lines = [
        f"masks         {d['frames']} frames in {names.sequences_dir(out)} "
        f"({names.MASK_DIR}/, {names.INDEX_MASK_FILE}, {names.AUX_DIR}/)",
        f"instances     {d['instances']} seen: {d['accepted']} moving, {d['static']} static, "
        f"{d['undecided']} undecided",
        f"s per frame   {times}",
        f"summary       {names.summary_path(out)}",
        f"record        {names.record_path(out)} ({len(book.record.files)} files; "
        f"{book.check.checked} output tasks checked, "
        f"{info['outputs_rewritten']} rewritten, {info['outputs_removed']} stale files removed)",
    ]
    if info.get("stray_files"):
        lines.append(f"strays        {describe_strays(info['stray_files'])}")
    if info["cache_entries_repaired"]:
        lines.append(
            f"repaired      {info['cache_entries_repaired']} corrupt cache entries recomputed ({names.RUN_REPORT_NAME})"
        )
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
