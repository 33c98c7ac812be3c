"""Reading the dataset's small text files (calibration, poses, timestamps) with an error that names the file.

A file that is not UTF-8 text (random bytes, a binary file under a text
name) is a :class:`~datagen.errors.DatasetError` naming the file and the
first undecodable byte, like every other bad input (exit code 2 in the
CLI), never a ``UnicodeDecodeError`` traceback.
"""

from __future__ import annotations

from pathlib import Path

from datagen.errors import DatasetError


def read_text_file(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``.

    Args:
        path: the file.
        what: what it should be, for the message (e.g. ``"poses file"``).

    Raises:
        DatasetError: unreadable, not UTF-8 text, or containing NUL bytes.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise DatasetError(f"cannot read {what}: {exc.strerror or exc}", path) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(
            f"{what} is not UTF-8 text (undecodable byte 0x{data[exc.start]:02x} at offset {exc.start})", path
        ) from None
    if "\x00" in text:
        raise DatasetError(f"{what} is not a text file (NUL byte at offset {text.index(chr(0))})", path)
    return text
