"""The auxiliary masks a shard build reads, in the official MonoRec layout.

```
MASKS/sequences/<seq>/mvobj_mask/<frame:06d>.npy   (H, W) bool or 0/1, target size
MASKS/sequences/<seq>/index_mask.json             {"169": true, ...}: frame has a moving object
MASKS/sequences/<seq>/mvobj_ignore/<frame:06d>.npy (H, W) bool, optional (export.ignore_mask): undecided pixels
```
Paths and file parsing are :mod:`datagen.out`'s (the writer of this
layout); here its errors become :class:`~datagen.errors.DatasetError` naming
the file, and masks are checked against the target size.

MASKS is a ``build-masks`` output folder, checked against its record
(``record.json``) before anything is written: every mask a build packs
(and its ignore mask, and the sequence's ``index_mask.json`` when there is
one) must be in the record as ``written``, with the bytes the record says,
and all of them under one config hash (runs of one config over disjoint
``--frames`` ranges are fine). A build-masks run killed while it rewrote
the folder, or runs of two configs, are refused naming the frames
(:func:`check_recorded`). The build holds the folder's shared lock
(:func:`reading_masks`) from the plan to the manifest, so no build-masks
writes into it meanwhile.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence

import numpy as np

from base import sha256_file
from datagen.errors import DatasetError
from datagen.out import mask_files, names
from datagen.out.lock import hold_out_lock
from datagen.out.record import WRITTEN, OutputRecord, relative_name

REBUILD_HINT = "rerun `datagen build-masks` into it with one config (or pass --no-masks)"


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


@contextlib.contextmanager
def reading_masks(root: Optional[Path]) -> Iterator[None]:
    """Hold the mask folder's shared lock for the block (nothing without masks, or when the folder is missing).

    Raises:
        datagen.out.lock.OutputFolderBusy: a build-masks holds the folder (exit code 2).
    """
    if root is None or not Path(root).is_dir():  # the plan says what is missing; nothing is created here
        yield
        return
    with hold_out_lock(Path(root), shared=True):
        yield


def check_recorded(root: Path, frames: Sequence[tuple[str, int]], ignore: bool) -> None:
    """Every mask of ``(sequence, frame_id)`` (and ignore mask, and index) is what the folder's record vouches for.

    Raises:
        DatasetError: no usable record, files the record does not list as
            written with these bytes (naming the frames and why), or masks
            of more than one config hash.
    """
    root = Path(root)
    record = OutputRecord.load(root)
    if record.problem or not record.files:
        why = record.problem or f"no {names.RECORD_NAME}: not a build-masks output folder (or of an older version)"
        raise DatasetError(f"the masks cannot be checked ({why}); {REBUILD_HINT}", root)
    problems: dict[str, list[tuple[str, int]]] = {}
    configs: dict[str, list[tuple[str, int]]] = {}
    for sequence, frame_id in frames:
        paths = [names.mask_path(root, sequence, frame_id)]
        if ignore:
            paths.append(names.ignore_path(root, sequence, frame_id))
        for path in paths:
            why, config = _why_untrusted(record, path)
            if why is None:
                configs.setdefault(config, []).append((sequence, frame_id))
            else:
                problems.setdefault(f"{path.parent.name}/: {why}", []).append((sequence, frame_id))
    for sequence in sorted({s for s, _ in frames}):
        path = names.index_mask_path(root, sequence)
        why, config = _why_untrusted(record, path) if path.is_file() else (None, None)
        if why is not None:
            problems.setdefault(f"{names.INDEX_MASK_FILE}: {why}", []).append((sequence, -1))
        elif config is not None:
            configs.setdefault(config, [])
    if problems:
        listed = "; ".join(f"{_frames_text(keys)}: {why}" for why, keys in problems.items())
        raise DatasetError(f"masks OUT's record does not vouch for ({listed}); {REBUILD_HINT}", root)
    if len(configs) > 1:
        listed = "; ".join(f"config {h}: {_frames_text(keys) or 'the index'}" for h, keys in sorted(configs.items()))
        raise DatasetError(f"the masks come from {len(configs)} build-masks configs ({listed}); {REBUILD_HINT}", root)


def _why_untrusted(record: OutputRecord, path: Path) -> tuple[Optional[str], Optional[str]]:
    """``(why not, None)`` when the record does not vouch for ``path``'s bytes, else ``(None, its config hash)``."""
    entry = record.files.get(relative_name(record.out, path))
    if entry is None:
        return "not in OUT's record (a file build-masks did not write)", None
    if entry["state"] != WRITTEN:
        what = {"rewriting": "a build-masks run stopped while rewriting them", "partial": "a neighbour failed"}
        return f"{entry['state']} in OUT's record ({what.get(entry['state'], 'not complete')})", None
    try:
        if path.stat().st_size != entry["size"] or sha256_file(path) != entry["sha256"]:
            return "other bytes than OUT's record says (changed after build-masks wrote them)", None
    except FileNotFoundError:
        return "missing", None
    return None, entry["config_hash"]


def _frames_text(keys: Sequence[tuple[str, int]]) -> str:
    """``sequence 00 frames 1-4, 7; sequence 01 index``: frame ids as ranges, per sequence."""
    parts = []
    for sequence in sorted({s for s, _ in keys}):
        ids = sorted({f for s, f in keys if s == sequence and f >= 0})
        if not ids:
            parts.append(f"sequence {sequence}")
            continue
        runs, start, prev = [], ids[0], ids[0]
        for frame_id in ids[1:] + [None]:
            if frame_id is None or frame_id != prev + 1:
                runs.append(str(start) if start == prev else f"{start}-{prev}")
                start = frame_id
            prev = frame_id
        parts.append(f"sequence {sequence} frame{'s' if len(ids) > 1 else ''} {', '.join(runs)}")
    return "; ".join(parts)
