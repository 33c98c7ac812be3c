"""Bounds on what the commands accept as input, named once: a file or a size past them is refused up front.

Without them a mistaken input costs the machine instead of an error line:
``--config /dev/zero`` read until the kernel killed the process at 24 GB, and
``data.target_size=[100000, 200000]`` would allocate images of 20 G pixels.
"""

from __future__ import annotations

from typing import Optional, Sequence

MAX_CONFIG_BYTES = 1 << 20  # 1 MiB: config files are a few KiB; a larger "config" is the wrong file
MAX_IMAGE_SIDE = 8192  # pixels: each side of an image size the pipeline or the network works at
IMAGE_SIDE_MULTIPLE = 32  # the network halves an image five times (ResNet-18 encoder): sides divide by 2^5


def image_size_problem(size: Sequence[int]) -> Optional[str]:
    """Why ``size`` (H, W in pixels) is not an image size the project works at, or None when it is.

    Each side must be a positive multiple of :data:`IMAGE_SIDE_MULTIPLE` and
    at most :data:`MAX_IMAGE_SIDE`.
    """
    sides = list(size)
    if len(sides) != 2 or any(isinstance(s, bool) or not isinstance(s, int) for s in sides):
        return f"expected [H, W], two whole numbers of pixels, got {sides}"
    if any(s <= 0 or s % IMAGE_SIDE_MULTIPLE for s in sides):
        return f"must be positive multiples of {IMAGE_SIDE_MULTIPLE}, got {sides}"
    if any(s > MAX_IMAGE_SIDE for s in sides):
        return f"each side must be at most {MAX_IMAGE_SIDE} px (the image size limit), got {sides}"
    return None
