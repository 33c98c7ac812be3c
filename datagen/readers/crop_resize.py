"""The official crop, resize and intrinsics rules, and depth-point scattering.

NOTE: these follow the official MonoRec KITTI loader exactly (docs/design.md):
the crop box is integer but the intrinsics use the *float* crop, so a
753-pixel-wide box is squeezed into the target width while cx is shifted by
the float offset. Checkpoints trained on the official loader expect this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image


@dataclass(frozen=True)
class CropBox:
    """Integer crop box in source pixels plus the float offsets the intrinsics use.

    Attributes:
        x0, y0, x1, y1: box corners (x1, y1 exclusive), source pixels.
        offset_x, offset_y: float margins removed on the left / top
            (``(W_src - new_w) / 2``), source pixels.
        scale: target pixels per source pixel.
    """

    x0: int
    y0: int
    x1: int
    y1: int
    offset_x: float
    offset_y: float
    scale: float

    @property
    def width(self) -> int:
        """Box width in source pixels."""
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        """Box height in source pixels."""
        return self.y1 - self.y0

    def as_tuple(self) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` in source pixels."""
        return (self.x0, self.y0, self.x1, self.y1)


def compute_crop_box(source_hw: tuple[int, int], target_hw: tuple[int, int]) -> CropBox:
    """Centre crop of the source to the target aspect ratio (official rule).

    Args:
        source_hw: (H_src, W_src) of the source images, pixels.
        target_hw: (H, W) of the pipeline's images, pixels.
    """
    h_src, w_src = source_hw
    h, w = target_hw
    if h_src / w_src >= h / w:
        # Taller than the target (or equal): crop rows.
        new_h = (h / w) * w_src
        y0 = math.floor((h_src - new_h) / 2)
        return CropBox(0, y0, w_src, h_src - y0, 0.0, (h_src - new_h) / 2, w / w_src)
    new_w = h_src / (h / w)
    x0 = math.floor((w_src - new_w) / 2)
    return CropBox(x0, 0, w_src - x0, h_src, (w_src - new_w) / 2, 0.0, h / h_src)


def target_intrinsics(fx: float, fy: float, cx: float, cy: float, box: CropBox) -> np.ndarray:
    """4 x 4 float32 intrinsics in pixels of the target image.

    Args:
        fx: source-image focal length along x (pixels), e.g. from P2.
        fy: source-image focal length along y (pixels).
        cx: source-image principal point x (pixels).
        cy: source-image principal point y (pixels).
        box: from :func:`compute_crop_box`.

    Returns:
        (4, 4) float32 with [2,2] = [3,3] = 1 and all else 0 but fx, fy, cx, cy.
    """
    k = np.zeros((4, 4), dtype=np.float64)
    k[0, 0] = fx * box.scale
    k[1, 1] = fy * box.scale
    k[0, 2] = (cx - box.offset_x) * box.scale
    k[1, 2] = (cy - box.offset_y) * box.scale
    k[2, 2] = k[3, 3] = 1.0
    return k.astype(np.float32)


def crop_resize_image(image: Image.Image, box: CropBox, target_hw: tuple[int, int]) -> np.ndarray:
    """Crop and resize an RGB image as the official loader does.

    NOTE: PIL's bilinear filter antialiases when shrinking; the official loader
    uses it, so we use it too and get its pixels exactly.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    h, w = target_hw
    image = image.convert("RGB")
    if box.as_tuple() != (0, 0, image.width, image.height):
        image = image.crop(box.as_tuple())
    if image.size != (w, h):
        image = image.resize((w, h), resample=Image.BILINEAR)
    return np.asarray(image, dtype=np.uint8)


def crop_resize_labels(labels: np.ndarray, box: CropBox, target_hw: tuple[int, int]) -> np.ndarray:
    """Crop and nearest-neighbour resize a label image (e.g. instance ids).

    Args:
        labels: (H_src, W_src) integer array.
        box: from :func:`compute_crop_box`.
        target_hw: (H, W) target size, pixels.

    Returns:
        (H, W) array of the same dtype; every value is one of the source values.
    """
    h, w = target_hw
    crop = labels[box.y0 : box.y1, box.x0 : box.x1]
    # Pixel-centre sampling, the rule of PIL's and OpenCV's nearest resize.
    rows = np.minimum(((np.arange(h) + 0.5) * crop.shape[0] / h).astype(np.int64), crop.shape[0] - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * crop.shape[1] / w).astype(np.int64), crop.shape[1] - 1)
    return np.ascontiguousarray(crop[rows[:, None], cols[None, :]])


def scatter_points(
    rows: np.ndarray,
    cols: np.ndarray,
    values: np.ndarray,
    box: CropBox,
    target_hw: tuple[int, int],
) -> np.ndarray:
    """Scatter source-pixel points into the target grid (never resize a depth map).

    Points outside the crop box are dropped; the rest are shifted by the box
    origin, scaled by target/crop size, clipped and rounded to the nearest pixel
    (numpy's round-half-even, as the official loader). Where several points land
    on one pixel the last one in row-major source order wins.

    Args:
        rows: (N,) float source pixel rows.
        cols: (N,) float source pixel columns.
        values: (N,) values, e.g. inverse depth in 1/m.
        box: from :func:`compute_crop_box`.
        target_hw: (H, W) target size, pixels.

    Returns:
        (H, W) float32, 0 where no point landed.
    """
    h, w = target_hw
    keep = (rows >= box.y0) & (rows < box.y1) & (cols >= box.x0) & (cols < box.x1)
    r = np.clip((rows[keep] - box.y0) / box.height * h, 0, h - 1)
    c = np.clip((cols[keep] - box.x0) / box.width * w, 0, w - 1)
    out = np.zeros((h, w), dtype=np.float64)
    out[np.around(r).astype(np.int64), np.around(c).astype(np.int64)] = values[keep]
    return out.astype(np.float32)
