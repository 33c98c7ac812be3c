"""The decoded-image cache: copies of kept images, a changed file decoded afresh, a byte bound."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from datagen.readers.image_cache import ImageCache


def _counting_decoder(value: int, shape=(4, 5, 3)):
    calls = []

    def decode():
        calls.append(1)
        return np.full(shape, value, np.uint8)

    return decode, calls


def test_second_read_is_a_copy_of_the_first(tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(b"x")
    cache = ImageCache()
    decode, calls = _counting_decoder(7)
    first = cache.read(path, decode)
    second = cache.read(path, decode)
    assert len(calls) == 1
    np.testing.assert_array_equal(first, second)
    second[:] = 0  # the caller's copy: the kept image stays as decoded
    np.testing.assert_array_equal(cache.read(path, decode), first)
    assert first is not second


def test_changed_file_is_decoded_again(tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(b"x")
    cache = ImageCache()
    decode, calls = _counting_decoder(1)
    cache.read(path, decode)
    path.write_bytes(b"xy")  # another size
    cache.read(path, decode)
    st = os.stat(path)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # same size, another time
    cache.read(path, decode)
    assert len(calls) == 3


def test_least_recently_used_dropped_at_the_byte_bound(tmp_path):
    paths = [tmp_path / f"{i}.png" for i in range(3)]
    for p in paths:
        p.write_bytes(b"x")
    cache = ImageCache(max_bytes=2 * 60)  # two images of 4 x 5 x 3 bytes
    decode, calls = _counting_decoder(3)
    cache.read(paths[0], decode)
    cache.read(paths[1], decode)
    cache.read(paths[0], decode)  # 0 is now the most recent
    cache.read(paths[2], decode)  # drops 1
    assert len(cache) == 2 and len(calls) == 3
    cache.read(paths[0], decode)
    assert len(calls) == 3
    cache.read(paths[1], decode)
    assert len(calls) == 4


def test_missing_file_and_failing_decoder_keep_nothing(tmp_path):
    cache = ImageCache()

    def fail():
        raise ValueError("bad image")

    with pytest.raises(ValueError, match="bad image"):
        cache.read(tmp_path / "missing.png", fail)
    (tmp_path / "bad.png").write_bytes(b"x")
    with pytest.raises(ValueError, match="bad image"):
        cache.read(tmp_path / "bad.png", fail)
    assert len(cache) == 0


def test_pickles_without_its_images(tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(b"x")
    cache = ImageCache(max_bytes=1000)
    cache.read(path, _counting_decoder(1)[0])
    copy = pickle.loads(pickle.dumps(cache))
    assert len(copy) == 0 and copy.max_bytes == 1000
