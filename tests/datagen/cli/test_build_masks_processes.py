"""`datagen build-masks --workers 2` as a user runs it: its cluster refuses strangers, its processes die with it.

* a ``distributed.Client`` without the run's credentials cannot connect to
  the run's scheduler (TLS with a certificate made for the run; plain TCP to
  the same port fails too);
* SIGKILL of the command alone (not of its process group) leaves none of the
  processes it started after 10 s (the pids are read from /proc before the kill).
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import proc_tree
from helpers.mask_cli import CONFIG

from datagen.synth import synthesize

DATAGEN = Path(sys.executable).parent / "datagen"
SIZE = (64, 128)
FRAMES = 12  # enough work that the run is still going when the test acts
STARTUP_S = 180  # a loaded 2-core machine: the cluster's workers import torch
GONE_S = 10
REFUSED_TIMEOUT_S = 5
ADDRESS = re.compile(r"LocalCluster: 2 worker processes x 1 thread at ((?:tls|tcp)://127\.0\.0\.1:\d+)")

pytestmark = pytest.mark.skipif(not proc_tree.available(), reason="needs Linux's /proc")


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synth_procs")
    synthesize(root, frames=FRAMES, seed=3, size=SIZE)
    return root


def _start(synth: Path, out: Path, log: Path) -> subprocess.Popen:
    argv = [DATAGEN, "build-masks", "--config", CONFIG, "--dataset", synth, "--sequences", "00", "--out", out]
    argv += ["--device", "cpu", "--set", f"data.target_size=[{SIZE[0]},{SIZE[1]}]", "--workers", "2"]
    with open(log, "w") as sink:
        return subprocess.Popen(list(map(str, argv)), stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)


def _address(proc: subprocess.Popen, log: Path) -> str:
    """The scheduler address the command prints once its cluster runs."""
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        found = ADDRESS.search(log.read_text())
        if found:
            return found.group(1)
        assert proc.poll() is None, log.read_text()
        time.sleep(0.1)
    raise AssertionError(f"no cluster address in {STARTUP_S} s:\n{log.read_text()}")


def _stop(proc: subprocess.Popen, tree: list) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    proc_tree.kill_all(tree, signal.SIGKILL)


def test_a_client_without_the_runs_credentials_cannot_connect(synth, tmp_path):
    from distributed import Client
    from distributed.security import Security

    proc = _start(synth, tmp_path / "out", tmp_path / "log")
    tree: list = []
    try:
        address = _address(proc, tmp_path / "log")
        tree = proc_tree.descendants(proc.pid)
        for target, security in (
            (address, None),  # no certificate
            (address, Security.temporary()),  # a certificate, not the run's
            (address.replace("tls://", "tcp://"), None),  # plain TCP to the same port
        ):
            with pytest.raises(Exception):  # noqa: B017 - any refusal: the connection is what must fail
                Client(target, security=security, timeout=REFUSED_TIMEOUT_S, set_as_default=False)
        assert proc.poll() is None  # the run goes on, undisturbed
    finally:
        _stop(proc, tree)


def test_sigkill_of_the_command_leaves_no_process_after_10_s(synth, tmp_path):
    proc = _start(synth, tmp_path / "out", tmp_path / "log")
    tree: list = []
    try:
        _address(proc, tmp_path / "log")
        tree = proc_tree.descendants(proc.pid)
        assert len(tree) >= 2, tree  # the two workers (and multiprocessing's resource tracker)
        proc.send_signal(signal.SIGKILL)  # the command only: its children are left to their own guards
        proc.wait()
        assert proc_tree.survivors(tree, GONE_S) == []
    finally:
        _stop(proc, tree)
