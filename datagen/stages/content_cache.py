"""Results of a pure function of an image, kept by the image's content for the next keyframe that needs them.

Consecutive keyframes share most of their frames (far evidence reads
t-4 .. t+4: eight of nine images are the previous keyframe's), and a
per-image step such as the high-passed grey image of
:mod:`datagen.stages.moving_far` costs about ten times the SHA-1 of the
image's bytes. :class:`ContentCache` keeps the last few results by that
digest, so the result is the one the function gives for those bytes,
whatever frame or file they came from. Kept results are shared: callers
must not change them in place.
"""

from __future__ import annotations

import collections
import hashlib
import threading
from typing import Any, Callable, Hashable

import numpy as np


def content_key(image: np.ndarray) -> Hashable:
    """Shape, dtype and SHA-1 of an array's bytes."""
    data = np.ascontiguousarray(image)
    return (data.shape, data.dtype.str, hashlib.sha1(data).digest())


class ContentCache:
    """``compute(image)`` for the last ``capacity`` distinct images (least recently used dropped first); thread-safe."""

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self._kept: collections.OrderedDict[Hashable, Any] = collections.OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._kept)

    def get(self, image: np.ndarray, compute: Callable[[np.ndarray], Any]) -> Any:
        """``compute(image)``, or the kept result for the same bytes (shared: do not edit it)."""
        key = content_key(image)
        with self._lock:
            if key in self._kept:
                self._kept.move_to_end(key)
                return self._kept[key]
        result = compute(image)
        with self._lock:
            self._kept[key] = result
            while len(self._kept) > self.capacity:
                self._kept.popitem(last=False)
        return result
