"""`monorec train` with loader workers, as a user runs it: no orphans after a SIGKILL, no hang on a stopped worker.

* SIGKILL of the command leaves none of its processes (the loader workers)
  after 10 s; their pids are read from /proc before the kill;
* a loader worker stopped by SIGSTOP fails the run (exit != 0) within
  ``data.loader_timeout_s``, with a message naming that worker's pid;
* SIGKILL of ``monorec train --nproc 2`` (torchrun's agent) leaves no rank
  and no loader worker after 10 s.

The run is one long epoch (``trainer.steps_per_epoch``), so one loader and
its workers stay for the whole test.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import proc_tree
from helpers.train_fakes import CONFIGS, SMOKE

ROOT = Path(__file__).resolve().parents[3]
STARTUP_S = 180  # torch imports and the first steps on a loaded 2-core machine
GONE_S = 10
TIMEOUT_S = 3  # data.loader_timeout_s of the stopped-worker run
MARGIN_S = 30  # the failing run's exit after the timeout: the kill, the traceback-free message, interpreter exit
LONG_RUN = ("trainer.epochs=1", "trainer.steps_per_epoch=100000", "data.num_workers=2", "trainer.monitor=loss")

pytestmark = pytest.mark.skipif(not proc_tree.available(), reason="needs Linux's /proc")


def _start(out: Path, shards: Path, *overrides: str) -> subprocess.Popen:
    """``monorec train`` of one long epoch; ``overrides`` are ``--set`` values, or options from the first ``--``."""
    options = [o for o in overrides if o.startswith("--")]
    extra = list(overrides[overrides.index(options[0]) :]) if options else []
    sets = [*SMOKE, "init_from=null", *LONG_RUN, *overrides[: len(overrides) - len(extra)]]
    argv = [sys.executable, "-m", "monorec.cli", "train", "--config", str(CONFIGS / "train" / "depth_bootstrap.yaml")]
    argv += ["--shards", str(shards), "--out", str(out), "--no-verify", *(a for s in sets for a in ("--set", s))]
    argv += extra
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env["OMP_NUM_THREADS"] = "1"
    return subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )


def _loader_workers(proc: subprocess.Popen, out: Path) -> list:
    """The run's two loader workers (its children), once training steps are logged."""
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read()
        kids = [k for k in proc_tree.descendants(proc.pid) if k[0] in proc_tree.children(proc.pid)]
        steps = out / "steps.csv"
        if len(kids) == 2 and steps.is_file() and len(steps.read_text().splitlines()) > 2:
            return kids
        time.sleep(0.2)
    raise AssertionError(f"no training steps with 2 loader workers in {STARTUP_S} s")


def test_sigkill_of_monorec_train_leaves_no_process_after_10_s(mask_shards, tmp_path):
    proc = _start(tmp_path / "run", mask_shards)
    tree: list = []
    try:
        _loader_workers(proc, tmp_path / "run")
        tree = proc_tree.descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)  # the command only, not its process group
        proc.wait()
        assert proc_tree.survivors(tree, GONE_S) == []
    finally:
        proc.kill()
        proc.wait()
        proc_tree.kill_all(tree, signal.SIGKILL)


def test_a_stopped_loader_worker_fails_the_run_naming_it_within_the_timeout(mask_shards, tmp_path):
    proc = _start(tmp_path / "run", mask_shards, f"data.loader_timeout_s={TIMEOUT_S}")
    tree: list = []
    try:
        workers = _loader_workers(proc, tmp_path / "run")
        tree = proc_tree.descendants(proc.pid)
        stopped = workers[0][0]
        os.kill(stopped, signal.SIGSTOP)
        try:
            output, _ = proc.communicate(timeout=TIMEOUT_S + MARGIN_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the run did not fail within {TIMEOUT_S + MARGIN_S} s of a stopped loader worker")
        assert proc.returncode != 0
        assert f"(pid {stopped}) gave no batch within the timeout of {TIMEOUT_S} s" in output, output[-3000:]
        assert "(the limit is data.loader_timeout_s)" in output and "Traceback" not in output
        assert proc_tree.survivors(tree, GONE_S) == []  # the stopped worker was killed, the other one stopped
    finally:
        proc.kill()
        proc.wait()
        proc_tree.kill_all(tree, signal.SIGKILL)


def test_sigkill_of_a_torchrun_launch_leaves_no_rank_after_10_s(mask_shards, tmp_path):
    """``monorec train --nproc 2`` is torchrun's agent: SIGKILLed, it stops nothing, the ranks follow it alone."""
    proc = _start(tmp_path / "run", mask_shards, "data.num_workers=1", "data.batch_size=2", "--nproc", "2")
    tree: list = []
    try:
        deadline = time.monotonic() + STARTUP_S
        steps = tmp_path / "run" / "steps.csv"
        while not (steps.is_file() and len(steps.read_text().splitlines()) > 2):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()
            time.sleep(0.2)
        tree = proc_tree.descendants(proc.pid)
        assert len(tree) >= 4, tree  # two ranks, a loader worker each
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc_tree.survivors(tree, GONE_S) == []
    finally:
        proc.kill()
        proc.wait()
        proc_tree.kill_all(tree, signal.SIGKILL)
