"""Instances stage, ``files`` backend: precomputed KITTI-MOTS style instance PNGs.

A label is ``class_id * 1000 + instance_id`` (0 = background). Labels whose
class id is not in the class map are ignored; that covers KITTI-MOTS's
"ignore" value 10000 (class 10) and any class the user does not list. The
reading edge is :mod:`datagen.readers.instances`; :func:`decode_instances` is
the pure stage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Optional, Union

import numpy as np

from datagen.config import InstancesConfig
from datagen.readers.crop_resize import CropBox
from datagen.readers.instances import (
    check_instance_pngs,
    instance_png_path,
    missing_instance_pngs,
    read_instance_labels,
)
from datagen.readers.sequence import SequenceReader
from datagen.stages.types import Instances

CLASS_DIVISOR = 1000  # KITTI-MOTS: value = class_id * 1000 + instance_id
BACKGROUND = 0
FILE_SCORE = 1.0  # precomputed masks carry no detection score
BINCOUNT_LIMIT = 1 << 16  # labels of a 16-bit PNG


def decode_instances(labels: np.ndarray, class_map: Mapping[int, str], min_pixels: int = 1) -> Instances:
    """Split a label image into instances.

    Args:
        labels: (H, W) integer labels ``class_id * 1000 + instance_id`` at the
            target size.
        class_map: class id -> class name; other class ids are ignored.
        min_pixels: instances with fewer pixels are dropped.

    Returns:
        :class:`Instances` ordered by label value; ``ids`` are the label values,
        scores 1.0.
    """
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels must be a (H, W) integer array, got {labels.shape} {labels.dtype}")
    if min_pixels < 1:
        raise ValueError(f"min_pixels must be >= 1, got {min_pixels}")
    h, w = labels.shape
    values, counts = _label_counts(labels)
    classes = values // CLASS_DIVISOR
    keep = (values != BACKGROUND) & np.isin(classes, list(class_map)) & (counts >= min_pixels)
    kept = values[keep]
    if kept.size == 0:
        return Instances.empty(h, w)
    masks = labels[None] == kept[:, None, None]
    return Instances(
        masks=masks,
        classes=tuple(class_map[int(c)] for c in classes[keep]),
        scores=np.full(kept.size, FILE_SCORE, dtype=np.float32),
        ids=kept.astype(np.int64),
    )


def _label_counts(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values of ``labels``, ascending, and their pixel counts.

    Labels of 16-bit PNGs (below 65536) are counted with ``np.bincount``,
    ten times faster than the sort of ``np.unique``; same result.
    """
    if labels.size and labels.min() >= 0 and labels.max() < BINCOUNT_LIMIT:
        counts = np.bincount(labels.ravel())
        values = np.flatnonzero(counts)
        return values, counts[values]
    return np.unique(labels, return_counts=True)


class FileInstances:
    """The ``files`` backend for one sequence: frame id -> :class:`Instances`.

    Args:
        sequence_root: the sequence folder (``sequences/<seq>``).
        crop_box: the reader's crop box.
        target_hw: (H, W) target size.
        source_hw: (H_src, W_src) of the source images (the PNGs must match),
            or None for no check.
        folder: ``instances.files.dir``.
        class_map: ``instances.files.class_map``.
        min_pixels: ``instances.min_pixels``.
    """

    def __init__(
        self,
        sequence_root: Union[str, Path],
        crop_box: CropBox,
        target_hw: tuple[int, int],
        source_hw: Optional[tuple[int, int]],
        *,
        folder: str,
        class_map: Mapping[int, str],
        min_pixels: int = 1,
    ):
        if not class_map:
            raise ValueError("instances.files.class_map is empty: no class would be kept")
        self.sequence_root = Path(sequence_root)
        self.crop_box = crop_box
        self.target_hw = tuple(target_hw)
        self.source_hw = tuple(source_hw) if source_hw is not None else None
        self.folder = folder
        self.class_map = dict(class_map)
        self.min_pixels = int(min_pixels)

    @classmethod
    def from_reader(cls, reader: SequenceReader, instances: InstancesConfig) -> "FileInstances":
        """Build for a sequence reader from the ``instances`` config section."""
        return cls(
            reader.source.root,
            reader.crop_box,
            reader.target_hw,
            reader.source.source_hw,
            folder=instances.files.dir,
            class_map=instances.files.class_map,
            min_pixels=instances.min_pixels,
        )

    def path(self, frame_id: int) -> Path:
        """The PNG of ``frame_id``."""
        return instance_png_path(self.sequence_root, self.folder, frame_id)

    def missing_frames(self, frame_ids: Iterable[int]) -> list[int]:
        """The frames among ``frame_ids`` without a PNG (check before any work)."""
        return missing_instance_pngs(self.sequence_root, self.folder, frame_ids)

    def check(self, frame_ids: Iterable[int]) -> None:
        """Raise :class:`~datagen.errors.DatasetError` naming the first missing PNG."""
        check_instance_pngs(self.sequence_root, self.folder, frame_ids)

    def __call__(self, frame_id: int) -> Instances:
        """Instances of ``frame_id`` at the target size.

        Raises:
            DatasetError: the PNG is missing or bad (the message names it).
        """
        labels = read_instance_labels(self.path(frame_id), self.crop_box, self.target_hw, self.source_hw)
        return decode_instances(labels, self.class_map, self.min_pixels)
