"""``datagen pointcloud``: the static point cloud of a ``build-masks`` run, moving objects removed (docs/pointcloud.md).

The run's config is the one recorded in OUT (``run-config.yaml``), so the
stage cache is found wherever ``workflow.work_dir`` put it; ``--config`` and
``--set`` are needed only for a folder without that record and must then
give the run's config hash. The command holds OUT's lock, writes the PLY
atomically, records what it wrote in ``OUT/pointcloud.json`` and refreshes
``OUT/report.html`` so that the report shows the preview.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from base import CommandError, Progress, config_hash
from datagen.cli.build_masks import DEVICES, resolve_device
from datagen.cli.common import add_config_options, add_dataset_options, config_from_args
from datagen.cloud.fusion import CloudError, CloudResult, cloud_frames, fuse_sequence
from datagen.cloud.record import write_record
from datagen.cloud.static_depth import StaticDepth, StaticDepthError
from datagen.config import PipelineConfig
from datagen.masks.out_lock import hold_out_lock
from datagen.masks.record import record_written
from datagen.masks.run_config import recorded_config, run_config_path
from datagen.masks.summary import read_summary
from datagen.readers import open_sequences
from datagen.report.html_page import write_report
from monorec import add_cloud_options, cloud_options_from_args, read_ply, render_preview, write_preview


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``datagen pointcloud`` to the subcommands."""
    p = sub.add_parser(
        "pointcloud",
        help="fuse a run's static depth into one world-frame point cloud, moving objects removed",
        description="For each keyframe of the build-masks run in --masks: D_t^S from its stage cache (computed when "
        "missing), the accepted moving instances removed (the aux mask), back-projected into the world frame of the "
        "poses with the keyframe's colours; written as a binary PLY (x, y, z float32 metres; red, green, blue uint8).",
    )
    add_dataset_options(p)
    add_config_options(p)
    p.add_argument("--masks", type=Path, required=True, metavar="OUT", help="the output folder of build-masks")
    add_cloud_options(p)
    p.add_argument("--device", choices=DEVICES, default="cpu", help="where a missing D_t^S is computed (default cpu)")
    p.set_defaults(func=run)


def run_config(args: argparse.Namespace) -> PipelineConfig:
    """The config of the run in ``--masks``: the recorded one, else ``--config``/``--set`` checked against its hash."""
    recorded = recorded_config(args.masks)
    given = args.config is not None or bool(args.overrides)
    if recorded is not None:
        if given and config_hash(config_from_args(args)) != config_hash(recorded):
            print(
                f"note: using the config recorded in {run_config_path(args.masks)} (hash {config_hash(recorded)}), "
                "not the one given by --config/--set",
                file=sys.stderr,
            )
        return recorded
    if not given:
        raise CommandError(
            f"{run_config_path(args.masks)} not found (no build-masks run, or one of an older version): "
            "pass the --config and --set build-masks was given"
        )
    cfg = config_from_args(args)
    try:
        ran = read_summary(args.masks).get("info", {}).get("config_hash")
    except (FileNotFoundError, ValueError):
        ran = None
    if ran is not None and ran != config_hash(cfg):
        raise CommandError(
            f"--config/--set give config hash {config_hash(cfg)}, the run in {args.masks} used {ran} "
            "(summary.json): pass the run's config"
        )
    return cfg


def run(args: argparse.Namespace) -> int:
    """Fuse the cloud; exit code 0 (bad input: CommandError, exit code 2)."""
    if len(args.sequences) != 1:
        raise CommandError(f"one sequence per cloud, got {len(args.sequences)}: {' '.join(args.sequences)}")
    try:
        options = cloud_options_from_args(args)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    cfg = run_config(args)
    device = resolve_device(args.device)
    (reader,) = open_sequences(args.dataset, args.sequences, cfg.data)
    with hold_out_lock(args.masks):
        try:
            frames = cloud_frames(args.masks, reader.name, args.frames, args.every)
            depth = StaticDepth(args.dataset, reader, frames, cfg, args.masks, device)
            if depth.missing:
                print(
                    f"D_t^S of {depth.missing} of {len(frames)} frames is not in the cache: computing it",
                    file=sys.stderr,
                )
            with Progress("pointcloud", len(frames)) as bar:
                result = fuse_sequence(
                    reader, frames, depth, args.masks, options, args.out, lambda done, _: bar.update(done)
                )
        except (CloudError, StaticDepthError) as exc:
            raise CommandError(str(exc)) from None
        if args.preview is not None:
            write_preview(args.preview, render_preview(read_ply(args.out), result.poses))
        cloud_json = write_record(args.masks, result, options, args.out, args.preview, config_hash(cfg))
        report = write_report(args.masks)
        record_written(args.masks, "pointcloud", [cloud_json, args.out, report])
    print(format_result(result, args.out, args.preview, report))
    return 0


def format_result(result: CloudResult, ply: Path, preview, report: Path) -> str:
    """The lines ``datagen pointcloud`` prints."""
    per_frame = result.seconds / max(len(result.frames), 1)
    voxel = f" (of {result.offered} kept, one per voxel)" if result.offered != result.points else ""
    lines = [
        f"cloud         {result.points} points{voxel} in {ply}",
        f"frames        {len(result.frames)} keyframes of sequence {result.sequence} "
        f"({result.frames[0]}-{result.frames[-1]}); "
        f"D_t^S {result.depth.cached} cached, {result.depth.computed} computed",
        f"seconds       {result.seconds:.1f} ({per_frame:.2f} per frame)",
    ]
    if preview is not None:
        lines.append(f"preview       {preview}")
    lines.append(f"report        {report}")
    return "\n".join(lines)
