"""The mask files of OUT: ``mvobj_mask/<frame>.npy``, ``mvobj_ignore/<frame>.npy`` and ``index_mask.json``.

Paths are :mod:`datagen.out.names`'. Every file is written atomically
(:func:`base.files.write_bytes_atomic`): a final name never holds a partial
file. Bytes are deterministic: ``np.save`` of a bool array, the index mask's
keys sorted by frame id.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

from base import write_bytes_atomic
from datagen.out.json_text import read_json
from datagen.out.record import WRITTEN
from datagen.out.names import PathLike, frame_file_name, ignore_path, index_mask_path, mask_dir, mask_path

# ------------------------------------------------------------------ masks


def write_mask(
    out: PathLike, sequence: str, frame_id: int, mask: np.ndarray, target_hw: Optional[tuple[int, int]] = None
) -> Path:
    """Write the aux mask of a frame as an (H, W) bool ``.npy`` (see :func:`mask_bytes`)."""
    return write_bytes_atomic(mask_path(out, sequence, frame_id), mask_bytes(mask, target_hw))


def mask_bytes(mask: np.ndarray, target_hw: Optional[tuple[int, int]] = None) -> bytes:
    """The ``.npy`` bytes of an aux mask (``OUT/sequences/<seq>/mvobj_mask/<frame:06d>.npy``).

    Args:
        mask: (H, W) bool (or 0/1 integers), the union of accepted instances.
        target_hw: when given, the mask must have this shape.
    """
    return _bool_map_bytes(mask, target_hw)


def write_ignore(
    out: PathLike, sequence: str, frame_id: int, ignore: np.ndarray, target_hw: Optional[tuple[int, int]] = None
) -> Path:
    """Write the ignore mask of a frame (``mvobj_ignore``) as an (H, W) bool ``.npy`` (see :func:`ignore_bytes`)."""
    return write_bytes_atomic(ignore_path(out, sequence, frame_id), ignore_bytes(ignore, target_hw))


def ignore_bytes(ignore: np.ndarray, target_hw: Optional[tuple[int, int]] = None) -> bytes:
    """The ``.npy`` bytes of an ignore mask (``OUT/sequences/<seq>/mvobj_ignore/<frame:06d>.npy``).

    Args:
        ignore: (H, W) bool, the pixels of the frame's undecided instances that
            are not in its aux mask (:func:`datagen.stages.matching.undecided_pixels`).
        target_hw: when given, the mask must have this shape.
    """
    return _bool_map_bytes(ignore, target_hw)


def read_ignore(out: PathLike, sequence: str, frame_id: int) -> np.ndarray:
    """(H, W) bool ignore mask of a frame."""
    return load_mask_file(ignore_path(out, sequence, frame_id))


def _bool_map_bytes(mask: np.ndarray, target_hw: Optional[tuple[int, int]]) -> bytes:
    """``np.save`` bytes of an (H, W) bool map; 0/1 integers are accepted."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {mask.shape}")
    if target_hw is not None and mask.shape != tuple(target_hw):
        raise ValueError(f"mask is {mask.shape}, the target size is {tuple(target_hw)}")
    if mask.dtype != bool:
        if not np.issubdtype(mask.dtype, np.integer) or not np.isin(mask, (0, 1)).all():
            raise ValueError(f"mask must be bool or 0/1 integers, got {mask.dtype}")
        mask = mask.astype(bool)
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(mask), allow_pickle=False)
    return buf.getvalue()


def read_mask(out: PathLike, sequence: str, frame_id: int) -> np.ndarray:
    """(H, W) bool aux mask of a frame (0/1 files are accepted too)."""
    return load_mask_file(mask_path(out, sequence, frame_id))


def load_mask_file(path: PathLike) -> np.ndarray:
    """Read one ``mvobj_mask`` file as (H, W) bool; raises naming the file."""
    path = Path(path)
    try:
        mask = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: mask not found") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not a mask .npy file: {exc}") from None
    if mask.ndim != 2 or not (mask.dtype == bool or np.isin(mask, (0, 1)).all()):
        raise ValueError(f"{path}: expected an (H, W) bool or 0/1 mask, got {mask.shape} {mask.dtype}")
    return mask.astype(bool, copy=False)


def recorded_masks(out: PathLike, sequence: str, recorded: Mapping[str, Mapping], config_hash: str) -> dict[int, Path]:
    """Frame id -> mask file of the masks the record lists as written by the run of ``config_hash``.

    Args:
        out: the output folder.
        sequence: the sequence.
        recorded: OUT's record (name -> entry with ``state`` and ``config_hash``, :mod:`datagen.out.record`).
        config_hash: the run's config hash.
    """
    found = {}
    for frame_id, path in list_masks(out, sequence).items():
        entry = recorded.get(path.relative_to(Path(out)).as_posix())
        if entry is not None and entry.get("state") == WRITTEN and entry.get("config_hash") == config_hash:
            found[frame_id] = path
    return found


def list_masks(out: PathLike, sequence: str) -> dict[int, Path]:
    """Frame id -> mask file for every ``mvobj_mask/<frame>.npy`` of a sequence, by frame id."""
    folder = mask_dir(out, sequence)
    if not folder.is_dir():
        return {}
    found = {int(p.stem): p for p in folder.glob("*.npy") if p.stem.isdigit()}
    return dict(sorted(found.items()))


# ------------------------------------------------------------ index mask


def write_index_mask(out: PathLike, sequence: str, has_moving_object: Mapping[int, bool]) -> Path:
    """Write ``index_mask.json`` (see :func:`index_mask_bytes`)."""
    return write_bytes_atomic(index_mask_path(out, sequence), index_mask_bytes(has_moving_object))


def index_mask_bytes(has_moving_object: Mapping[int, bool]) -> bytes:
    """The bytes of ``OUT/sequences/<seq>/index_mask.json``: ``{"<frame id>": true/false}``, sorted by frame id.

    Args:
        has_moving_object: frame id -> whether its aux mask is non-empty, one
            entry per frame processed. Keys are written as ``str(int(frame_id))``
            (no zero padding), as the official loader looks them up.
    """
    entries = {}
    for frame_id in sorted(int(k) for k in has_moving_object):
        frame_file_name(frame_id, "")  # validates the id
        entries[str(frame_id)] = bool(has_moving_object[frame_id])
    # Not canonical_json: its sort_keys would order "10" before "9".
    return (json.dumps(entries, indent=1, allow_nan=False) + "\n").encode()


def read_index_mask(out: PathLike, sequence: str) -> dict[int, bool]:
    """Frame id -> has a moving object, from ``index_mask.json``."""
    path = index_mask_path(out, sequence)
    data = read_json(path, "index mask")
    if not isinstance(data, dict) or not all(k.isdigit() and isinstance(v, bool) for k, v in data.items()):
        raise ValueError(f'{path}: expected {{"<frame id>": true/false, ...}}')
    return {int(k): v for k, v in sorted(data.items(), key=lambda kv: int(kv[0]))}


def index_mask_from_masks(out: PathLike, sequence: str) -> dict[int, bool]:
    """Rebuild the index from the mask files (what the official preprocessing script does)."""
    return {frame_id: bool(load_mask_file(p).any()) for frame_id, p in list_masks(out, sequence).items()}
