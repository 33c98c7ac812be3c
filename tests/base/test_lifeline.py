"""base.lifeline.die_with_parent: a child ends when its parent is SIGKILLed (PDEATHSIG, or the watchdog)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import proc_tree

from base.lifeline import WATCHDOG_POLL_S

REPO = Path(__file__).resolve().parents[2]
GONE_S = 5  # the bound: a child exits within 5 s of its parent's death
STARTED_S = 60

pytestmark = pytest.mark.skipif(not proc_tree.available(), reason="needs Linux's /proc")

# The parent: starts one child (from its main thread, or from a thread that then ends), which arms
# die_with_parent and touches a file; the parent then sleeps until the test kills it.
PARENT = textwrap.dedent(
    """
    import os, subprocess, sys, threading, time
    ready, lasts, from_thread = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1"
    child = (
        "import os, sys, time; from base.lifeline import die_with_parent; "
        f"print(die_with_parent({os.getpid()}, {lasts}), flush=True); open({ready!r}, 'w').close(); time.sleep(600)"
    )
    def start():
        subprocess.Popen([sys.executable, "-c", child])
        while from_thread and not os.path.exists(ready):  # the thread ends once the child has armed its guard
            time.sleep(0.01)
    if from_thread:
        t = threading.Thread(target=start)
        t.start()
        t.join()  # the creating thread has ended; the parent process lives on
        open(ready + ".thread-ended", "w").close()
    else:
        start()
    time.sleep(600)
    """
)


def _start_parent(tmp_path: Path, lasts: bool, from_thread: bool) -> tuple[subprocess.Popen, Path]:
    ready = tmp_path / "ready"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = [sys.executable, "-c", PARENT, str(ready), str(int(lasts)), str(int(from_thread))]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL)
    proc_tree.wait_until(ready.exists, STARTED_S, "the child to arm its guard")
    return proc, ready


@pytest.mark.parametrize("lasts", [True, False], ids=["pdeathsig", "watchdog"])
def test_the_child_dies_within_5_s_of_a_sigkilled_parent(tmp_path, lasts):
    parent, _ = _start_parent(tmp_path, lasts, from_thread=False)
    kids = proc_tree.descendants(parent.pid)
    assert len(kids) == 1
    try:
        parent.kill()
        parent.wait()
        assert proc_tree.survivors(kids, GONE_S) == []
    finally:
        proc_tree.kill_all(kids, signal.SIGKILL)


def test_a_child_of_an_ended_thread_lives_while_its_parent_does(tmp_path):
    """Why ``creator_thread_lasts`` exists: PDEATHSIG follows the creating *thread*."""
    parent, ready = _start_parent(tmp_path, lasts=False, from_thread=True)
    proc_tree.wait_until(Path(f"{ready}.thread-ended").exists, STARTED_S, "the creating thread to end")
    kids = proc_tree.descendants(parent.pid)
    try:
        assert len(kids) == 1
        assert len(proc_tree.survivors(kids, 4 * WATCHDOG_POLL_S)) == 1  # the watchdog sees the parent alive
        parent.kill()
        parent.wait()
        assert proc_tree.survivors(kids, GONE_S) == []
    finally:
        parent.kill()
        proc_tree.kill_all(kids, signal.SIGKILL)


def test_pdeathsig_from_an_ended_thread_kills_the_child_early(tmp_path):
    """The kernel's rule the module works around, shown: the parent lives, its child is gone."""
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    ready = tmp_path / "ready"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(ready), "1", "1"], env=env, stdout=subprocess.DEVNULL)
    ended = Path(f"{ready}.thread-ended")
    try:
        proc_tree.wait_until(ended.exists, STARTED_S, "the creating thread to end")
        running = lambda: [c for c in proc_tree.descendants(parent.pid) if proc_tree.running(c)]  # noqa: E731
        proc_tree.wait_until(lambda: not running(), GONE_S, "the child to be killed")
        assert parent.poll() is None  # the parent itself lives on
    finally:
        parent.kill()
        parent.wait()


GRANDPARENT = textwrap.dedent(
    """
    import os, subprocess, sys, time
    ready, top = sys.argv[1], os.getpid()
    grandchild = (
        "import time; from base.lifeline import die_with_parent; "
        f"print(die_with_parent({top}), flush=True); open({ready!r}, 'w').close(); time.sleep(600)"
    )
    middle = f"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', {grandchild!r}]); time.sleep(600)"
    subprocess.Popen([sys.executable, "-c", middle])
    time.sleep(600)
    """
)


def test_an_ancestor_that_is_not_the_parent_is_followed_by_its_pid(tmp_path):
    """Like a ``forkserver`` worker: its parent is another process; it follows the pid it was given."""
    ready = tmp_path / "ready"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    top = subprocess.Popen([sys.executable, "-c", GRANDPARENT, str(ready)], env=env, stdout=subprocess.DEVNULL)
    tree: list = []
    try:
        proc_tree.wait_until(ready.exists, STARTED_S, "the grandchild to arm its guard")
        tree = proc_tree.descendants(top.pid)
        middle = [i for i in tree if i[0] in proc_tree.children(top.pid)]
        grandchild = [i for i in tree if i not in middle]
        assert len(middle) == 1 and len(grandchild) == 1
        assert proc_tree.survivors(grandchild, 4 * WATCHDOG_POLL_S) != []  # its ancestor lives: so does it
        top.kill()
        top.wait()
        assert proc_tree.survivors(grandchild, GONE_S) == []
        assert proc_tree.survivors(middle, 0) != []  # the middle one has no guard: the grandchild did it alone
    finally:
        top.kill()
        top.wait()
        proc_tree.kill_all(tree, signal.SIGKILL)
