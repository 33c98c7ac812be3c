"""Instances of box masks on a small (H, W) image, for the matching tests."""

import numpy as np

from datagen.stages.types import Instances

H, W = 20, 30


def box(r0, r1, c0, c1):
    m = np.zeros((H, W), bool)
    m[r0:r1, c0:c1] = True
    return m


def instances(masks, classes, ids=None):
    n = len(masks)
    return Instances(
        masks=np.array(masks, bool).reshape(n, H, W),
        classes=tuple(classes),
        scores=np.linspace(0.9, 0.5, n).astype(np.float32) if n else np.zeros(0, np.float32),
        ids=np.array(ids if ids is not None else range(1, n + 1), np.int64),
    )
