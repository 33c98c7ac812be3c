"""Sequence names are plain folder names: checked before anything is read or written."""

from __future__ import annotations

import os

from base import not_utf8
from datagen.errors import DatasetError


def check_sequence_name(name: str) -> str:
    """Return ``name`` if it is a plain name, else raise naming it.

    A plain name is one path component: not empty, not ``.`` or ``..``, no
    ``/`` (or the platform's separator), not absolute, no NUL byte, valid
    UTF-8. Names
    like ``../../x`` would otherwise read or write outside the dataset and
    the output folder.

    Raises:
        DatasetError: the name is not plain (exit code 2 in the CLI).
    """
    text = str(name)
    if not_utf8(text):  # a folder name of other bytes (PEP 383 surrogates): every message and file would choke
        raise DatasetError(f"sequence name {os.fsencode(text)!r} is not valid UTF-8")
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    if not text or text in (".", "..") or any(s in text for s in seps) or "\x00" in text or os.path.isabs(text):
        raise DatasetError(
            f"sequence name {text!r} is not a plain folder name (no path separators, '.', '..' or absolute paths)"
        )
    return text
