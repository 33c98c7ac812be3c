"""SIGKILL of the whole run (every process of its group), then the same command again."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from helpers.dask_helpers import POLL_S, FinalNameWatch, kill_group, start_session
from wf_support import SEQ, TOY_RUN, output_files

from base.files import temp_path_for
from workflows.cache import read_manifest

RUN_TIMEOUT_S = 180
RESULTS_BEFORE_KILL = 3  # depth results on disk when the run is killed


def test_sigkill_then_the_same_command_finishes_with_identical_outputs(reference, tmp_path):
    dataset, expected = reference
    out = tmp_path / "out"
    work = out / ".work"
    cmd = [sys.executable, str(TOY_RUN), "--dataset", str(dataset), "--sequences", SEQ, "--out", str(out)]
    cmd += ["--workers", "2", "--slow", "depth=0.4", "--state-dir", str(tmp_path / "state")]
    with FinalNameWatch(tmp_path) as watch:
        proc = start_session(cmd, log=tmp_path / "killed-run.log")
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while len(list((work / SEQ / "depth").glob("*.npz"))) < RESULTS_BEFORE_KILL:
            assert proc.poll() is None, (tmp_path / "killed-run.log").read_text()
            assert time.monotonic() < deadline, "the run made no progress"
            time.sleep(POLL_S)
        kill_group(proc)  # the client, the scheduler, nannies and workers
        assert not (out / "run-report.json").exists(), "killed too late: the run had finished"
        done_before = {p: p.stat().st_mtime_ns for p in work.rglob("*.npz") if not p.name.startswith(".")}
        # what a writer killed mid-file leaves behind (may or may not have happened above)
        leftover = temp_path_for(work / SEQ / "depth" / "000099-0000.npz")
        leftover.write_bytes(b"PK\x03\x04 partial")

        again = subprocess.run(cmd, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
        assert again.returncode == 0, again.stderr
    assert watch.bad == [] and watch.reads > 0
    assert output_files(out) == expected
    assert not leftover.exists()
    report = json.loads((out / "run-report.json").read_text())
    assert report["status"] == "ok" and report["removed_temp_files"] >= 1
    # finished work survived the kill and was not redone
    recomputed = {work / t["path"] for t in read_manifest(work)["tasks"] if t["status"] == "computed" and t["path"]}
    assert not recomputed & set(done_before)
    assert {p: p.stat().st_mtime_ns for p in done_before} == done_before
    assert not [p for p in work.rglob(".*") if p.name != ".lock"]  # no temporary files remain
