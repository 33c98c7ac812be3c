"""The point-cloud options shared by ``datagen pointcloud`` and ``monorec pointcloud``."""

from __future__ import annotations

import argparse
from pathlib import Path

from base import parse_frames
from monorec.pointcloud import OFFICIAL_MAX_DEPTH, OFFICIAL_MIN_DEPTH, OFFICIAL_ROI, CloudOptions


def add_cloud_options(parser: argparse.ArgumentParser) -> None:
    """``--out``, ``--frames``, depth range, ROI, mask, voxel, ``--every`` and ``--preview``."""
    parser.add_argument("--out", type=Path, required=True, help="the cloud: a binary little-endian PLY")
    parser.add_argument(
        "--frames", type=parse_frames, default=None, metavar="FIRST:LAST", help="keyframes to fuse, both ends included"
    )
    parser.add_argument(
        "--min-depth",
        type=float,
        default=OFFICIAL_MIN_DEPTH,
        metavar="M",
        help="nearest depth kept, metres (default 3)",
    )
    parser.add_argument(
        "--max-depth",
        type=float,
        default=OFFICIAL_MAX_DEPTH,
        metavar="M",
        help="farthest depth kept, metres (default 20)",
    )
    parser.add_argument(
        "--roi",
        type=int,
        nargs=4,
        default=None,
        metavar=("TOP", "BOTTOM", "LEFT", "RIGHT"),
        help="pixels kept, bottom and right excluded, at the target size (default: rows %d-%d and columns %d-%d at "
        "256x512, scaled to the target size)" % OFFICIAL_ROI,
    )
    parser.add_argument("--keep-moving", action="store_true", help="keep the pixels of moving objects")
    parser.add_argument(
        "--mask-dilate", type=int, default=0, metavar="P", help="grow the moving-object mask by P pixels (default 0)"
    )
    parser.add_argument(
        "--voxel", type=float, default=None, metavar="M", help="keep one point per voxel of side M metres"
    )
    parser.add_argument("--every", type=int, default=1, metavar="N", help="fuse every N-th keyframe (default 1)")
    parser.add_argument(
        "--preview", type=Path, default=None, metavar="PNG", help="also render a top-down and a behind view"
    )


def cloud_options_from_args(args: argparse.Namespace, drop: float = 0.0, seed: int = 0) -> CloudOptions:
    """The :class:`CloudOptions` of the parsed flags.

    Raises:
        ValueError: inconsistent values, or ``--out``/``--preview`` naming a
            folder (the message says which).
    """
    for option, path, example in (("--out", args.out, "cloud.ply"), ("--preview", args.preview, "cloud.png")):
        if path is not None and Path(path).is_dir():  # checked before any work: the file is written at the end
            raise ValueError(f"{option} {path} is a folder: give the file to write, e.g. {Path(path) / example}")
    return CloudOptions(
        min_depth=args.min_depth,
        max_depth=args.max_depth,
        roi=tuple(args.roi) if args.roi is not None else None,
        mask_dilate=args.mask_dilate,
        keep_moving=args.keep_moving,
        voxel=args.voxel,
        drop=drop,
        seed=seed,
    )
