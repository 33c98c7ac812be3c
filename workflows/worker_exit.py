"""Quick exits for the worker processes of a LocalCluster the engine started.

A dask worker process that has closed still spends seconds in the
interpreter's teardown (destroying modules, torch's and OpenCV's static
state) before its Nanny sees it exit, and a command waits for that on every
run. :class:`FastExit` is a worker plugin whose ``teardown`` (called only on
a worker's orderly close) registers ``os._exit(0)`` to run at interpreter
exit, after the worker has closed and its queues are flushed: the process
then ends at once. Results are never lost by this: every stage result and
output is already in a file, fsynced. Only workers of the command's own
LocalCluster get it (:func:`workflows.cluster.connect`), never those of a
scheduler the user started.
"""

from __future__ import annotations

import atexit
import os

from distributed.diagnostics.plugin import WorkerPlugin


class FastExit(WorkerPlugin):
    """Make a closing worker process skip the interpreter teardown (see the module docstring)."""

    name = "workflows-fast-exit"

    def teardown(self, worker) -> None:
        """Register the quick exit; runs while the worker closes."""
        atexit.register(os._exit, 0)
