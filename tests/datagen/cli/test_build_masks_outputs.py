"""`datagen build-masks`: OUT is checked against OUT/record.json, not trusted.

Another config then the first again, damaged and deleted outputs, the
leftovers of a failed run, a corrupt stage cache, a full disk, bad sequence
names, file modes and the lock on OUT. Each case compares OUT with a clean
run's bytes.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.dask_helpers import output_files
from helpers.mask_cli import CONFIG, SMALL, build

SEQ = "00"
B_CONFIG = ["--set", "match.moving_ratio_threshold=0.99", "--set", "moving.min_votes=3"]
REPO = Path(__file__).resolve().parents[3]
TMPFS_BYTES = 1 << 20  # small enough that the 5-frame run fills it mid-way
ENOSPC_AFTER_FSYNCS = 12  # injected variant: writes that succeed before the disk is "full"


def _masks(out: Path) -> dict[str, bytes]:
    """mvobj_mask/*.npy, index_mask.json and aux/* of sequence 00."""
    return output_files(out, "sequences")


def _summary(out: Path) -> dict:
    doc = json.loads((out / "summary.json").read_text())
    return {k: doc[k] for k in ("frames", "instances", "accepted", "static", "undecided")} | {
        "config_hash": doc["info"]["config_hash"],
        "status": doc["info"]["status"],
    }


def _copy_run(small_masks: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(small_masks, out)  # keeps mtimes; the dataset path (in the keys) is the same
    return out


def _report(out: Path) -> dict:
    return json.loads((out / "run-report.json").read_text())


def test_config_a_then_b_then_a_gives_a_bytes_and_a_summary(small_synth, small_masks, tmp_path):
    out = _copy_run(small_masks, tmp_path)
    assert build(small_synth, out, *B_CONFIG) == 0
    b_masks, b_summary = _masks(out), _summary(out)
    assert b_masks != _masks(small_masks) and b_summary["config_hash"] != _summary(small_masks)["config_hash"]
    assert build(small_synth, out) == 0
    assert _masks(out) == _masks(small_masks)
    assert _summary(out) == _summary(small_masks)
    rerun = {(r["stage"], r["frame"]) for r in _report(out)["rerun"]}
    assert rerun == {("export", f) for f in range(5)} | {("index", None)}  # cached, but OUT held B's


def test_ignore_masks_are_recorded_and_removed_with_the_option(small_synth, small_masks, tmp_path):
    out = _copy_run(small_masks, tmp_path)
    # A high evidence minimum leaves instances undecided at this size, so the ignore masks are not all empty.
    on = ["--set", "export.ignore_mask=true", "--set", "moving.min_evidence_pixels=60"]
    assert build(small_synth, out, *on) == 0
    ignore = {f"sequences/{SEQ}/mvobj_ignore/{f:06d}.npy" for f in range(5)}
    record = json.loads((out / "record.json").read_text())["files"]
    assert ignore <= set(record) and all((out / name).is_file() for name in ignore)
    assert {(record[n]["stage"], record[n]["frame"]) for n in ignore} == {("export", f) for f in range(5)}
    assert any(np.load(out / name).any() for name in ignore)
    fresh = tmp_path / "fresh"
    assert build(small_synth, fresh, *on) == 0
    assert _masks(out) == _masks(fresh)  # the same bytes as a clean run with the option on
    # off again (the evidence minimum stays): the ignore masks leave OUT and its record
    assert build(small_synth, out, *on[2:]) == 0
    record = json.loads((out / "record.json").read_text())["files"]
    assert not ignore & set(record) and not any((out / name).exists() for name in ignore)
    clean = tmp_path / "clean"
    assert build(small_synth, clean, *on[2:]) == 0
    assert _masks(out) == _masks(clean)


def test_truncated_and_deleted_outputs_are_rewritten(small_synth, small_masks, tmp_path, capsys):
    out = _copy_run(small_masks, tmp_path)
    seq = out / "sequences" / SEQ
    mask = seq / "mvobj_mask" / "000003.npy"
    mask.write_bytes(mask.read_bytes()[:50])
    (seq / "index_mask.json").unlink()
    capsys.readouterr()
    assert build(small_synth, out) == 0
    assert _masks(out) == _masks(small_masks)
    assert {(r["stage"], r["frame"]) for r in _report(out)["rerun"]} == {("export", 3), ("index", None)}
    assert "000003.npy is 50 bytes" in capsys.readouterr().err
    # the same size, other bytes: sizes do not show it, --verify does
    aux = seq / "aux" / "000001.json"
    aux.write_bytes(aux.read_bytes().replace(b'"sequence": "00"', b'"sequence": "99"'))
    assert build(small_synth, out) == 0 and _masks(out) != _masks(small_masks)
    assert build(small_synth, out, "--verify") == 0
    assert _masks(out) == _masks(small_masks)
    assert [(r["stage"], r["frame"]) for r in _report(out)["rerun"]] == [("export", 1)]


def test_the_leftovers_of_a_failed_forced_run_are_rewritten(small_synth, tmp_path):
    dataset = tmp_path / "ds"
    shutil.copytree(small_synth, dataset)
    out = tmp_path / "out"
    assert build(dataset, out) == 0
    good, good_summary = _masks(out), _summary(out)
    image = dataset / "sequences" / SEQ / "image_2" / "000002.png"
    saved = tmp_path / "000002.png"
    shutil.copy2(image, saved)
    image.write_bytes(image.read_bytes()[:200])  # decoding fails mid-run
    assert build(dataset, out, "--force", "depth") == 1
    index = json.loads((out / "sequences" / SEQ / "index_mask.json").read_text())
    assert len(index) < 5  # the failed run's index lists fewer frames
    assert _summary(out)["status"] == "failed"  # a run with a failed frame never says ok
    shutil.copy2(saved, image)  # the image back, with its old mtime: the cache from the first run is valid again
    assert build(dataset, out) == 0
    assert _masks(out) == good and _summary(out) == good_summary
    rerun = {(r["stage"], r["frame"]) for r in _report(out)["rerun"]}
    assert ("index", None) in rerun and len(rerun) > 1  # the partial and the missing frames too


def test_a_corrupt_stage_cache_entry_is_recomputed_once(small_synth, tmp_path, capsys):
    out = tmp_path / "out"
    assert build(small_synth, out) == 0
    work = out / ".work" / SEQ
    (depth,) = (work / "depth").glob("000002-*.npz")
    depth.write_bytes(depth.read_bytes()[:1000])  # truncated
    (moving,) = (work / "moving").glob("000003-*.npz")
    data = bytearray(moving.read_bytes())
    data[len(data) // 2] ^= 0x10  # a bit flip
    moving.write_bytes(bytes(data))
    # a threshold of match makes match read every moving result, and one of moving makes moving read depth
    change = ["--set", "match.moving_ratio_threshold=0.6", "--set", "moving.depth_ratio_threshold=1.7"]
    proc = _run_cli(small_synth, out, *change)
    assert proc.returncode == 0, proc.stderr
    report = _report(out)
    assert {(r["stage"], r["frame"]) for r in report["repaired"]} == {("depth", 2)}
    assert "corrupt cache entr" in proc.stderr and report["failures"] == []
    from workflows.cache import verify_entry

    verify_entry(depth)
    fresh = tmp_path / "fresh"
    assert build(small_synth, fresh, *change) == 0
    assert _masks(out) == _masks(fresh)
    # back to the first config: match reads the cached moving results, and moving of 3 is damaged
    capsys.readouterr()
    assert build(small_synth, out, "--set", "match.moving_ratio_threshold=0.6") == 0
    assert {(r["stage"], r["frame"]) for r in _report(out)["repaired"]} == {("moving", 3)}
    assert "repaired" in capsys.readouterr().out
    verify_entry(moving)


def _run_cli(
    dataset: Path, out: Path, *extra: str, script: Path | None = None, env=None
) -> subprocess.CompletedProcess:
    """``datagen build-masks --workers 0`` in a child process (crash-prone cases); ``script`` wraps it."""
    argv = ["build-masks", "--config", CONFIG, "--dataset", str(dataset), "--sequences", SEQ, "--out", str(out)]
    argv += ["--workers", "0", "--device", "cpu", *SMALL, *extra]
    code = ["-c", "import sys; from datagen.cli import main; sys.exit(main(sys.argv[1:]))"]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")]), **(env or {})}
    return subprocess.run(
        [sys.executable, *([str(script)] if script else code), *argv],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
    )


INJECT_ENOSPC = """
import errno, os, sys
budget = [int(os.environ["ENOSPC_AFTER"])]
real = os.fsync
def fsync(fd):
    budget[0] -= 1
    if budget[0] < 0:
        raise OSError(errno.ENOSPC, "No space left on device")
    return real(fd)
os.fsync = fsync
from datagen.cli import main
sys.exit(main(sys.argv[1:]))
"""


@contextlib.contextmanager
def _small_disk(folder: Path):
    """A tmpfs of TMPFS_BYTES at ``folder``; yields a function that grows it, or None where mounting is refused."""
    folder.mkdir(parents=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={TMPFS_BYTES}", "tmpfs", str(folder)], capture_output=True
    )
    if mounted.returncode != 0:
        yield None
        return
    try:
        yield lambda: subprocess.run(["mount", "-o", "remount,size=64m", str(folder)], check=True)
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def _no_partial_files(out: Path) -> None:
    """No temporary file anywhere; every final name holds a complete file."""
    from workflows.cache import verify_entry

    assert not [p for p in out.rglob("*.tmp*")], "a temporary file was left"
    for p in out.rglob("*"):
        if p.suffix == ".npy":
            np.load(p)
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".npz" and ".work" in p.parts:
            verify_entry(p)


def test_a_full_disk_exits_1_naming_the_file_and_a_rerun_gives_the_same_bytes(small_synth, small_masks, tmp_path):
    disk = tmp_path / "disk"
    out = disk / "out"
    with _small_disk(disk) as grow:
        if grow is not None:
            variant = f"tmpfs of {TMPFS_BYTES} bytes"
            proc = _run_cli(small_synth, out)
        else:
            variant = f"injected ENOSPC after {ENOSPC_AFTER_FSYNCS} fsyncs"
            script = tmp_path / "inject.py"
            script.write_text(INJECT_ENOSPC)
            proc = _run_cli(small_synth, out, script=script, env={"ENOSPC_AFTER": str(ENOSPC_AFTER_FSYNCS)})
        print(f"disk-full variant: {variant}")
        assert proc.returncode == 1, proc.stdout + proc.stderr
        text = proc.stdout + proc.stderr
        assert "Traceback" not in proc.stderr
        # errno and the file: in a failed task's line, or in the command's one error line
        where = re.escape(str(out))
        named = (
            rf"\[Errno 28\] No space left on device: '{where}/"
            rf"|cannot write {where}/\S+: No space left on device \(errno 28, ENOSPC\)"
        )
        assert re.search(named, text), text
        _no_partial_files(out)
        if grow is not None:
            grow()
        again = _run_cli(small_synth, out)
        assert again.returncode == 0, again.stderr
        assert _masks(out) == _masks(small_masks)
        _no_partial_files(out)


# "../sequences/00" is the real sequence by another path: once it got as far as OUT/.work/.lock
@pytest.mark.parametrize("name", ["../x", "../sequences/00", "/tmp/abs", "a/b", ".."])
def test_a_sequence_name_that_is_not_plain_exits_2_and_creates_nothing(small_synth, tmp_path, capsys, name):
    out = tmp_path / "out"
    assert _build_sequence(small_synth, out, name) == 2
    err = capsys.readouterr().err
    assert "not a plain folder name" in err and "Traceback" not in err
    assert not out.exists()


def _build_sequence(dataset: Path, out: Path, name: str) -> int:
    from datagen.cli import main

    argv = ["build-masks", "--config", CONFIG, "--dataset", str(dataset), "--sequences", name, "--out", str(out)]
    return main([*argv, "--workers", "0", "--device", "cpu", *SMALL])


def test_every_file_gets_the_mode_of_the_umask(small_synth, tmp_path):
    out = tmp_path / "out"
    old = os.umask(0o022)
    try:
        assert build(small_synth, out) == 0
    finally:
        os.umask(old)
    named = ["summary.json", "record.json", "run-report.json", f"sequences/{SEQ}/index_mask.json"]
    named += [f"sequences/{SEQ}/mvobj_mask/000000.npy", f"sequences/{SEQ}/aux/000000.json"]
    named += [f"sequences/{SEQ}/aux/000000.png"]
    assert all((out / n).is_file() for n in named)
    modes = {p.relative_to(out).as_posix(): stat.S_IMODE(p.stat().st_mode) for p in out.rglob("*") if p.is_file()}
    assert {n: m for n, m in modes.items() if m != 0o644} == {}


def test_a_second_build_masks_on_the_same_out_with_another_work_dir_is_refused(small_synth, tmp_path, capsys):
    from datagen.out.lock import hold_out_lock

    out = tmp_path / "out"
    with hold_out_lock(out) as lock:  # another command is writing into OUT
        code = build(small_synth, out, "--set", f"workflow.work_dir={tmp_path / 'other-work'}")
    assert code == 2
    err = capsys.readouterr().err
    assert "is in use by another running command" in err and str(lock) in err
    assert not (out / "sequences").exists() and not (tmp_path / "other-work").exists()
