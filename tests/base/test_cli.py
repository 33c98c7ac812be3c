"""The command-line plumbing both tools share, through both tools: bad bytes and bad files exit 2 up front."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from base.cli import EXIT_BAD_INPUT, refuse_non_utf8

REPO = Path(__file__).resolve().parents[2]
DEV_ZERO_S = 1.0  # the bound, in the command itself (not counting the interpreter's start)
BAD = b"/tmp/monorec-out-\xff"  # not UTF-8


def test_refuse_non_utf8_names_the_option_and_the_bytes(capsys):
    bad = BAD.decode("utf-8", "surrogateescape")
    assert refuse_non_utf8(["build-masks", "--out", bad]) == EXIT_BAD_INPUT
    assert capsys.readouterr().err == (
        "error: --out '/tmp/monorec-out-\\xff': not valid UTF-8; paths and names must be UTF-8 text\n"
    )
    assert refuse_non_utf8(["x", bad]) == EXIT_BAD_INPUT
    assert "error: argument 2 '/tmp/monorec-out-\\xff'" in capsys.readouterr().err
    assert refuse_non_utf8(["build-masks", "--out", "/tmp/caf\u00e9"]) is None


@pytest.mark.parametrize(
    "argv",
    [
        [b"datagen", b"build-masks", b"--dataset", b"/nonexistent", b"--sequences", b"00", b"--out", BAD],
        [b"datagen", b"build-shards", b"--dataset", b"/nonexistent", b"--sequences", b"0\xff", b"--out", b"/tmp/o"],
        [b"monorec", b"predict", b"--checkpoint", b"c.pth", b"--shards", b"s", b"--out", BAD],
        [b"monorec", b"train", b"--config", b"c.yaml", b"--out", BAD],
    ],
    ids=["datagen --out", "datagen --sequences", "monorec predict --out", "monorec train --out"],
)
def test_a_non_utf8_argument_exits_2_and_creates_nothing(argv):
    tool = os.fsencode(Path(sys.executable).parent) + b"/" + argv[0]
    proc = subprocess.run([tool, *argv[1:]], capture_output=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.decode()
    assert err.startswith("error: ") and "not valid UTF-8; paths and names must be UTF-8 text" in err
    assert "Traceback" not in err
    assert not os.path.exists(BAD)


@pytest.mark.parametrize(
    "argv",
    [
        ["build-masks", "--config", "/dev/zero", "--dataset", "/nonexistent", "--sequences", "00", "--out", "OUT"],
        ["build-shards", "--config", "/dev/zero", "--dataset", "/nonexistent", "--sequences", "00", "--out", "OUT"],
    ],
)
def test_dev_zero_as_a_datagen_config_exits_2_within_a_second(argv, tmp_path, capsys):
    from datagen.cli import main

    argv = [str(tmp_path / a) if a == "OUT" else a for a in argv] + (["--no-masks"] if "build-shards" in argv else [])
    started = time.monotonic()
    assert main(argv) == 2
    assert time.monotonic() - started < DEV_ZERO_S
    assert "error: /dev/zero: larger than the config file limit of 1024 KiB" in capsys.readouterr().err
    assert not (tmp_path / "OUT").exists()


def test_dev_zero_as_a_training_config_exits_2_within_a_second(tmp_path, capsys):
    from monorec.cli import main

    started = time.monotonic()
    assert main(["train", "--config", "/dev/zero", "--shards", str(tmp_path), "--out", str(tmp_path / "run")]) == 2
    assert time.monotonic() - started < DEV_ZERO_S
    assert "error: /dev/zero: larger than the config file limit of 1024 KiB" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_dev_zero_through_the_console_script(tmp_path):
    """The whole command as a user runs it, interpreter start included, well within seconds."""
    started = time.monotonic()
    proc = subprocess.run(
        [Path(sys.executable).parent / "monorec", "train", "--config", "/dev/zero", "--out", tmp_path / "run"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert proc.returncode == 2 and "larger than the config file limit" in proc.stderr, proc.stderr
    assert time.monotonic() - started < 30  # not the minutes /dev/zero took to fill 24 GB
