"""Decode every file a sequence's commands would read (``datagen check``), naming the first bad one.

Opening a sequence (:func:`datagen.readers.open_sequence`) reads headers
only: sizes and PIL modes of every left and right image, the metadata
files. That catches wrong sizes, grey or 4-channel images and missing
files in a second, but not a file whose pixel data is cut short or damaged.
:func:`decode_sequence` decodes everything the pipeline reads of the
sequence, fully:

- left and right images: RGB (or grey with ``data.convert_grey``), the
  sequence's size, every pixel decodable;
- depth PNGs (``sparse_depth_dir``, ``gt_depth_dir``, TUM RGB-D's ``depth.txt``):
  single-channel 16-bit (:mod:`datagen.readers.image_modes`), every pixel
  decodable, TUM RGB-D's of the colour images' size;
- instance PNGs, when ``instances.backend`` is ``files``: present for every
  frame, single-channel 16-bit at the source size.

The first problem is a :class:`~datagen.errors.DatasetError` naming the
file (and the frame), which the CLI turns into exit code 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from PIL import Image

from datagen.errors import DatasetError
from datagen.readers.depth_targets import check_depth_size, read_uint16_png
from datagen.readers.image_modes import DECODE_ERRORS, check_colour_mode
from datagen.readers.instances import instance_png_path, read_instance_png
from datagen.readers.sequence import SequenceReader


@dataclass(frozen=True)
class DecodedFiles:
    """How many files of each kind :func:`decode_sequence` decoded."""

    images: int = 0
    depth_pngs: int = 0
    instance_pngs: int = 0

    @property
    def total(self) -> int:
        """All files decoded."""
        return self.images + self.depth_pngs + self.instance_pngs


def files_to_decode(reader: SequenceReader, instance_dir: Optional[str] = None) -> int:
    """How many files :func:`decode_sequence` will decode (for a progress bar)."""
    src = reader.source
    n = len(src.left) + len(src.right) + len(src.sparse_depth) + len(src.gt_depth)
    return n + (len(reader.frame_ids) if instance_dir is not None else 0)


def decode_sequence(
    reader: SequenceReader,
    instance_dir: Optional[str] = None,
    advance: Optional[Callable[[], None]] = None,
) -> DecodedFiles:
    """Decode every image, depth PNG and (with ``instance_dir``) instance PNG of the sequence.

    Args:
        reader: the opened sequence (its headers are already checked).
        instance_dir: the instance PNG folder of each sequence
            (``instances.files.dir``) when the ``files`` backend reads them, else None.
        advance: called after each file (progress).

    Raises:
        DatasetError: the first file that fails to decode or breaks the
            layout's rules, naming it.
    """
    src = reader.source
    tick = advance or (lambda: None)
    images = depth = instances = 0
    for frame_id in reader.frame_ids:
        for path in [src.left[frame_id]] + ([src.right[frame_id]] if frame_id in src.right else []):
            decode_image(path, frame_id, src.source_hw, reader.convert_grey)
            images += 1
            tick()
        for table in (src.sparse_depth, src.gt_depth):
            if frame_id in table:
                values = read_uint16_png(table[frame_id])
                if table is src.gt_depth and src.gt_depth_units is not None:  # registered depth: the images' size
                    check_depth_size(values.shape, src.source_hw, table[frame_id])
                depth += 1
                tick()
        if instance_dir is not None:
            read_instance_png(instance_png_path(src.root, instance_dir, frame_id), src.source_hw)
            instances += 1
            tick()
    return DecodedFiles(images, depth, instances)


def decode_image(path: Path, frame_id: int, source_hw: tuple[int, int], convert_grey: bool) -> None:
    """Decode one colour image fully; raise naming it when it is damaged, grey, or of another size."""
    try:
        with Image.open(path) as img:
            check_colour_mode(img.mode, path, frame_id, convert_grey)
            if (img.height, img.width) != tuple(source_hw):
                raise DatasetError(
                    f"image of frame {frame_id} is {img.width}x{img.height}, the sequence's images are "
                    f"{source_hw[1]}x{source_hw[0]}",
                    path,
                )
            img.load()
    except DECODE_ERRORS as exc:
        raise DatasetError(f"cannot decode image of frame {frame_id}: {exc}", path) from None
