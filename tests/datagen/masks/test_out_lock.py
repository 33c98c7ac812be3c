"""The output folder's lock (datagen/masks/out_lock.py)."""

import subprocess
import sys

import pytest

from datagen.masks.out_lock import OutputFolderBusy, hold_out_lock
from workflows.errors import WorkflowError


def test_one_holder_at_a_time_and_released_on_exit(tmp_path):
    out = tmp_path / "out"
    with hold_out_lock(out) as path:
        assert path == out / ".lock"
        with pytest.raises(OutputFolderBusy, match="in use"):
            with hold_out_lock(out):
                pass
    with hold_out_lock(out):  # released
        pass
    assert issubclass(OutputFolderBusy, WorkflowError)  # the CLIs turn it into exit code 2


def test_a_dead_holder_leaves_no_lock(tmp_path):
    code = "import os, sys; from datagen.masks.out_lock import hold_out_lock\n"
    code += f"with hold_out_lock({str(tmp_path)!r}): os._exit(3)"
    assert subprocess.run([sys.executable, "-c", code], env=None).returncode == 3
    with hold_out_lock(tmp_path):
        pass
