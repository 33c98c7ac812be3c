"""`datagen build-masks` with the real stages (configs/classical.yaml) on the workflow engine.

On one small synthetic sequence: a 2-worker LocalCluster gives the bytes of
``--workers 0``; SIGKILL of the whole process group mid-run, then the same
command, gives the bytes of an uninterrupted run with no partial file ever
under a final name; a threshold change recomputes moving, match and export
only; a worker killed mid-task is replaced; an existing ``dask scheduler``
with two ``dask worker`` processes runs it too; rewriting a dataset file
recomputes the frames that read it. Everything is checked from the outputs
and the cache manifest, never from timings.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.dask_helpers import (
    POLL_S,
    FinalNameWatch,
    executing,
    external_cluster,
    kill_group,
    output_files,
    start_session,
    write_tls_files,
)
from helpers.mask_cli import CONFIG
from PIL import Image

from datagen.cli import main
from datagen.config import load_pipeline_config
from datagen.masks.pipeline import mask_specs
from datagen.synth import synthesize
from workflows.cache import read_manifest
from workflows.chunks import chunks
from workflows.cluster import security_for

REPO = Path(__file__).resolve().parents[3]
TESTS = REPO / "tests"
DATAGEN = Path(sys.executable).parent / "datagen"
SIZE = (96, 192)  # big enough that a kill lands mid-run, small enough for a 2-core machine
FRAMES = 8
SEED = 3
SEQ = "00"
TARGET = ["--set", f"data.target_size=[{SIZE[0]},{SIZE[1]}]"]
RUN_TIMEOUT_S = 300
RESULTS_BEFORE_KILL = 2  # depth results in the cache when the whole run is killed
REWRITTEN = 6  # the frame whose image is rewritten in place
STAGE_KEY = re.compile(r"^(instances|depth|moving|match)-")  # dask keys of frame-stage tasks
ADDRESS = re.compile(r" at (tls://127\.0\.0\.1:\d+)")


def _argv(dataset: Path, out: Path, *extra: str) -> list[str]:
    return [
        "build-masks",
        "--config",
        CONFIG,
        "--dataset",
        str(dataset),
        "--sequences",
        SEQ,
        "--out",
        str(out),
        "--device",
        "cpu",
        *TARGET,
        *extra,
    ]


def _env() -> dict:
    # Worker processes import tests/dask_helpers (``executing``) by name.
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)])}


def _masks(out: Path) -> dict[str, bytes]:
    """mvobj_mask/*.npy, index_mask.json, aux/*.json and previews, by relative path."""
    files = output_files(out, "sequences")
    assert len([k for k in files if k.endswith(".npy")]) == FRAMES
    assert f"sequences/{SEQ}/index_mask.json" in files and f"sequences/{SEQ}/aux/000000.json" in files
    return files


def _frames_by_status(work: Path) -> dict[str, dict[str, set]]:
    """Stage -> status -> frames, from the cache manifest of the last run."""
    out: dict = {}
    for t in read_manifest(work)["tasks"]:
        out.setdefault(t["stage"], {}).setdefault(t["status"], set()).add(t["frame"])
    return out


def _stage_arrays(work: Path, stage: str) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for path in sorted((work / SEQ / stage).glob("[0-9]*.npz")):
        with np.load(path) as data:
            out[path.name] = {k: data[k] for k in data.files}
    return out


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synth_dask")
    synthesize(root, frames=FRAMES, seed=SEED, size=SIZE)
    return root


@pytest.fixture(scope="module")
def reference(synth, tmp_path_factory) -> Path:
    """An uninterrupted ``--workers 0`` run."""
    out = tmp_path_factory.mktemp("reference") / "out"
    assert main(_argv(synth, out, "--workers", "0")) == 0
    return out


def test_two_workers_give_the_in_process_bytes(synth, reference, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(_argv(synth, out, "--workers", "2")) == 0
    err = capsys.readouterr().err
    assert "LocalCluster: 2 worker processes x 1 thread" in err and "dashboard http://127.0.0.1:" in err
    assert _masks(out) == _masks(reference)
    # the torch/OpenCV stages themselves, not only what survives thresholds
    for stage in ("depth", "moving"):
        ours, theirs = _stage_arrays(out / ".work", stage), _stage_arrays(reference / ".work", stage)
        assert ours.keys() == theirs.keys() and len(ours) == FRAMES  # same cache keys
        for name in ours:
            for k in ours[name]:
                np.testing.assert_array_equal(ours[name][k], theirs[name][k], err_msg=f"{stage} {name} {k}")


def test_sigkill_of_the_whole_run_then_the_same_command(synth, reference, tmp_path):
    out = tmp_path / "out"
    work = out / ".work"
    cmd = [DATAGEN, *_argv(synth, out, "--workers", "2")]
    with FinalNameWatch(out.parent) as watch:
        proc = start_session(cmd, log=tmp_path / "killed.log")
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while len(list((work / SEQ / "depth").glob("[0-9]*.npz"))) < RESULTS_BEFORE_KILL:
            assert proc.poll() is None, (tmp_path / "killed.log").read_text()
            assert time.monotonic() < deadline, "the run made no progress"
            time.sleep(POLL_S)
        kill_group(proc)  # the command, its scheduler, nannies and workers
        assert not (out / "run-report.json").exists(), "killed too late: the run had finished"
        before = {p: p.stat().st_mtime_ns for p in work.rglob("[0-9]*.npz")}
        again = subprocess.run(list(map(str, cmd)), capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
        assert again.returncode == 0, again.stderr
    assert watch.bad == [] and watch.reads > 0
    assert _masks(out) == _masks(reference)
    recomputed = {work / t["path"] for t in read_manifest(work)["tasks"] if t["status"] == "computed" and t["path"]}
    assert before and not recomputed & set(before)  # finished work survived and was not redone
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert not [p for p in out.rglob(".*") if p.name != ".lock" and p.name != ".work"]  # no temporary files


def test_a_threshold_change_recomputes_moving_match_and_export_only(synth, reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference, out)  # keeps mtimes: the cache is the reference's
    work = out / ".work"
    kept = {p: p.stat().st_mtime_ns for stage in ("instances", "depth") for p in (work / SEQ / stage).iterdir()}
    assert main(_argv(synth, out, "--workers", "0", "--set", "moving.depth_ratio_threshold=1.7")) == 0
    all_frames = set(range(FRAMES))
    assert _frames_by_status(work) == {
        "instances": {"cached": all_frames},
        "depth": {"cached": all_frames},
        "moving": {"computed": all_frames},
        "links": {"computed": all_frames},  # the match's per-frame summaries
        "tracks": {"computed": {0}},  # and its one chunk of decisions (frames 0 .. 7)
        "match": {"computed": all_frames},
        "export": {"computed": all_frames},
        "index": {"computed": {None}},
    }
    now = {p: p.stat().st_mtime_ns for stage in ("instances", "depth") for p in (work / SEQ / stage).iterdir()}
    assert now == kept  # not rewritten, and no result added beside them


def _kill_a_busy_worker(address: str, security, killed: list, stop: threading.Event) -> None:
    """Kill a worker process while it runs a frame-stage task; record (pid, task keys)."""
    from distributed import Client

    deadline = time.monotonic() + RUN_TIMEOUT_S
    with Client(address, security=security, set_as_default=False, timeout=RUN_TIMEOUT_S) as client:
        while not stop.is_set() and time.monotonic() < deadline:
            for pid, keys in client.run(executing).values():
                busy = [k for k in keys if STAGE_KEY.match(k)]
                if busy:
                    os.kill(pid, signal.SIGKILL)
                    killed.append((pid, busy))
                    return
            time.sleep(POLL_S)


def _tls_options(tls) -> list[str]:
    return ["--tls-ca-file", tls.ca_file, "--tls-cert", tls.cert, "--tls-key", tls.key]


def test_a_worker_killed_mid_task_is_replaced_and_the_run_completes(synth, reference, tmp_path):
    out = tmp_path / "out"
    tls = write_tls_files(tmp_path / "tls")  # the run's cluster speaks TLS: this test's client holds its certificate
    cmd = [DATAGEN, *_argv(synth, out, "--workers", "2", *_tls_options(tls))]
    proc = subprocess.Popen(
        list(map(str, cmd)),
        env=_env(),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    killed: list = []
    stop = threading.Event()

    def follow() -> None:
        """Read the command's stderr; it names its scheduler before any task runs."""
        killer = None
        for line in proc.stderr:
            lines.append(line)
            found = ADDRESS.search(line)
            if found and killer is None:
                killer = threading.Thread(
                    target=_kill_a_busy_worker, args=(found.group(1), security_for(tls), killed, stop), daemon=True
                )
                killer.start()
        if killer is not None:
            killer.join()

    reader = threading.Thread(target=follow, daemon=True)
    reader.start()
    try:
        assert proc.wait(timeout=RUN_TIMEOUT_S) == 0, "".join(lines)
    finally:
        stop.set()
        if proc.poll() is None:
            kill_group(proc)
        reader.join(timeout=RUN_TIMEOUT_S)
    assert killed, "no worker was seen running a stage task:\n" + "".join(lines)
    pid, _ = killed[0]
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # it died mid-task; the Nanny started another and dask rescheduled
    assert _masks(out) == _masks(reference)
    report = (out / "run-report.json").read_text()
    assert '"status": "ok"' in report and '"failures": []' in report


@pytest.fixture(scope="module")
def external_scheduler(tmp_path_factory):
    with external_cluster(tmp_path_factory.mktemp("dask_cli"), workers=2, pythonpath=(REPO,)) as address:
        yield address


def test_run_on_an_existing_scheduler(external_scheduler, synth, reference, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(_argv(synth, out, "--scheduler", external_scheduler)) == 0
    assert f"scheduler {external_scheduler} (2 workers now)" in capsys.readouterr().err
    assert _masks(out) == _masks(reference)


def _rewrite_png(path: Path) -> None:
    """Change one pixel and write the file in place (same path, same inode)."""
    with Image.open(path) as img:
        pixels = np.array(img)
    pixels.flat[0] ^= 1
    Image.fromarray(pixels).save(path)


def _expected(direct: dict[str, set], config) -> dict[str, set]:
    """Frames each frame stage must recompute: those reading the file, then down the stage inputs."""
    hit: dict[str, set] = {}
    for spec in mask_specs(config):
        # A chunk stage counts per frame too: a consumer of frame t is keyed by what the chunk read for t.
        if spec.scope == "sequence":
            continue
        frames = set(direct.get(spec.name, ()))
        for inp in spec.inputs:
            frames |= {
                f for f in range(FRAMES) if any(f + o * config.data.dilation in hit[inp.stage] for o in inp.offsets)
            }
        hit[spec.name] = frames
    return hit


def _chunks_hit(expected: dict[str, set], config) -> set:
    """The first frames of the tracks chunks that recompute: those holding a frame whose inputs changed."""
    spec = next(s for s in mask_specs(config) if s.scope == "chunk")
    return {c[0] for c in chunks(range(FRAMES), spec.chunk_frames) if set(c) & expected[spec.name]}


def _computed(work: Path) -> dict[str, set]:
    """Stage -> frames computed by the last run (stages with none left out)."""
    return {stage: s["computed"] for stage, s in _frames_by_status(work).items() if s.get("computed")}


def test_rewriting_a_dataset_file_recomputes_the_frames_that_read_it(synth, tmp_path):
    dataset, out = tmp_path / "ds", tmp_path / "out"
    shutil.copytree(synth, dataset)
    config = load_pipeline_config(Path(CONFIG), TARGET[1:])
    assert main(_argv(dataset, out, "--workers", "0")) == 0
    work = out / ".work"
    seq = dataset / "sequences" / SEQ

    # the left image of one frame: depth and moving of it and of the frames that read it as a neighbour
    # (the moving stage also as a far frame, moving.far_frames)
    _rewrite_png(seq / "image_2" / f"{REWRITTEN:06d}.png")
    assert main(_argv(dataset, out, "--workers", "0")) == 0
    readers = {REWRITTEN - 1, REWRITTEN, REWRITTEN + 1} & set(range(FRAMES))
    far = max(1, config.moving.far_frames)
    far_readers = set(range(REWRITTEN - far, REWRITTEN + far + 1)) & set(range(FRAMES))
    expected = _expected({"depth": readers, "moving": far_readers}, config)
    assert expected["instances"] == set()
    if REWRITTEN - far - config.match.track_frames > 0:
        assert min(expected["match"]) > 0  # frame 0 is untouched
    frame_stages = ("depth", "moving", "links", "match", "export")
    assert _computed(work) == {
        **{s: expected[s] for s in frame_stages},
        "tracks": _chunks_hit(expected, config),
        "index": {None},
    }

    # an instance PNG: that frame's instances, then what consumes them
    _rewrite_png(seq / "instances" / "000002.png")
    assert main(_argv(dataset, out, "--workers", "0")) == 0
    expected = _expected({"instances": {2}}, config)
    assert _computed(work) == {
        **{s: expected[s] for s in ("instances", "moving", "links", "match", "export") if expected[s]},
        "tracks": _chunks_hit(expected, config),
        "index": {None},
    }

    # the poses (every frame reads them): all depth and moving, no instances
    poses = dataset / "poses" / f"{SEQ}.txt"
    stat = poses.stat()
    os.utime(poses, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))
    assert main(_argv(dataset, out, "--workers", "0")) == 0
    computed = _computed(work)
    assert computed["depth"] == computed["moving"] == set(range(FRAMES)) and "instances" not in computed
