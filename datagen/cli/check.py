"""``datagen check``: read every frame's metadata, decode every file the pipeline reads, summarise each sequence.

First every sequence is opened as the other commands open it (names,
metadata files, every image header: sizes and modes); then every file the
pipeline would read is decoded in full: left and right images (RGB, or
grey with ``data.convert_grey: true`` or a layout of grey images), depth
PNGs (16-bit) and, with ``instances.backend: files``, instance PNGs
(16-bit). The first problem is printed naming the file and the exit code is 2.
"""

from __future__ import annotations

import argparse

from base import Progress
from datagen.cli.common import add_config_options, add_dataset_options, config_from_args
from datagen.config import DataConfig
from datagen.readers import SequenceInfo, open_sequences
from datagen.readers.decode_check import DecodedFiles, decode_sequence, files_to_decode


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``check`` to the ``datagen`` parser."""
    p = sub.add_parser(
        "check",
        help="check that a dataset loads and summarise it",
        description="Read every frame's metadata (images, poses, calibration, depth), decode every image, depth "
        "PNG and instance PNG the pipeline reads (bit depth and channels against the layout), and print a "
        "summary per sequence, or the first problem found (exit code 2).",
    )
    add_dataset_options(p)
    add_config_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``check``: 0 when everything decodes, 2 naming the first bad file."""
    cfg = config_from_args(args)
    readers = open_sequences(args.dataset, args.sequences, cfg.data)
    instance_dir = cfg.instances.files.dir if cfg.instances.backend == "files" else None
    for reader in readers:
        bar = Progress(f"decode {reader.name}", files_to_decode(reader, instance_dir))
        try:
            decoded = decode_sequence(reader, instance_dir, bar.advance)
        finally:
            bar.close()
        print(format_info(reader.info, *depth_sources(cfg.data)))
        print(format_decoded(decoded, reader.convert_grey, reader.source.grey_images))
    print(f"ok: {len(readers)} sequence(s) load and every file decodes")
    return 0


def depth_sources(data: DataConfig) -> tuple[str, str]:
    """Where the layout's sparse and GT depth come from, for the summary: ``(sparse, gt)``."""
    if data.layout == "custom":
        return data.custom.sparse_depth_dir, data.custom.gt_depth_dir
    if data.layout == "tum-rgbd":
        rgbd = data.tum_rgbd
        return (
            "none in this layout",
            f"{rgbd.depth_list}, metres = value x {rgbd.depth_correction} / {rgbd.depth_factor}",
        )
    if data.layout == "tum-mono":
        return "none in this layout", "none in this layout"
    return data.sparse_depth_dir, data.gt_depth_dir


def format_decoded(decoded: DecodedFiles, convert_grey: bool, grey_layout: bool = False) -> str:
    """The ``decoded`` line of a sequence's summary (``grey_layout``: the layout's images are grey)."""
    if grey_layout:
        colour = "grey or RGB, grey repeated to 3 channels"
    elif convert_grey:
        colour = "RGB or grey (converted: data.convert_grey)"
    else:
        colour = "RGB"
    parts = [f"{decoded.images} images ({colour})", f"{decoded.depth_pngs} depth PNGs (16-bit)"]
    if decoded.instance_pngs:
        parts.append(f"{decoded.instance_pngs} instance PNGs (16-bit)")
    return f"  decoded       {', '.join(parts)}"


def format_info(info: SequenceInfo, sparse_dir: str, gt_dir: str) -> str:
    """The summary lines of one sequence."""
    ids = info.frame_ids
    k = info.intrinsics
    n = len(ids)
    if info.stereo:
        stereo = f"yes, baseline {info.baseline:.7f} m"
    else:
        stereo = "no: monocular dataset (no right images); build-masks needs stereo frames"
    lines = [
        f"sequence {info.name} ({info.layout} layout, {info.root})",
        f"  frames        {n} (ids {ids[0]} .. {ids[-1]})",
        f"  stereo        {stereo}",
        f"  source size   {info.source_hw[1]} x {info.source_hw[0]}  crop box {info.crop_box}",
        f"  target size   {info.target_hw[1]} x {info.target_hw[0]}",
        f"  intrinsics    fx {k[0, 0]:.4f}  fy {k[1, 1]:.4f}  cx {k[0, 2]:.4f}  cy {k[1, 2]:.4f}",
        f"  poses         {info.poses_path}  (path length {info.path_length_m:.2f} m over the frames found)",
        f"  sparse depth  {info.sparse_depth_frames} of {n} frames ({sparse_dir})",
        f"  GT depth      {info.gt_depth_frames} of {n} frames ({gt_dir})",
    ]
    return "\n".join(lines + [f"  note          {note}" for note in info.notes])
