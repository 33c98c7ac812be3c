"""Child processes that die with their parent: :func:`die_with_parent`, called in the child as it starts.

A SIGKILLed parent runs no cleanup, so its children (loader workers, dask
workers, training ranks) would live on under init, holding memory, until
killed by hand. A child calls :func:`die_with_parent` first thing:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the child
  the moment its parent dies. NOTE: "parent" is the *thread* that created
  the child; when that thread ends, the child is killed even though the
  parent process lives on. So this is used only for children created by a
  thread that lives as long as they do (the caller says so:
  ``creator_thread_lasts``): a process's main thread does.
* otherwise (another platform, or a child created by a thread that may end
  first, such as the helper thread through which dask's Nanny starts each
  worker process), a daemon watchdog thread in the child polls its parent
  id every :data:`WATCHDOG_POLL_S` and ends the process once it changed.

Both check after arming that the parent is still ``parent_pid``: a parent
that died before the child got here is caught too. A ``parent_pid`` that is
not the direct parent (a ``forkserver`` start) is followed by the watchdog,
by whether that pid still exists.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCHDOG_POLL_S = 0.5  # how often the watchdog looks at the parent id: the child ends within about this
ORPHAN_EXIT_CODE = 1  # how a child whose parent is gone ends (the watchdog's way; PDEATHSIG is SIGKILL)
PARENT_PID_ENV = "MONOREC_PARENT_PID"  # a launcher's pid, for children that are not its direct Python children


def die_with_parent(parent_pid: int, creator_thread_lasts: bool = True) -> str:
    """Make this (child) process end when process ``parent_pid`` dies.

    Args:
        parent_pid: the parent's pid, as the parent saw it (``os.getpid()``
            there), passed to the child. It may be an ancestor further up (a
            ``forkserver`` child's parent is the fork server): then the
            watchdog follows that pid instead of the parent id.
        creator_thread_lasts: whether the parent thread that created this
            process lives as long as the process (its main thread does);
            False never uses PDEATHSIG (see the module docstring).

    Returns:
        ``"pdeathsig"`` or ``"watchdog"``: how this process will follow its parent.
    """
    direct = os.getppid() == parent_pid
    if not direct and not _exists(parent_pid):  # the parent died before this process got here
        os._exit(ORPHAN_EXIT_CODE)
    pdeathsig = direct and creator_thread_lasts and _set_parent_death_signal(signal.SIGKILL)
    if not pdeathsig:
        threading.Thread(target=_watch_parent, args=(parent_pid, direct), name="parent-watchdog", daemon=True).start()
    if direct and os.getppid() != parent_pid:  # it died while the guard was being armed
        os._exit(ORPHAN_EXIT_CODE)
    return "pdeathsig" if pdeathsig else "watchdog"


def parent_pid_from_env(environ=os.environ) -> int:
    """The launcher's pid in ``PARENT_PID_ENV``, else this process's parent now."""
    text = environ.get(PARENT_PID_ENV, "")
    return int(text) if text.isdigit() else os.getppid()


def _set_parent_death_signal(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)`` on Linux; False where it is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc or no prctl: the watchdog does it
        return False


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process of that pid: it exists
        return True
    return True


def _watch_parent(parent_pid: int, direct: bool) -> None:
    """End the process once the parent is gone: the parent id changed (reparented), or the pid is no more."""
    while (os.getppid() == parent_pid) if direct else _exists(parent_pid):
        time.sleep(WATCHDOG_POLL_S)
    os._exit(ORPHAN_EXIT_CODE)
