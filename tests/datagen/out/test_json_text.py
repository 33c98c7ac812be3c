"""OUT's JSON (datagen/out/json_text.py): deterministic text."""

import numpy as np
import pytest

from datagen.out import json_text


def test_canonical_json():
    assert json_text.canonical_json({"b": 1.23456789, "a": -0.0, "c": np.float32(0.5), "d": np.int64(3)}) == (
        '{\n "a": 0.0,\n "b": 1.234568,\n "c": 0.5,\n "d": 3\n}\n'
    )
    with pytest.raises(ValueError, match="non-finite"):
        json_text.canonical_json({"x": float("nan")})
