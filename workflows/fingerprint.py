"""Cheap fingerprints of source files, so that cache keys follow the dataset's content.

A stage's cache key names the dataset by its path; that alone would reuse
old results after a dataset is rewritten in place (a new render, a fixed
image, new poses). A frame stage therefore declares the files it reads
(``StageSpec.source_files``) and its key includes :func:`files_fingerprint`
of them: path, size and modification time in nanoseconds, from one
``stat`` per file. No file is read, so planning stays fast on large
datasets.

What it does not see: a file replaced by another of the same size with the
same modification time (``cp -p``, ``rsync -t`` or ``touch -r`` of a
different file onto it, or a rewrite of the same size within the
filesystem's timestamp granularity, a few milliseconds, of the previous
write). Use ``--force`` after such edits.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterable, Union

MISSING = "missing"  # in place of size and time: a file that is absent now is a state too


def file_state(path: Union[str, Path]) -> list:
    """``[path, size, mtime_ns]`` of ``path`` (``[path, "missing"]`` when it does not exist)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return [str(path), MISSING]
    return [str(path), st.st_size, st.st_mtime_ns]


def files_fingerprint(paths: Iterable[Union[str, Path]]) -> str:
    """A hex digest of the state of ``paths`` (order and duplicates do not matter)."""
    states = sorted(file_state(p) for p in {str(p) for p in paths})
    return hashlib.sha256(json.dumps(states).encode()).hexdigest()


def stage_sources(context: Any, spec: Any, sequence: str, frame: int) -> str:
    """The fingerprint of the dataset files a frame task reads (``StageSpec.source_files``), for its cache key."""
    return files_fingerprint(spec.source_files(context, sequence, frame))
