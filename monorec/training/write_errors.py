"""OS errors of the files a training run writes, named by the file's final path.

A full disk (or a quota, or a read-only folder) shows up as an ``OSError``
whose filename is a hidden temporary file or missing altogether (torch's
writer wraps it in a ``RuntimeError``). :func:`naming` turns each into one
``OSError`` with the errno and the final path, which ``monorec train``
reports (exit code 1); the atomic writers have removed their temporary files
by then.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator, Optional, Union


def os_error_of(exc: BaseException) -> Optional[OSError]:
    """``exc`` itself if it is an OSError, else the first OSError among its causes and contexts."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, OSError) and exc.errno is not None:
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def naming(path: Union[str, Path]) -> Iterator[None]:
    """Re-raise an OS error of the block (also one wrapped by torch) as ``OSError(errno, strerror, path)``.

    Other exceptions pass unchanged.
    """
    try:
        yield
    except (OSError, RuntimeError) as exc:
        cause = os_error_of(exc)
        if cause is None:
            raise
        raise OSError(cause.errno, cause.strerror or str(cause), str(path)) from exc
