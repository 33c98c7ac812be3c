"""``datagen pointcloud``: the static point cloud of a ``build-masks`` run, moving objects removed (docs/pointcloud.md).

The run's config is the one recorded in OUT (``run-config.yaml``), so the
stage cache is found wherever ``workflow.work_dir`` put it; ``--config`` and
``--set`` are needed only for a folder without that record and must then
give the run's config hash. The command holds OUT's lock, writes the PLY
atomically, records what it wrote in ``OUT/pointcloud.json`` and refreshes
``OUT/report.html`` so that the report shows the preview. It fuses only the
masks OUT's record lists as written by the run's config (other files in
``mvobj_mask/`` are named and left out), and refuses an ``--out`` or
``--preview`` over one of OUT's own files (exit code 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from base import CommandError, Progress, config_hash
from datagen.cli.build_masks import DEVICES, resolve_device
from datagen.cli.common import add_config_options, add_dataset_options, config_from_args
from datagen.cloud.run_frames import CloudError, RunFrames, cloud_frames
from datagen.cloud.static_depth import StaticDepth, StaticDepthError
from datagen.config import PipelineConfig
from datagen.out.cloud_record import write_cloud_record
from datagen.out.lock import hold_out_lock
from datagen.out.mask_files import recorded_masks
from datagen.out.names import SUMMARY_NAME, run_config_path
from datagen.out.owned import check_output_path, describe_strays, stray_files
from datagen.out.record import OutputRecord, record_written
from datagen.out.run_config import recorded_config
from datagen.out.summary import read_summary
from datagen.readers import open_sequences
from datagen.report.writer import write_report
from monorec import add_cloud_options, cloud_lines, cloud_options_from_args, fuse_cloud, write_cloud_preview

CLOUD_STAGE = "pointcloud"  # the owner of what the command records in OUT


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
            f"({SUMMARY_NAME}): pass the run's config"
        )
    return cfg


def trusted_frames(args: argparse.Namespace, sequence: str, cfg: PipelineConfig) -> tuple[list[int], str]:
    """The frames whose masks OUT's record vouches for, and the config hash of the run that wrote them.

    The run is the last ``build-masks`` into OUT (the record's config hash;
    the given config's without a record). Also checks the output paths and
    names the stray files.

    Raises:
        CommandError: ``--out`` or ``--preview`` is one of OUT's own files, or a folder (exit code 2).
    """
    record = OutputRecord.load(args.masks)
    for option, path in (("--out", args.out), ("--preview", args.preview)):
        if path is not None:
            check_output_path(args.masks, path, option, record.files, own_stage=CLOUD_STAGE)
    strays = stray_files(args.masks, record.files)
    if strays:
        print(f"note: {describe_strays(strays)}", file=sys.stderr)
    run_hash = record.config_hash or config_hash(cfg)
    return list(recorded_masks(args.masks, sequence, record.files, run_hash)), run_hash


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
        trusted, run_hash = trusted_frames(args, reader.name, cfg)
        try:
            frames = cloud_frames(args.masks, reader.name, args.frames, args.every, only=trusted)
            depth = StaticDepth(args.dataset, reader, frames, cfg, args.masks, device)
            if depth.missing:
                print(
                    f"D_t^S of {depth.missing} of {len(frames)} frames is not in the cache: computing it",
                    file=sys.stderr,
                )
            source = RunFrames(reader, frames, depth, args.masks, options.keep_moving)
            with Progress("pointcloud", len(frames)) as bar, depth.session():
                result = fuse_cloud(source, args.out, options, bar.update)
        except (CloudError, StaticDepthError) as exc:
            raise CommandError(str(exc)) from None
        write_cloud_preview(result, args.out, args.preview)
        cloud_json = write_cloud_record(args.masks, result, depth.counts, options, args.out, args.preview, run_hash)
        report = write_report(args.masks)
        record_written(args.masks, CLOUD_STAGE, [cloud_json, args.out, report])
    print("\n".join(cloud_lines(result, args.out, args.preview, source, per_frame=True) + [f"report        {report}"]))
    return 0
