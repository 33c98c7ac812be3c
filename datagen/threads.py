"""One CPU thread count for the torch and OpenCV work of a stage task, wherever it runs.

A torch CPU reduction split over more threads can sum in another order,
and OpenCV's parallel stereo modes split an image into one stripe per
thread, so a result may depend on the thread count. dask starts its
workers with ``OMP_NUM_THREADS=1`` while an in-process run (``--workers
0``) gets one thread per core: without a fixed count the same command
could give different bytes in the two modes. :func:`run_threads` applies
``workflow.threads`` around a task and restores the caller's counts after
it (an in-process run must not change the threads of its host, e.g. a test
session).
"""

from __future__ import annotations

import contextlib
import functools
from typing import Any, Callable, Iterator


@contextlib.contextmanager
def fixed_threads(count: int, with_torch: bool = True) -> Iterator[None]:
    """Run the block with ``count`` torch intra-op and OpenCV threads (OpenCV's only for ``with_torch`` False).

    ``with_torch`` False is for blocks that use no torch (the classical depth
    stage): setting torch's count would import it, seconds in a fresh worker.
    """
    import cv2

    torch = None
    if with_torch:
        import torch
    saved_torch, saved_cv = torch.get_num_threads() if torch else None, cv2.getNumThreads()
    # Changing the count resizes the thread pools; skip it when already right.
    if torch and saved_torch != count:
        torch.set_num_threads(count)
    if saved_cv != count:
        cv2.setNumThreads(count)
    try:
        yield
    finally:
        if torch and torch.get_num_threads() != saved_torch:
            torch.set_num_threads(saved_torch)
        if cv2.getNumThreads() != saved_cv:
            cv2.setNumThreads(saved_cv)


def run_threads(compute: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate a stage's ``compute(ctx, ...)`` to run with ``ctx.config.workflow.threads``.

    The wrapper keeps the function's module and name, so a spec holding it
    still pickles by reference.
    """

    @functools.wraps(compute)
    def wrapper(ctx: Any, *args: Any, **kwargs: Any) -> Any:
        with fixed_threads(ctx.config.workflow.threads):
            return compute(ctx, *args, **kwargs)

    return wrapper
