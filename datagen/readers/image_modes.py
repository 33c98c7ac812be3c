"""What the layout allows in each image file: 3-channel colour images, single-channel 16-bit PNGs.

PIL reports an image's mode from its header (no pixel is decoded), so
these checks cost one file open: readers run them on every image while a
sequence is opened, ``datagen check`` on every file it decodes.

- Colour images (left, right) are 8-bit RGB (PIL mode ``RGB``). A grey
  image (mode ``L``) is refused naming its frame, unless
  ``data.convert_grey: true``, which repeats its channel three times.
- Depth PNGs (DVSO sparse depth, annotated LiDAR) and instance PNGs are
  single-channel 16-bit (PIL ``I;16``/``I;16B``/``I;16L``, or ``I`` from
  older Pillow versions). An 8-bit PNG cannot hold their encodings: a KITTI
  LiDAR PNG stores depth * 256, so 8-bit values would make every inverse
  depth 256 times too large.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from datagen.errors import DatasetError

# What PIL raises for a damaged file: OSError (truncated, bad zlib stream, not an image),
# SyntaxError (a broken PNG chunk), ValueError (bad header values).
DECODE_ERRORS = (OSError, SyntaxError, ValueError)
COLOUR_MODE = "RGB"
GREY_MODES = ("L",)
SIXTEEN_BIT_MODES = ("I;16", "I;16B", "I;16L", "I")
CHANNELS = {"1": 1, "L": 1, "P": 1, "I": 1, "F": 1, "LA": 2, "RGB": 3, "YCbCr": 3, "RGBA": 4, "CMYK": 4}


def check_colour_mode(mode: str, path: Path, frame_id: Optional[int], convert_grey: bool) -> None:
    """Raise unless an image of PIL ``mode`` may be read as a colour image.

    Args:
        mode: the image's PIL mode.
        path: the image (named in the message).
        frame_id: its frame (named in the message), or None.
        convert_grey: ``data.convert_grey``: grey images are accepted (and converted).

    Raises:
        DatasetError: grey without ``convert_grey``, or anything but RGB and grey.
    """
    if mode == COLOUR_MODE or (convert_grey and mode in GREY_MODES):
        return
    frame = f" of frame {frame_id}" if frame_id is not None else ""
    if mode in GREY_MODES:
        raise DatasetError(
            f"image{frame} is greyscale (mode {mode}, 1 channel); the layout needs 3-channel RGB images "
            "(set data.convert_grey: true to convert grey images)",
            path,
        )
    channels = CHANNELS.get(mode.split(";")[0])
    what = f"{channels} channel(s)" if channels else "an unsupported format"
    raise DatasetError(f"image{frame} has mode {mode} ({what}); the layout needs 8-bit 3-channel RGB images", path)


def check_sixteen_bit_mode(mode: str, path: Path, what: str) -> None:
    """Raise unless a PNG of PIL ``mode`` is single-channel 16-bit (depth and instance PNGs).

    Raises:
        DatasetError: naming the file, its mode and what the layout needs.
    """
    if mode in SIXTEEN_BIT_MODES:
        return
    detail = "8-bit" if mode in ("L", "P", "1") else f"mode {mode}"
    raise DatasetError(f"{what} is {detail} (PIL mode {mode}); the layout needs single-channel 16-bit PNGs", path)
