"""A camera's photometric response (TUM-Mono's ``pcalib.txt``) and the lookup table of its inverse.

``pcalib.txt`` holds 256 values G(0) .. G(255), non-decreasing, on the
0..255 scale. The official MonoRec TUM-Mono loader maps every pixel value
i of the resized image to the smallest j with ``G(j) >= i + 0.5`` (255 when
there is none) before the usual ``/255 - 0.5``. The result is an integer
0..255, so the table is uint8 and the mapped images stay exact uint8.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.errors import DatasetError
from datagen.readers.text_files import read_text_file

LEVELS = 256


def read_response(path: Path) -> np.ndarray:
    """The 256 values of a ``pcalib.txt`` (whitespace-separated, on one or more lines).

    Returns:
        (256,) float64, non-decreasing.

    Raises:
        DatasetError: missing file, a non-number, not 256 values, non-finite or decreasing values.
    """
    if not path.is_file():
        raise DatasetError("photometric calibration not found (256 response values)", path)
    try:
        values = np.array([float(v) for v in read_text_file(path, "photometric calibration").split()])
    except ValueError:
        raise DatasetError("non-numeric value in the photometric calibration", path) from None
    if values.size != LEVELS:
        raise DatasetError(f"expected {LEVELS} response values, got {values.size}", path)
    if not np.all(np.isfinite(values)):
        raise DatasetError("the response has non-finite values", path)
    if np.any(np.diff(values) < 0):
        bad = int(np.argmax(np.diff(values) < 0)) + 1
        raise DatasetError(f"the response must not decrease (value {bad} is below value {bad - 1})", path)
    return values


def inverse_response(response: np.ndarray) -> np.ndarray:
    """(256,) uint8 table: entry i is the smallest j with ``response[j] >= i + 0.5``, at most 255.

    The official loader's loop (``while j < 255 and i + .5 > G[j]: j += 1``)
    for a non-decreasing response.
    """
    levels = np.arange(LEVELS, dtype=np.float64) + 0.5
    return np.minimum(np.searchsorted(response, levels, side="left"), LEVELS - 1).astype(np.uint8)
