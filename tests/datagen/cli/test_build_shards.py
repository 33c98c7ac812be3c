"""`datagen build-shards`: options, exit codes, the dask fan-out, bad input, a full disk, the real KITTI frames."""

from __future__ import annotations

import errno
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.shard_fakes import fake_dataset, write_masks
from PIL import Image

from base.files import TEMP_FILE, sha256_file
from datagen.cli import main
from monorec import data as contract

TINY = ["--set", "data.target_size=[32,64]"]


def _args(root, out, *extra):
    return ["build-shards", "--dataset", str(root), "--sequences", "00", "--out", str(out), *TINY, *extra]


def test_in_process_build_prints_summary(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(5), gt=(1,))
    masks = write_masks(tmp_path / "masks", "00", range(5), moving=(2,))
    assert main(_args(root, tmp_path / "out", "--masks", str(masks), "--samples-per-shard", "2", "--workers", "0")) == 0
    out = capsys.readouterr().out
    assert "shards        2 in" in out and "(2 written, 0 kept)" in out
    assert "samples       3 (1 with a moving object)" in out and "manifest.json" in out
    m = contract.load_manifest(tmp_path / "out")
    assert m["config"]["shards"]["samples_per_shard"] == 2
    assert main(_args(root, tmp_path / "out", "--masks", str(masks), "--samples-per-shard", "2", "--workers", "0")) == 0
    assert "(0 written, 2 kept)" in capsys.readouterr().out
    assert (
        main(
            _args(
                root,
                tmp_path / "out",
                "--masks",
                str(masks),
                "--samples-per-shard",
                "2",
                "--workers",
                "0",
                "--force",
                "shards",
            )
        )
        == 0
    )
    assert "(2 written, 0 kept)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--force", "moving"], "build-shards has one stage, 'shards'"),
        (["--scheduler", "localhost:8786"], "--scheduler must look like tcp://HOST:PORT"),
    ],
)
def test_bad_cluster_options_exit_2(tmp_path, capsys, extra, message):
    root = fake_dataset(tmp_path, range(3))
    assert main(_args(root, tmp_path / "out", "--no-masks", *extra)) == 2
    assert message in capsys.readouterr().err


def test_two_dask_workers_equal_in_process(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(6), sparse=(2,))
    assert main(_args(root, tmp_path / "a", "--no-masks", "--samples-per-shard", "1", "--workers", "0")) == 0
    assert main(_args(root, tmp_path / "b", "--no-masks", "--samples-per-shard", "1", "--workers", "2")) == 0
    a, b = contract.load_manifest(tmp_path / "a"), contract.load_manifest(tmp_path / "b")
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]] and len(a["shards"]) == 4
    assert a["samples"] == b["samples"]


def test_missing_masks_exit_2_naming_the_file(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4))
    masks = write_masks(tmp_path / "masks", "00", [0, 1, 3])
    assert main(_args(root, tmp_path / "out", "--masks", str(masks), "--workers", "0")) == 2
    err = capsys.readouterr().err
    assert "sequences/00/mvobj_mask/000002.npy" in err and "--no-masks" in err
    assert not (tmp_path / "out").exists()


def test_masks_of_another_size_exit_2_before_the_shard_folder_exists(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4))
    masks = write_masks(tmp_path / "masks", "00", range(4), hw=(64, 128))  # another build-masks target_size
    assert main(_args(root, tmp_path / "out", "--masks", str(masks), "--workers", "0")) == 2
    err = capsys.readouterr().err
    first = masks / "sequences" / "00" / "mvobj_mask" / "000001.npy"  # keyframe 1: the first sample
    assert err == (
        f"error: {first}: mask has shape (64, 128), the target size (data.target_size) is (32, 64): masks of another "
        "size come from another build-masks config (rebuild them, or set the same data.target_size)\n"
    )
    assert not (tmp_path / "out").exists()


def test_masks_or_no_masks_required(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(3))
    with pytest.raises(SystemExit) as exit_:
        main(_args(root, tmp_path / "out"))
    assert exit_.value.code == 2 and "--masks" in capsys.readouterr().err


def test_bad_dataset_exit_2(tmp_path, capsys):
    assert main(_args(tmp_path / "nowhere", tmp_path / "out", "--no-masks", "--workers", "0")) == 2
    assert "dataset folder not found" in capsys.readouterr().err


def test_real_kitti_example(kitti_example, tmp_path, capsys):
    args = [
        "build-shards",
        "--dataset",
        str(kitti_example),
        "--sequences",
        "07",
        "--no-masks",
        "--out",
        str(tmp_path / "out"),
        "--workers",
        "0",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "samples       1 (0 with a moving object); built without masks" in out
    m = contract.load_manifest(tmp_path / "out")
    assert [(s["sequence"], s["frame_id"], s["has_gt_depth"]) for s in m["samples"]] == [("07", 169, True)]


# ------------------------------------------------------------ bad input: exit 2, nothing created


@pytest.mark.parametrize("name", ["../outside", "/etc", "a/b", ".."])
def test_a_sequence_name_that_is_a_path_exits_2_before_anything_is_created(tmp_path, capsys, name):
    root = fake_dataset(tmp_path, range(4))
    args = ["build-shards", "--dataset", str(root), "--sequences", "00", name, "--out", str(tmp_path / "out")]
    assert main([*args, *TINY, "--no-masks", "--workers", "0"]) == 2
    assert "is not a plain folder name" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_undecodable_calibration_exits_2_naming_the_file(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4))
    (root / "sequences/00/calib.txt").write_bytes(bytes(range(128, 256)) * 8)
    assert main(_args(root, tmp_path / "out", "--no-masks", "--workers", "0")) == 2
    err = capsys.readouterr().err
    assert "sequences/00/calib.txt: calibration file is not UTF-8 text" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_eight_bit_depth_png_exits_2_before_anything_is_written(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4), gt=(1, 2))
    Image.fromarray(np.full((40, 100), 9, np.uint8)).save(root / "sequences/00/image_depth_annotated/000002.png")
    assert main(_args(root, tmp_path / "out", "--no-masks", "--workers", "0")) == 2
    assert "image_depth_annotated/000002.png: depth PNG is 8-bit" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_decode_failure_mid_run_names_the_file_and_exits_1(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(6))
    image = root / "sequences/00/image_3/000003.png"
    image.write_bytes(image.read_bytes()[:300])  # the header is intact: planning passes, decoding fails
    assert main(_args(root, tmp_path / "out", "--no-masks", "--samples-per-shard", "2", "--workers", "0")) == 1
    err = capsys.readouterr().err
    assert "error: 1 of 2 shards failed" in err
    assert "shard-00001.h5: DatasetError: " in err and "image_3/000003.png: cannot decode image of frame 3" in err
    assert sorted(p.name for p in (tmp_path / "out").glob("shard-*")) == ["shard-00000.h5"]


# ------------------------------------------------------------------ a full disk (subprocesses)

REPO = Path(__file__).resolve().parents[3]
CLI = "import sys; from datagen.cli import main; sys.exit(main(sys.argv[1:]))"
SUBPROCESS_TIMEOUT_S = 300
SMALL_FILES_BYTES = 16 * 1024  # tmpfs pages of the two shards' engine records


def _cli(args, preexec=None) -> subprocess.CompletedProcess:
    """The command in a fresh interpreter: a crash (segfault) shows as its exit status."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests"), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run(
        [sys.executable, "-c", CLI, *args],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=preexec,
        timeout=SUBPROCESS_TIMEOUT_S,
    )


@pytest.fixture
def small_build(tmp_path):
    """A dataset of 5 one-sample shards and its reference build (hashes and manifest)."""
    root = fake_dataset(tmp_path, range(7), gt=(1, 2, 3))
    ref = tmp_path / "reference"
    assert main(_args(root, ref, "--no-masks", "--samples-per-shard", "1", "--workers", "0")) == 0
    return root, ref


def _hashes(out: Path) -> dict:
    return {p.name: sha256_file(p) for p in sorted(out.glob("shard-*.h5"))}


def _temp_files(out: Path) -> list:
    return sorted(str(p) for p in out.rglob("*") if TEMP_FILE.match(p.name))


def _check_failed_run(result, out: Path, ref: Path, errno_name: str, strerror: str) -> None:
    assert result.returncode == 1, (result.returncode, result.stderr[-3000:])  # not 139: no segfault
    err = result.stderr
    assert "shards failed" in err and "Traceback" not in err
    assert f"[Errno {getattr(errno, errno_name)}] {strerror}: '{out}/shard-0000" in err
    assert not (out / "manifest.json").exists() and _temp_files(out) == []
    kept = _hashes(out)
    assert kept and all(_hashes(ref)[name] == sha for name, sha in kept.items())  # nothing partial under a final name
    assert len(kept) < 5


def test_disk_full_on_a_small_tmpfs_exits_1_and_a_rerun_gives_the_same_bytes(small_build, tmp_path):
    root, ref = small_build
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.decode().strip()}); the RLIMIT_FSIZE test covers it")
    try:
        shard_bytes = max(p.stat().st_size for p in ref.glob("shard-*.h5"))
        filler = disk / "filler"
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        # Room for two shards and the engine's small files (a few 4 KiB pages: records, report), not for a third
        # shard after them: a margin above the shard size would let a third one in and leave no room for the report.
        margin = SMALL_FILES_BYTES + min(shard_bytes - 4 * 1024, 48 * 1024)
        filler.write_bytes(b"\0" * (free - 2 * shard_bytes - margin))
        out = disk / "out"
        args = _args(root, out, "--no-masks", "--samples-per-shard", "1", "--workers", "0")[0:]
        _check_failed_run(_cli(args), out, ref, "ENOSPC", "No space left on device")
        filler.unlink()  # free the space, run again
        rerun = _cli(args)
        assert rerun.returncode == 0, rerun.stderr[-3000:]
        assert _hashes(out) == _hashes(ref) and contract.load_manifest(out) == contract.load_manifest(ref)
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_a_write_error_injected_by_a_file_size_limit_exits_1_and_a_rerun_gives_the_same_bytes(small_build, tmp_path):
    """RLIMIT_FSIZE makes the kernel fail writes past a size (EFBIG): the same path as a full disk, without root."""
    root, ref = small_build
    limit = min(p.stat().st_size for p in ref.glob("shard-*.h5")) // 2

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / "out"
    args = _args(root, out, "--no-masks", "--samples-per-shard", "1", "--workers", "0")
    result = _cli(args, preexec=limited)
    assert result.returncode == 1, (result.returncode, result.stderr[-3000:])
    assert "[Errno 27] File too large" in result.stderr and "5 of 5 shards failed" in result.stderr
    assert _temp_files(out) == [] and _hashes(out) == {}
    assert main(args) == 0  # no limit now
    assert _hashes(out) == _hashes(ref) and contract.load_manifest(out) == contract.load_manifest(ref)


def test_an_os_error_outside_the_shards_exits_1_naming_path_and_errno(tmp_path, capsys, monkeypatch):
    from datagen.shards import build

    root = fake_dataset(tmp_path, range(4))
    target = tmp_path / "out" / "manifest.json"

    def full_disk(folder, manifest):
        raise OSError(errno.ENOSPC, "No space left on device", str(target))

    monkeypatch.setattr(build, "write_manifest", full_disk)
    assert main(_args(root, tmp_path / "out", "--no-masks", "--workers", "0")) == 1
    err = capsys.readouterr().err
    assert f"error: cannot write {target}: No space left on device (errno 28, ENOSPC)" in err
    assert "Traceback" not in err and not target.exists()
