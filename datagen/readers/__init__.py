"""Dataset readers: KITTI Odometry, the custom layout, TUM RGB-D and TUM-Mono VO, all to :class:`Frame`.

Use :func:`open_sequences` at the edge of a command: it checks every
sequence's metadata before any work starts, so a bad dataset stops the
command with a :class:`~datagen.errors.DatasetError` and nothing written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from datagen.config import DataConfig
from datagen.errors import DatasetError
from datagen.readers.custom import find_custom_sequence
from datagen.readers.kitti import find_kitti_sequence
from datagen.readers.names import check_sequence_name
from datagen.readers.sequence import Frame, SequenceInfo, SequenceReader, SequenceSource
from datagen.readers.tum_mono import find_tum_mono_sequence
from datagen.readers.tum_rgbd import find_tum_rgbd_sequence

__all__ = [
    "Frame",
    "SequenceInfo",
    "SequenceReader",
    "SequenceSource",
    "check_sequence_name",
    "open_sequence",
    "open_sequences",
]

# data.layout -> the function that finds and checks one sequence's files.
LAYOUTS = {
    "kitti": find_kitti_sequence,
    "custom": find_custom_sequence,
    "tum-rgbd": find_tum_rgbd_sequence,
    "tum-mono": find_tum_mono_sequence,
}


def open_sequence(root: Path, name: str, data: DataConfig) -> SequenceReader:
    """Check one sequence's files and return its reader.

    Raises:
        DatasetError: ``name`` is not a plain name (:func:`check_sequence_name`,
            before any file is read), or the sequence's files are bad.
    """
    name = check_sequence_name(name)
    root = Path(root)
    if not root.is_dir():
        raise DatasetError("dataset folder not found", root)
    source = LAYOUTS[data.layout](root, name, data)
    return SequenceReader(source, data.target_size, data.dvso_baseline_constant, data.convert_grey)


def open_sequences(root: Path, names: Sequence[str], data: DataConfig) -> list[SequenceReader]:
    """Check all sequences (every name first, then each one's files) and return their readers."""
    if not names:
        raise DatasetError("no sequences requested", root)
    for name in names:
        check_sequence_name(name)
    return [open_sequence(root, name, data) for name in names]
