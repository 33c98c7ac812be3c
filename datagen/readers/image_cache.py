"""Decoded images kept for their next read, by file identity (path, size, modification time, inode).

A mask run reads each image of a sequence many times: as keyframe, as a
temporal frame of t-1 and t+1, as a far frame of t-k .. t+k, in the depth
and again in the moving stage, and once more for the preview. Decoding a
KITTI PNG and resizing it costs about 7 ms, far more than a copy of the
result, so :class:`ImageCache` keeps the most recent decoded images of a
reader (least recently used out first, bounded in bytes) and hands out
copies. A file that changed (another size, modification time or inode) is
another key: it is decoded afresh.
"""

from __future__ import annotations

import collections
import os
import threading
from pathlib import Path
from typing import Callable, Hashable

import numpy as np

# 80 images of 256 x 512 RGB: a far-evidence window (t-4 .. t+4) of left images and the right ones of a few frames.
DEFAULT_MAX_BYTES = 32 * 1024 * 1024


def file_key(path: Path) -> Hashable:
    """What identifies a file's bytes without reading them: path, size, modification time and inode."""
    st = os.stat(path)
    return (str(path), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)


class ImageCache:
    """The most recently decoded images, least recently used dropped first, at most ``max_bytes`` kept.

    Thread-safe (a dask worker may run tasks in threads); 0 bytes keeps nothing.
    """

    def __init__(self, max_bytes: int = DEFAULT_MAX_BYTES) -> None:
        self.max_bytes = int(max_bytes)
        self._images: collections.OrderedDict[Hashable, np.ndarray] = collections.OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def __getstate__(self) -> dict:
        return {"max_bytes": self.max_bytes}  # a pickled reader travels without its images (and lock)

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["max_bytes"])

    def __len__(self) -> int:
        return len(self._images)

    def read(self, path: Path, decode: Callable[[], np.ndarray]) -> np.ndarray:
        """A copy of the image at ``path``: kept from an earlier read of the same file bytes, else ``decode()``.

        ``decode`` raises as it would uncached (nothing is kept then); the
        caller may change the returned array, the kept one stays as decoded.
        """
        try:
            key = file_key(path)
        except OSError:
            return decode()  # the decoder names a missing file in its own error
        with self._lock:
            kept = self._images.get(key)
            if kept is not None:
                self._images.move_to_end(key)
                return kept.copy()
        image = decode()
        self._keep(key, image.copy())
        return image

    def _keep(self, key: Hashable, image: np.ndarray) -> None:
        if image.nbytes > self.max_bytes:
            return
        with self._lock:
            if key in self._images:
                return
            self._images[key] = image
            self._bytes += image.nbytes
            while self._bytes > self.max_bytes:
                _, dropped = self._images.popitem(last=False)
                self._bytes -= dropped.nbytes
