"""Camera calibration files: KITTI ``calib.txt``, the custom ``camera.yaml`` and TUM-Mono's ``camera.txt``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from datagen.errors import DatasetError
from datagen.readers.text_files import read_text_file


@dataclass(frozen=True)
class Calibration:
    """Source-image intrinsics of the left colour camera and the stereo baseline.

    Attributes:
        fx, fy, cx, cy: pixels of the source images.
        baseline: metres from the left to the right camera along +x; None when
            the calibration gives no right camera.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: Optional[float]


def read_kitti_calib(path: Path, need_right: bool) -> Calibration:
    """Parse KITTI ``calib.txt`` (``P2:``/``P3:`` rows of 12 floats).

    The baseline follows pykitti's ``b_rgb``: ``P2[0,3]/P2[0,0] - P3[0,3]/P3[0,0]``
    (0.5379045 m on sequence 07).
    """
    if not path.is_file():
        raise DatasetError("calibration file not found", path)
    matrices: dict[str, np.ndarray] = {}
    for number, line in enumerate(read_text_file(path, "calibration file").splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise DatasetError(f"expected 'NAME: values', got {line[:40]!r}", path, number)
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise DatasetError(f"non-numeric value in {key.strip()}", path, number) from None
        matrices[key.strip()] = (values, number)
    p2 = _projection(matrices, "P2", path)
    p3 = _projection(matrices, "P3", path) if need_right or "P3" in matrices else None
    baseline = None
    if p3 is not None:
        baseline = float(p2[0, 3] / p2[0, 0] - p3[0, 3] / p3[0, 0])
        if not baseline > 0:
            raise DatasetError(f"P3 is not to the right of P2 (baseline {baseline:.4f} m)", path)
    return Calibration(float(p2[0, 0]), float(p2[1, 1]), float(p2[0, 2]), float(p2[1, 2]), baseline)


def _projection(matrices: dict, key: str, path: Path) -> np.ndarray:
    if key not in matrices:
        raise DatasetError(f"no {key} line (the {'left' if key == 'P2' else 'right'} colour camera)", path)
    values, number = matrices[key]
    if values.size != 12:
        raise DatasetError(f"{key} needs 12 values, got {values.size}", path, number)
    if not np.all(np.isfinite(values)) or values[0] <= 0 or values[5] <= 0:
        raise DatasetError(f"{key} has non-finite values or a non-positive focal length", path, number)
    return values.reshape(3, 4)


def read_camera_yaml(path: Path, need_right: bool) -> Calibration:
    """Parse the custom layout's ``camera.yaml``: fx, fy, cx, cy (pixels), baseline (m)."""
    if not path.is_file():
        raise DatasetError("camera file not found (needs fx, fy, cx, cy and, for stereo, baseline)", path)
    try:
        data = yaml.safe_load(read_text_file(path, "camera file")) or {}
    except yaml.YAMLError as exc:
        raise DatasetError(f"not valid YAML: {exc}", path) from None
    if not isinstance(data, dict):
        raise DatasetError("expected a mapping with fx, fy, cx, cy, baseline", path)
    known = {"fx", "fy", "cx", "cy", "baseline"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise DatasetError(f"unknown key(s) {unknown}; known: {sorted(known)}", path)
    values = {}
    for key in ("fx", "fy", "cx", "cy") + (("baseline",) if need_right or "baseline" in data else ()):
        if key not in data:
            raise DatasetError(f"missing key '{key}'", path)
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DatasetError(f"'{key}' must be a finite number, got {value!r}", path)
        values[key] = float(value)
    for key in ("fx", "fy", "baseline"):
        if key in values and values[key] <= 0:
            raise DatasetError(f"'{key}' must be positive, got {values[key]}", path)
    return Calibration(values["fx"], values["fy"], values["cx"], values["cy"], values.get("baseline"))


def read_relative_camera(path: Path, source_hw: tuple[int, int]) -> Calibration:
    """TUM-Mono's ``camera.txt``: first line ``[MODEL] fx fy cx cy [...]``, relative to width and height.

    As the official loader: the values are multiplied by the images' width
    (fx, cx) and height (fy, cy), with no half-pixel shift (DSO's own reader
    subtracts 0.5 from cx, cy; MonoRec does not). Values after the fourth
    (a distortion parameter, 0 for rectified images) are ignored.

    Args:
        path: the file.
        source_hw: (H, W) of the images, pixels.

    Raises:
        DatasetError: missing file, fewer than 4 numbers on the first line, a
            non-positive focal length, or cx, cy outside 0..1 (pixels, not relative).
    """
    if not path.is_file():
        raise DatasetError("camera file not found (first line: fx fy cx cy relative to width and height)", path)
    lines = [(n, line) for n, line in enumerate(read_text_file(path, "camera file").splitlines(), 1) if line.strip()]
    if not lines:
        raise DatasetError("camera file is empty", path)
    number, line = lines[0]
    parts = line.split()
    if not _is_number(parts[0]):  # a model name first ("Pinhole", "RadTan", ...)
        parts = parts[1:]
    if len(parts) < 4 or not all(_is_number(p) for p in parts[:4]):
        raise DatasetError(
            f"expected 'fx fy cx cy' (relative) on the first line, got {line.strip()[:60]!r}", path, number
        )
    fx, fy, cx, cy = (float(p) for p in parts[:4])
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise DatasetError(f"fx, fy must be positive and all values finite, got {fx} {fy} {cx} {cy}", path, number)
    if not (0 <= cx <= 1 and 0 <= cy <= 1):
        raise DatasetError(
            f"cx {cx}, cy {cy} are not relative to the image size (0..1); the first line holds relative values",
            path,
            number,
        )
    h, w = source_hw
    return Calibration(fx * w, fy * h, cx * w, cy * h, None)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
