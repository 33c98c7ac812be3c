"""Results kept by an image's bytes: the same bytes give the kept result, other bytes a new one, a capacity."""

from __future__ import annotations

import numpy as np

from datagen.stages.content_cache import ContentCache, content_key


def test_same_bytes_reuse_the_result_other_bytes_do_not():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (4, 6, 3), dtype=np.uint8)
    calls = []
    compute = lambda a: calls.append(1) or float(a.sum())
    cache = ContentCache(capacity=4)
    assert cache.get(image, compute) == cache.get(image.copy(), compute) == float(image.sum())
    assert len(calls) == 1
    other = image.copy()
    other[0, 0, 0] ^= 1
    cache.get(other, compute)
    assert len(calls) == 2
    assert content_key(image) != content_key(image.astype(np.int16))  # same values, other dtype


def test_least_recently_used_dropped_past_the_capacity():
    images = [np.full((2, 2), i, np.uint8) for i in range(3)]
    calls = []
    compute = lambda a: calls.append(1) or int(a[0, 0])
    cache = ContentCache(capacity=2)
    for i in (0, 1, 0, 2):  # 1 is the least recent when 2 comes
        cache.get(images[i], compute)
    assert len(cache) == 2 and len(calls) == 3
    cache.get(images[0], compute)
    assert len(calls) == 3
    cache.get(images[1], compute)
    assert len(calls) == 4
