"""The auxiliary masks a shard build reads, in the official MonoRec layout.

```
MASKS/sequences/<seq>/mvobj_mask/<frame:06d>.npy   (H, W) bool or 0/1, target size
MASKS/sequences/<seq>/index_mask.json             {"169": true, ...}: frame has a moving object
MASKS/sequences/<seq>/mvobj_ignore/<frame:06d>.npy (H, W) bool, optional (export.ignore_mask): undecided pixels
```
Paths and file parsing are :mod:`datagen.out`'s (the writer of this
layout); here its errors become :class:`~datagen.errors.DatasetError` naming
the file, and masks are checked against the target size.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Optional

import numpy as np

from datagen.errors import DatasetError
from datagen.out import mask_files, names


def check_masks_exist(root: Path, frames: Iterable[tuple[str, int]]) -> None:
    """Raise naming the first missing mask file of ``(sequence, frame_id)`` pairs."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError("mask folder not found (run `datagen build-masks` first, or pass --no-masks)", root)
    for sequence, frame_id in frames:
        path = names.mask_path(root, sequence, frame_id)
        if not path.is_file():
            raise DatasetError(
                f"no auxiliary mask for frame {frame_id} of sequence {sequence} "
                "(run `datagen build-masks` for these frames, or pass --no-masks)",
                path,
            )


def read_sample_mask(
    root: Path, sequence: str, frame_id: int, target_hw: tuple[int, int], ignore: bool = False
) -> np.ndarray:
    """One frame's ``mvobj_mask`` (or, with ``ignore``, its ``mvobj_ignore``) as (H, W) uint8 0/1.

    Raises:
        DatasetError: a missing or unreadable file, non-binary values or a
            shape other than ``target_hw``, naming the file.
    """
    path = (names.ignore_path if ignore else names.mask_path)(root, sequence, frame_id)
    try:
        mask = mask_files.load_mask_file(path)
    except (OSError, ValueError) as exc:
        raise DatasetError(str(exc)) from None  # mask_files' message starts with the path
    if mask.shape != tuple(target_hw):
        what = "ignore mask" if ignore else "mask"
        raise DatasetError(f"{what} has shape {mask.shape}, the target size is {tuple(target_hw)}", path)
    return mask.astype(np.uint8)


def has_ignore_masks(root: Path, frames: Iterable[tuple[str, int]]) -> bool:
    """Whether the shards carry ``mvobj_ignore``: True when every frame has its ignore file.

    Raises:
        DatasetError: some frames have one and others not (naming the first
            missing file): masks of one build come from one ``build-masks`` config.
    """
    frames = list(frames)
    present = [names.ignore_path(root, s, f).is_file() for s, f in frames]
    if not any(present):
        return False
    if not all(present):
        s, f = frames[present.index(False)]
        raise DatasetError(
            f"no ignore mask for frame {f} of sequence {s} while other frames have one "
            "(rebuild the masks of every sequence with the same export.ignore_mask)",
            names.ignore_path(root, s, f),
        )
    return True


def read_index_mask_or_none(root: Path, sequence: str) -> Optional[dict[int, bool]]:
    """Frame id -> has-a-moving-object from ``index_mask.json``; None when the file is absent."""
    if not names.index_mask_path(root, sequence).is_file():
        return None
    try:
        return mask_files.read_index_mask(root, sequence)
    except (OSError, ValueError) as exc:
        raise DatasetError(str(exc)) from None
