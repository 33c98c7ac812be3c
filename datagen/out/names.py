"""Every name under OUT, the ``build-masks`` output folder (layout version 1), and the path of each file.

```
OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy   (H, W) bool aux mask, target size          datagen.out.mask_files
OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy (H, W) bool undecided pixels (export.ignore_mask)
OUT/sequences/<seq>/index_mask.json              {"168": true, ...}, one key per frame processed
OUT/sequences/<seq>/aux/<frame:06d>.json         every instance and its decision            datagen.out.aux_files
OUT/sequences/<seq>/aux/<frame:06d>.png          preview grid
OUT/summary.json                                 run summary                                 datagen.out.summary
OUT/record.json                                  every file written into OUT                 datagen.out.record
OUT/run-report.json                              the engine's run report (build-masks names it)  datagen.out.report_files
OUT/run-config.yaml                              the run's resolved config                   datagen.out.run_config
OUT/report.html                                  the run report page                         datagen.out.report_files
OUT/pointcloud.json                              what the last datagen pointcloud wrote      datagen.out.cloud_record
OUT/evaluation.json                              the figures of datagen report --gt          datagen.out.evaluation_file
OUT/.lock                                        held by the command writing into OUT        datagen.out.lock
OUT/.work/                                       the stage cache (unless workflow.work_dir is set)
```

The first two are exactly what the official MonoRec loader
(``return_mvobj_mask``, ``use_index_mask=("index_mask",)``) and its
``preprocess_kitti_mvobj_index_mask.py`` read; docs/mask-layout.md says how.
``.lock`` and ``.work`` are the engine's names (its folder lock,
:func:`workflows.folder_lock`, and its default stage cache): ``.lock`` is
spelled here too so that OUT's layout is in one place
(tests/datagen/out/test_lock.py checks that the two agree), and ``.work`` as
well (tests/datagen/out/test_owned.py checks it).

This module is the only place these names are spelled (tests/test_architecture.py
checks); everything else asks it for a path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

LAYOUT_VERSION = 1
SEQUENCES_DIR = "sequences"
MASK_DIR = "mvobj_mask"  # the official loader's folder name
IGNORE_DIR = "mvobj_ignore"  # pixels of undecided instances (export.ignore_mask), beside MASK_DIR
INDEX_MASK_NAME = "index_mask"  # use_index_mask=("index_mask",) reads index_mask.json
INDEX_MASK_FILE = f"{INDEX_MASK_NAME}.json"
AUX_DIR = "aux"
SUMMARY_NAME = "summary.json"
RECORD_NAME = "record.json"
RUN_REPORT_NAME = "run-report.json"
RUN_CONFIG_NAME = "run-config.yaml"
REPORT_PAGE_NAME = "report.html"
CLOUD_RECORD_NAME = "pointcloud.json"
EVALUATION_NAME = "evaluation.json"
LOCK_NAME = ".lock"  # workflows.folder_lock's file name
WORK_DIR_NAME = ".work"  # the engine's default stage cache, workflows.cache.DEFAULT_WORK_DIR

PathLike = Union[str, Path]


# ------------------------------------------------------------- per sequence


def sequence_dir(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>``."""
    if not sequence or sequence in (".", "..") or "/" in sequence or "\\" in sequence:
        raise ValueError(f"not a valid sequence name: {sequence!r}")
    return Path(out) / SEQUENCES_DIR / sequence


def sequences_dir(out: PathLike) -> Path:
    """``OUT/sequences``."""
    return Path(out) / SEQUENCES_DIR


def frame_file_name(frame_id: int, suffix: str) -> str:
    """``<frame:06d><suffix>``; the frame id must be a non-negative integer."""
    if isinstance(frame_id, bool) or int(frame_id) != frame_id or frame_id < 0:
        raise ValueError(f"frame id must be a non-negative integer, got {frame_id!r}")
    return f"{int(frame_id):06d}{suffix}"


def mask_dir(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>/mvobj_mask``."""
    return sequence_dir(out, sequence) / MASK_DIR


def aux_dir(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>/aux``."""
    return sequence_dir(out, sequence) / AUX_DIR


def mask_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy``."""
    return mask_dir(out, sequence) / frame_file_name(frame_id, ".npy")


def ignore_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy``: (H, W) bool, the pixels of undecided instances."""
    return sequence_dir(out, sequence) / IGNORE_DIR / frame_file_name(frame_id, ".npy")


def index_mask_path(out: PathLike, sequence: str) -> Path:
    """``OUT/sequences/<seq>/index_mask.json``."""
    return sequence_dir(out, sequence) / INDEX_MASK_FILE


def aux_json_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/aux/<frame:06d>.json``."""
    return aux_dir(out, sequence) / frame_file_name(frame_id, ".json")


def preview_path(out: PathLike, sequence: str, frame_id: int) -> Path:
    """``OUT/sequences/<seq>/aux/<frame:06d>.png``."""
    return aux_dir(out, sequence) / frame_file_name(frame_id, ".png")


# -------------------------------------------------------------- of the run


def summary_path(out: PathLike) -> Path:
    """``OUT/summary.json``."""
    return Path(out) / SUMMARY_NAME


def record_path(out: PathLike) -> Path:
    """``OUT/record.json``."""
    return Path(out) / RECORD_NAME


def run_report_path(out: PathLike) -> Path:
    """``OUT/run-report.json`` (the engine writes it where ``build-masks`` tells it to)."""
    return Path(out) / RUN_REPORT_NAME


def run_config_path(out: PathLike) -> Path:
    """``OUT/run-config.yaml``."""
    return Path(out) / RUN_CONFIG_NAME


def report_page_path(out: PathLike) -> Path:
    """``OUT/report.html``."""
    return Path(out) / REPORT_PAGE_NAME


def cloud_record_path(out: PathLike) -> Path:
    """``OUT/pointcloud.json``."""
    return Path(out) / CLOUD_RECORD_NAME


def evaluation_path(out: PathLike) -> Path:
    """``OUT/evaluation.json``."""
    return Path(out) / EVALUATION_NAME


def lock_path(out: PathLike) -> Path:
    """``OUT/.lock``."""
    return Path(out) / LOCK_NAME


def work_dir_path(out: PathLike) -> Path:
    """``OUT/.work``: the stage cache when ``workflow.work_dir`` is not set."""
    return Path(out) / WORK_DIR_NAME
