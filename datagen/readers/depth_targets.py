"""Sparse depth targets: KITTI annotated LiDAR and DVSO PNGs to inverse depth, and their encodings.

Both are uint16 PNGs where 0 means "no measurement". Their valid pixels are
scattered into the target grid (:func:`scatter_points`), never resized. The
value encodings live here once, as encode/decode pairs: the readers decode,
the synthetic-scene writer (and tests) encode.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
from PIL import Image

from datagen.errors import DatasetError
from datagen.readers.crop_resize import CropBox, scatter_points
from datagen.readers.image_modes import DECODE_ERRORS, check_sixteen_bit_mode

LIDAR_SCALE = 256.0  # KITTI: png value = depth in metres * 256
LIDAR_MAX_DEPTH_M = 255.0  # deepest depth the encoding holds (65535 / 256 = 255.99 m)
DVSO_SCALE = 65535.0  # DVSO: the largest PNG value
DVSO_BASELINE_CONSTANT = 0.54  # the 0.54 of the DVSO encoding (metres); not the rig's baseline
TUM_DEPTH_FACTOR = 5000.0  # TUM RGB-D: png value = depth in metres * 5000
TUM_DEPTH_CORRECTION = 1.035  # the official MonoRec loader's scale correction: metres = value * 1.035 / 5000
TUM_METRES_PER_VALUE = TUM_DEPTH_CORRECTION / TUM_DEPTH_FACTOR


# ---------------------------------------------------------------- encodings


def encode_lidar(depth_m: np.ndarray, max_depth_m: float = LIDAR_MAX_DEPTH_M) -> np.ndarray:
    """KITTI annotated depth values ``round(depth * 256)`` (uint16); depths <= 0 or beyond ``max_depth_m`` become 0."""
    valid = (depth_m > 0.0) & (depth_m <= max_depth_m)
    return np.where(valid, np.rint(depth_m * LIDAR_SCALE), 0).astype(np.uint16)


def decode_lidar(values: np.ndarray) -> np.ndarray:
    """Inverse depth (1/m) ``256 / v`` of nonzero KITTI annotated-depth values."""
    return LIDAR_SCALE / values


def encode_dvso(
    inv_depth: np.ndarray, source_fx: float, baseline_constant: float = DVSO_BASELINE_CONSTANT
) -> np.ndarray:
    """DVSO values ``round(inv_depth * 0.54 * fx * 65535 / W)`` (uint16) of an image-resolution inverse depth.

    Zero inverse depth stays 0 (unknown); known values are clipped to 1..65535.

    Args:
        inv_depth: (H, W) inverse depth, 1/m, 0 = unknown, at the colour images' resolution (W = its width).
        source_fx: fx of the colour camera in those pixels.
        baseline_constant: the 0.54 of the DVSO encoding (metres).
    """
    v = np.rint(inv_depth * (baseline_constant * source_fx * DVSO_SCALE / inv_depth.shape[1]))
    return np.where(inv_depth > 0.0, np.clip(v, 1, DVSO_SCALE), 0).astype(np.uint16)


def decode_dvso(
    values: np.ndarray, source_fx: float, source_width: int, baseline_constant: float = DVSO_BASELINE_CONSTANT
) -> np.ndarray:
    """Inverse depth (1/m) ``W_src * v / (0.54 * fx_src * 65535)`` of DVSO values."""
    return source_width * values / (baseline_constant * source_fx * DVSO_SCALE)


def encode_tum_depth(depth_m: np.ndarray, metres_per_value: float = TUM_METRES_PER_VALUE) -> np.ndarray:
    """TUM RGB-D depth values ``round(depth / metres_per_value)`` (uint16); depths <= 0 or too deep become 0."""
    v = np.rint(depth_m / metres_per_value)
    return np.where((depth_m > 0.0) & (v <= 65535), v, 0).astype(np.uint16)


def decode_tum_depth(values: np.ndarray, metres_per_value: float = TUM_METRES_PER_VALUE) -> np.ndarray:
    """Inverse depth (1/m) ``1 / (v * metres_per_value)`` of nonzero TUM RGB-D depth values."""
    return 1.0 / (values * metres_per_value)


# ------------------------------------------------------------------ readers


def check_depth_png_header(path: Path, registered_hw: Optional[tuple[int, int]] = None) -> None:
    """Raise unless ``path`` opens as a single-channel 16-bit PNG (header only, no pixel decoded).

    Args:
        path: the PNG.
        registered_hw: (H, W) the PNG must have (a depth image registered to
            colour images of that size, TUM RGB-D), or None for any size.

    Raises:
        DatasetError: unreadable, not 16-bit (an 8-bit PNG would give inverse depths 256x too large),
            or not of ``registered_hw``.
    """
    try:
        with Image.open(path) as img:
            mode, hw = img.mode, (img.height, img.width)
    except DECODE_ERRORS as exc:
        raise DatasetError(f"cannot read depth PNG: {exc}", path) from None
    check_sixteen_bit_mode(mode, path, "depth PNG")
    if registered_hw is not None:
        check_depth_size(hw, registered_hw, path)


def read_uint16_png(path: Path) -> np.ndarray:
    """Read a single-channel 16-bit PNG as (H, W) float64, naming the file on failure.

    Raises:
        DatasetError: unreadable, truncated, or not single-channel 16-bit.
    """
    try:
        with Image.open(path) as img:
            check_sixteen_bit_mode(img.mode, path, "depth PNG")
            arr = np.asarray(img)
    except DECODE_ERRORS as exc:
        raise DatasetError(f"cannot read depth PNG: {exc}", path) from None
    if arr.ndim != 2:
        raise DatasetError(f"expected a single-channel uint16 depth PNG, got shape {arr.shape}", path)
    return arr.astype(np.float64)


def lidar_inverse_depth(path: Path, box: CropBox, target_hw: tuple[int, int]) -> np.ndarray:
    """KITTI annotated depth (depth*256) as (H, W) float32 inverse depth, 1/m, 0 = unknown."""
    raw = read_uint16_png(path)
    rows, cols = np.nonzero(raw)
    inv = decode_lidar(raw[rows, cols])
    return scatter_points(rows.astype(np.float64), cols.astype(np.float64), inv, box, target_hw)


def dvso_inverse_depth(
    path: Path,
    box: CropBox,
    target_hw: tuple[int, int],
    source_hw: tuple[int, int],
    source_fx: float,
    baseline_constant: float = DVSO_BASELINE_CONSTANT,
) -> np.ndarray:
    """DVSO sparse depth as (H, W) float32 inverse depth, 1/m, 0 = unknown.

    NOTE: DVSO writes ``v`` with inverse depth ``W_src * v / (0.54 * fx_src * 65535)``;
    the 0.54 is part of the encoding, not the rig's baseline. Its PNG may have
    another resolution than the images: its pixel indices are first scaled to
    the image size (and clipped), as the official loader does.

    Args:
        path: the DVSO uint16 PNG.
        box: crop box of the colour images (:func:`compute_crop_box`).
        target_hw: (H, W) target size, pixels.
        source_hw: (H_src, W_src) of the colour images.
        source_fx: fx of the colour camera in source pixels (P2[0, 0]).
        baseline_constant: the 0.54 of the DVSO encoding (metres).
    """
    raw = read_uint16_png(path)
    h_src, w_src = source_hw
    rows, cols = np.nonzero(raw)
    values = raw[rows, cols]
    r = np.clip(rows / raw.shape[0] * h_src, 0, h_src - 1)
    c = np.clip(cols / raw.shape[1] * w_src, 0, w_src - 1)
    inv = decode_dvso(values, source_fx, w_src, baseline_constant)
    return scatter_points(r, c, inv, box, target_hw)


def tum_inverse_depth(
    path: Path,
    box: CropBox,
    target_hw: tuple[int, int],
    source_hw: tuple[int, int],
    metres_per_value: float = TUM_METRES_PER_VALUE,
) -> np.ndarray:
    """A TUM RGB-D depth PNG (depth = value * metres_per_value) as (H, W) float32 inverse depth, 1/m, 0 = unknown.

    The depth PNG is registered to its colour image (TUM's own rule), so it
    must have the colour images' size; its points are scattered as any other.

    Raises:
        DatasetError: unreadable, not 16-bit, or of another size than the colour images.
    """
    raw = read_uint16_png(path)
    check_depth_size(raw.shape, source_hw, path)
    rows, cols = np.nonzero(raw)
    inv = decode_tum_depth(raw[rows, cols], metres_per_value)
    return scatter_points(rows.astype(np.float64), cols.astype(np.float64), inv, box, target_hw)


def check_depth_size(depth_hw: tuple[int, ...], source_hw: tuple[int, int], path: Path) -> None:
    """Raise unless a registered depth PNG has the colour images' size (H, W)."""
    if tuple(depth_hw) != tuple(source_hw):
        raise DatasetError(
            f"depth PNG is {depth_hw[1]}x{depth_hw[0]}, the colour images are {source_hw[1]}x{source_hw[0]} "
            "(a TUM RGB-D depth image is registered to its colour image: same size)",
            path,
        )
