"""Quick exits for the worker processes of a LocalCluster the engine started, and no orphans.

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

:class:`ParentWatch` makes each worker process end when the command's process
dies, even by SIGKILL (no orphans). It uses the watchdog of
:func:`base.die_with_parent`, never PDEATHSIG: the Nanny starts each worker
process from a helper thread of its own (``distributed.process.AsyncProcess``'s
"watch message queue" thread), and PDEATHSIG follows the creating thread,
whose end is dask's affair, not the process's. (dask's own parent pipe also
ends an orphaned worker; the watchdog does not depend on it.)
"""

from __future__ import annotations

import atexit
import os

from distributed.diagnostics.plugin import WorkerPlugin

from base import die_with_parent


class FastExit(WorkerPlugin):
    """Make a closing worker process skip the interpreter teardown (see the module docstring)."""

    name = "workflows-fast-exit"

    def teardown(self, worker) -> None:
        """Register the quick exit; runs while the worker closes."""
        atexit.register(os._exit, 0)


class ParentWatch(WorkerPlugin):
    """End the worker process when process ``parent_pid`` (the command, where the Nannies run) dies."""

    name = "workflows-parent-watch"

    def __init__(self, parent_pid: int) -> None:
        self.parent_pid = parent_pid

    def setup(self, worker) -> None:
        """Arm the watchdog in the worker process (also in a worker that replaces a lost one)."""
        die_with_parent(self.parent_pid, creator_thread_lasts=False)
