"""Process trees read from /proc (Linux): who a command started, and whether they are gone after it died.

psutil is not a dependency of the project: the tests read ``/proc/<pid>/task/*/children``
and ``/proc/<pid>/stat`` themselves. A pid is identified with its start time, so a pid the
kernel reuses later is not taken for a survivor.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable, Iterable, Optional

PROC = Path("/proc")
POLL_S = 0.1

Ident = tuple[int, int]  # (pid, start time in clock ticks since boot)


def available() -> bool:
    """Whether this system has Linux's /proc with the children lists."""
    return (PROC / str(os.getpid()) / "task" / str(os.getpid()) / "children").is_file()


def _stat_fields(pid: int) -> Optional[list[str]]:
    try:
        text = (PROC / str(pid) / "stat").read_text()
    except OSError:
        return None
    return text.rsplit(")", 1)[1].split()  # the name in parentheses may hold spaces


def start_time(pid: int) -> Optional[int]:
    """The process's start time (clock ticks since boot), None when there is no such process."""
    fields = _stat_fields(pid)
    return int(fields[19]) if fields else None  # field 22 of proc(5), 3 of them before this slice


def children(pid: int) -> list[int]:
    """The direct children of ``pid`` (every thread's)."""
    found: list[int] = []
    try:
        tasks = list((PROC / str(pid) / "task").iterdir())
    except OSError:
        return found
    for task in tasks:
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return found


def descendants(pid: int) -> list[Ident]:
    """Every process below ``pid`` (not ``pid`` itself), with its start time."""
    todo, seen = children(pid), []
    while todo:
        child = todo.pop()
        started = start_time(child)
        if started is not None:
            seen.append((child, started))
            todo += children(child)
    return seen


def running(ident: Ident) -> bool:
    """Whether that very process (same pid, same start time) still exists and is not a zombie."""
    pid, started = ident
    fields = _stat_fields(pid)
    return fields is not None and fields[0] != "Z" and int(fields[19]) == started


def command_line(pid: int) -> str:
    """The process's command line (for messages)."""
    try:
        return (PROC / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return "?"


def wait_until(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Poll ``condition`` until it holds; fail naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(POLL_S)


def survivors(idents: Iterable[Ident], within_s: float) -> list[str]:
    """The processes of ``idents`` still running after ``within_s`` (described), polling until all are gone."""
    idents = list(idents)
    deadline = time.monotonic() + within_s
    while True:
        alive = [i for i in idents if running(i)]
        if not alive or time.monotonic() > deadline:
            return [f"pid {pid}: {command_line(pid)}" for pid, _ in alive]
        time.sleep(POLL_S)


def kill_all(idents: Iterable[Ident], sig: int) -> None:
    """Send ``sig`` to each process of ``idents`` that is still the same process (test cleanup)."""
    for ident in idents:
        if running(ident):
            try:
                os.kill(ident[0], sig)
            except ProcessLookupError:
                pass
