"""The JSON of OUT's files: deterministic text in, and documents read back with errors that name the file.

Output is byte-deterministic: sorted keys, one-space indentation, floats
rounded to :data:`FLOAT_DIGITS` decimals, no NaN, one trailing newline.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

FLOAT_DIGITS = 6  # decimals kept in JSON floats (ratios, IoUs, scores, seconds)


def canonical_json(obj: Any) -> str:
    """Deterministic JSON text: floats rounded, NaN refused, one trailing newline.

    Mapping keys are sorted (the index mask, whose keys go in frame order, is
    written by :func:`datagen.out.mask_files.index_mask_bytes` instead).
    """
    return json.dumps(_canonical(obj), sort_keys=True, indent=1, allow_nan=False, ensure_ascii=True) + "\n"


def _canonical(obj: Any) -> Any:
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise ValueError(f"cannot write a non-finite number to JSON: {value}")
        value = round(value, FLOAT_DIGITS)
        return 0.0 if value == 0 else value  # no "-0.0"
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def read_json(path: Path, what: str) -> Any:
    """The JSON document at ``path``; errors name the file and ``what`` it should be.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not valid JSON.
    """
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: {what} not found") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: {what} is not valid JSON: {exc}") from None
