"""`datagen import-kitti-depth`: a test-made data_depth_annotated.zip into the odometry layout, end to end."""

import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from helpers.depth_archives import (
    DRIVE_07,
    DRIVE_08,
    MIXED_TARGETS,
    UNKNOWN_DRIVE,
    depth_png,
    files_under,
    member_name,
    mixed_members,
    write_archive,
)
from helpers.fakes import write_kitti

from datagen.cli import main

REPO = Path(__file__).resolve().parents[3]
FOLDER = "image_depth_annotated"
MANY = 40  # members of the archive the SIGKILL test interrupts
FSYNC_DELAY_S = 0.1  # per file written: the copy of MANY files takes about 4 s
KILL_AFTER_FILES = 5


def _run(archive: Path, dataset: Path, *extra: str) -> int:
    return main(["import-kitti-depth", "--archive", str(archive), "--dataset", str(dataset), *extra])


def _expected(members: dict[str, bytes], folder: str = FOLDER) -> dict[str, bytes]:
    return {"sequences/" + target.format(folder=folder): members[name] for name, target in MIXED_TARGETS.items()}


def _depth_files(dataset: Path) -> dict[str, bytes]:
    return {k: v for k, v in files_under(dataset).items() if FOLDER in k}


def test_both_parts_become_odometry_files_with_the_archives_bytes(tmp_path, capsys):
    members = mixed_members()
    archive = write_archive(tmp_path / "data_depth_annotated.zip", members)
    dataset = write_kitti(tmp_path / "ds", seq="07", frames=range(10))
    assert _run(archive, dataset) == 0
    assert _depth_files(dataset) == _expected(members)
    with zipfile.ZipFile(archive) as zf:  # the archive's own bytes, read back independently
        for name, target in MIXED_TARGETS.items():
            assert (dataset / "sequences" / target.format(folder=FOLDER)).read_bytes() == zf.read(name)
    out = capsys.readouterr().out
    assert f"sequence 08 (train/{DRIVE_08}_sync -> {dataset}/sequences/08/{FOLDER})" in out
    assert out.startswith(f"archive {archive}: 14 depth PNGs, 8 of them left-camera frames of a sequence\n")
    assert "  frames        0 .. 4070 (raw 1100 .. 5170)" in out
    assert "  frames        5 .. 7 (raw 5 .. 7)" in out
    assert f"sequence 07 (val/{DRIVE_07}_sync" in out
    assert "  without GT    7 of 10 images (image_2): 0-4 8-9" in out
    assert "  without GT    no images in image_2/ to compare with" in out
    assert "skipped       2 image_03 files (right camera)" in out
    assert "skipped       2 files outside their sequence's raw frames (08: raw 1099 5171)" in out
    assert f"skipped       2 files of drives not in the odometry table: {UNKNOWN_DRIVE} (2)" in out
    assert "no depth in the archive for sequence(s) 01 02 03 04 05 06 09 10" in out
    assert out.rstrip().endswith(
        "ok: 8 depth PNGs in " + f"{dataset}/sequences/<seq>/{FOLDER} (8 written, 0 already there)"
    )
    # the readers find it where data.gt_depth_dir says
    assert main(["check", "--dataset", str(dataset), "--sequences", "07"]) == 0
    assert "GT depth      3 of 10 frames (image_depth_annotated)" in capsys.readouterr().out


def test_a_rerun_writes_nothing_and_says_so(tmp_path, capsys):
    members = mixed_members()
    archive = write_archive(tmp_path / "depth.zip", members)
    dataset = tmp_path / "ds"
    dataset.mkdir()
    assert _run(archive, dataset) == 0
    stamps = {p: p.stat().st_mtime_ns for p in dataset.rglob("*.png")}
    capsys.readouterr()
    assert _run(archive, dataset) == 0
    assert {p: p.stat().st_mtime_ns for p in dataset.rglob("*.png")} == stamps
    assert "(0 written, 8 already there)" in capsys.readouterr().out


def test_the_folder_option_names_the_depth_folder(tmp_path):
    members = mixed_members()
    archive = write_archive(tmp_path / "depth.zip", members)
    dataset = tmp_path / "ds"
    dataset.mkdir()
    assert _run(archive, dataset, "--folder", "depth_improved") == 0
    assert files_under(dataset) == _expected(members, "depth_improved")


def _not_a_zip(path: Path) -> Path:
    path.write_bytes(b"\x89PNG\r\n\x1a\n not a zip")
    return path


def _zip_of_another_layout(path: Path) -> Path:
    return write_archive(path, {"sequences/07/image_depth_annotated/000005.png": depth_png(0)})


def _zip_slip(path: Path) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in mixed_members().items():
            zf.writestr(name, data)
        zf.writestr(f"train/{DRIVE_07}_sync/../../../../outside.png", depth_png(1))
    return path


def _velodyne_zip(path: Path) -> Path:
    return write_archive(path, {member_name("train", DRIVE_07, 5).replace("groundtruth", "velodyne_raw"): b""})


def _tree(root: Path) -> dict[str, bytes]:
    """Every path under ``root``: files with their bytes, folders as None."""
    return {p.relative_to(root).as_posix(): p.read_bytes() if p.is_file() else None for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize(
    "make, message",
    [
        (_not_a_zip, "not a zip archive"),
        (_zip_of_another_layout, "member 'sequences/07/.*' is not in the layout of KITTI's data_depth_annotated.zip"),
        (_zip_slip, "member name '.*/outside.png' would leave the dataset folder"),
        (_velodyne_zip, "velodyne_raw.*is not in the layout"),
    ],
    ids=["not-a-zip", "other-layout", "zip-slip", "velodyne-archive"],
)
def test_a_bad_archive_exits_2_and_writes_nothing(tmp_path, capsys, make, message):
    archive = make(tmp_path / "data_depth_annotated.zip")
    work = tmp_path / "work"
    dataset = write_kitti(work / "ds", seq="07", frames=range(3))
    before = _tree(work)
    assert _run(archive, dataset) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {archive}: ") and re.search(message, err), err
    assert _tree(work) == before  # no file and no folder created (the zip slip's target included)


@pytest.mark.parametrize("folder", ["../elsewhere", "a/b", ".."])
def test_a_folder_that_is_not_plain_exits_2(tmp_path, capsys, folder):
    archive = write_archive(tmp_path / "depth.zip", mixed_members())
    dataset = tmp_path / "ds"
    dataset.mkdir()
    assert _run(archive, dataset, "--folder", folder) == 2
    assert "is not a plain folder name" in capsys.readouterr().err
    assert files_under(tmp_path / "ds") == {}


def test_a_missing_dataset_exits_2_and_creates_nothing(tmp_path, capsys):
    archive = write_archive(tmp_path / "depth.zip", mixed_members())
    assert _run(archive, tmp_path / "missing") == 2
    assert "dataset folder not found" in capsys.readouterr().err
    assert not (tmp_path / "missing").exists()


# Slows the fsync of each file written (not of its folder): the temporary file stands most of the time.
INJECT_SLOW_FSYNC = """
import os, stat, sys, time
real = os.fsync
def fsync(fd):
    if stat.S_ISREG(os.fstat(fd).st_mode):
        time.sleep(float(os.environ["FSYNC_DELAY_S"]))
    return real(fd)
os.fsync = fsync
from datagen.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _many_members() -> dict[str, bytes]:
    return {member_name("val", DRIVE_07, raw): depth_png(raw, size=(30, 40)) for raw in range(MANY)}


def test_killed_mid_import_a_rerun_completes_with_the_archives_bytes(tmp_path, capsys):
    members = _many_members()
    archive = write_archive(tmp_path / "depth.zip", members)
    dataset = tmp_path / "ds"
    dataset.mkdir()
    script = tmp_path / "slow_fsync.py"
    script.write_text(INJECT_SLOW_FSYNC)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    env["FSYNC_DELAY_S"] = str(FSYNC_DELAY_S)
    argv = [sys.executable, str(script), "import-kitti-depth", "--archive", str(archive), "--dataset", str(dataset)]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    target = dataset / "sequences" / "07" / FOLDER
    deadline = time.monotonic() + 120
    try:
        # killed while a file is half-way: some files done, one temporary file standing
        while len(list(target.glob("0*.png"))) < KILL_AFTER_FILES or not list(target.glob(".*.tmp.png")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the import did not start writing"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    done = sorted(p.name for p in target.glob("0*.png"))
    assert KILL_AFTER_FILES <= len(done) < MANY
    assert list(target.glob(".*.tmp.png")), "the kill left no temporary file to clean up"
    for name in done:  # whatever is under a final name is complete
        raw = int(name[:-4])
        assert (target / name).read_bytes() == members[member_name("val", DRIVE_07, raw)]

    capsys.readouterr()
    assert _run(archive, dataset) == 0
    assert f"({MANY - len(done)} written, {len(done)} already there)" in capsys.readouterr().out
    with zipfile.ZipFile(archive) as zf:
        expected = {f"sequences/07/{FOLDER}/{r:06d}.png": zf.read(member_name("val", DRIVE_07, r)) for r in range(MANY)}
    assert files_under(dataset) == expected  # every file, no temporary file left


def test_the_command_needs_neither_torch_nor_dask():
    code = (
        "import sys; from datagen.cli import build_parser; build_parser('import-kitti-depth'); "
        "import datagen.cli.import_kitti_depth, datagen.kitti_import.copy_depth; "
        "print(sorted(m for m in ('torch', 'torchvision', 'dask', 'distributed') if m in sys.modules))"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
