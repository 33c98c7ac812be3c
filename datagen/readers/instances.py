"""Reading KITTI-MOTS style instance PNGs (the edge of the ``files`` instances backend).

Each frame has ``sequences/<seq>/<instances.files.dir>/<frame:06d>.png``: a
single-channel 16-bit PNG at the resolution of the source images whose value
is ``class_id * 1000 + instance_id`` (0 = background; KITTI-MOTS marks ignored
regions with 10000). It is cropped and nearest-resized exactly like the images
(:func:`~datagen.readers.crop_resize.crop_resize_labels` with the reader's
crop box), so labels stay labels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Optional, Union

import numpy as np
from PIL import Image

from datagen.errors import DatasetError
from datagen.readers.crop_resize import CropBox, crop_resize_labels
from datagen.readers.image_modes import DECODE_ERRORS, SIXTEEN_BIT_MODES

# PIL modes of single-channel images wide enough for class_id*1000 + id
# (16-bit PNGs open as I;16*, older Pillow versions give I).
INTEGER_MODES = SIXTEEN_BIT_MODES


def instance_png_path(sequence_root: Union[str, Path], folder: str, frame_id: int) -> Path:
    """``<sequence_root>/<folder>/<frame:06d>.png``."""
    return Path(sequence_root) / folder / f"{int(frame_id):06d}.png"


def missing_instance_pngs(sequence_root: Union[str, Path], folder: str, frame_ids: Iterable[int]) -> list[int]:
    """The frame ids among ``frame_ids`` that have no instance PNG, sorted.

    A command calls this before any work starts and refuses to run when it is
    not empty.
    """
    return sorted(int(i) for i in frame_ids if not instance_png_path(sequence_root, folder, i).is_file())


def check_instance_pngs(sequence_root: Union[str, Path], folder: str, frame_ids: Iterable[int]) -> None:
    """Raise a :class:`DatasetError` naming the first missing PNG (and how many lack one)."""
    missing = missing_instance_pngs(sequence_root, folder, frame_ids)
    if missing:
        shown = ", ".join(str(m) for m in missing[:5]) + (" ..." if len(missing) > 5 else "")
        raise DatasetError(
            f"instance PNG missing for {len(missing)} frame(s): {shown} (instances.backend is 'files'; "
            f"each frame needs {folder}/<frame:06d>.png, value class_id*1000 + instance_id)",
            instance_png_path(sequence_root, folder, missing[0]),
        )


def read_instance_png(path: Union[str, Path], source_hw: Optional[tuple[int, int]] = None) -> np.ndarray:
    """Read an instance PNG at its own resolution.

    Args:
        path: the PNG.
        source_hw: (H_src, W_src) the PNG must have (the source images' size),
            or None for no check.

    Returns:
        (H_src, W_src) int64 labels ``class_id * 1000 + instance_id``.

    Raises:
        DatasetError: missing, undecodable, not single-channel integer, or of
            the wrong size; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError("instance PNG not found", path)
    try:
        with Image.open(path) as img:
            if img.mode not in INTEGER_MODES:
                # An 8-bit or colour image cannot hold class_id*1000 + id: refuse
                # it rather than read every pixel as an unknown class.
                raise DatasetError(
                    f"instance PNG has mode {img.mode}; expected a single-channel 16-bit image "
                    "(value class_id*1000 + instance_id)",
                    path,
                )
            labels = np.asarray(img).astype(np.int64)
    except DatasetError:
        raise
    except DECODE_ERRORS as exc:
        raise DatasetError(f"cannot decode instance PNG: {exc}", path) from None
    if labels.ndim != 2:
        raise DatasetError(f"instance PNG has shape {labels.shape}, expected one channel", path)
    if source_hw is not None and labels.shape != tuple(source_hw):
        raise DatasetError(
            f"instance PNG is {labels.shape[1]}x{labels.shape[0]}, the sequence's images are "
            f"{source_hw[1]}x{source_hw[0]} (instance PNGs are at the source resolution)",
            path,
        )
    if labels.min() < 0:
        raise DatasetError("instance PNG has negative values", path)
    return labels


def read_instance_labels(
    path: Union[str, Path],
    box: CropBox,
    target_hw: tuple[int, int],
    source_hw: Optional[tuple[int, int]] = None,
) -> np.ndarray:
    """Read an instance PNG and crop/resize it like the images.

    Args:
        path: the PNG.
        box: the reader's crop box (``SequenceReader.crop_box``).
        target_hw: (H, W) target size.
        source_hw: expected PNG size (H_src, W_src), or None for no check.

    Returns:
        (H, W) int64 labels at the target size (nearest neighbour: every value
        is one of the PNG's values).
    """
    return crop_resize_labels(read_instance_png(path, source_hw), box, target_hw)
