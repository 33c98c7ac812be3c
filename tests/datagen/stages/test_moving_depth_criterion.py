"""Criterion 3 of the moving stage: the depth test."""

import numpy as np

from datagen.stages.moving_depth_criterion import depth_ratio
from datagen.stages.types import DepthMaps

T, F = True, False


def test_depth_ratio_is_symmetric_and_flags_invalid_depth():
    d = DepthMaps(
        temporal=np.array([[2.0, 10.0, 5.0]], np.float32),
        temporal_valid=np.array([[T, T, F]]),
        static=np.array([[4.0, 5.0, 5.0]], np.float32),
        static_valid=np.array([[T, T, T]]),
    )
    ratio, valid = depth_ratio(d)
    assert ratio[0, :2].tolist() == [2.0, 2.0]
    assert valid[0].tolist() == [T, T, F]
