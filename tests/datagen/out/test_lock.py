"""The lock on OUT: one command at a time, the holder named, released with its process."""

import os
import subprocess
import sys

import pytest

from datagen.out.lock import OutputFolderBusy, hold_out_lock
from datagen.out.names import lock_path
from workflows.errors import WorkflowError


def test_a_second_holder_is_refused_with_the_holder_named(tmp_path):
    out = tmp_path / "out"
    with hold_out_lock(out) as path:
        assert path == lock_path(out) == out / ".lock"
        with pytest.raises(OutputFolderBusy) as err:
            with hold_out_lock(out):
                pass
        assert isinstance(err.value, WorkflowError)  # exit code 2 in the CLI
        assert str(path) in str(err.value) and f"pid {os.getpid()}" in str(err.value)
    with hold_out_lock(out):  # released
        pass


def test_another_process_holding_it_is_seen(tmp_path):
    out = tmp_path / "out"
    code = (
        "import sys, time; from pathlib import Path; from datagen.out.lock import hold_out_lock\n"
        f"with hold_out_lock(Path({str(out)!r})):\n    print('held', flush=True); sys.stdin.read()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(OutputFolderBusy, match=f"pid {proc.pid}"):
            with hold_out_lock(out):
                pass
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)
    with hold_out_lock(out):  # its process ended: free
        pass
