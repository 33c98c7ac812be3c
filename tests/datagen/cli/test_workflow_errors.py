"""The engine's expected errors in both commands: exit code 2, one clear line, nothing computed."""

from __future__ import annotations

import pytest
from helpers.mask_cli import CONFIG, SMALL, build
from helpers.shard_fakes import fake_dataset

from datagen.cli import build_parser, main
from workflows.cache import work_dir_lock
from workflows.cli_options import cluster_from_args
from workflows.cluster import connect, cpu_count, default_workers

BUSY = "is in use by another running command"
CLOSED_PORT = 1  # tcpmux: nothing listens there on a test machine (connection refused at once)


def _shards(root, out, *extra):
    return main(
        [
            "build-shards",
            "--dataset",
            str(root),
            "--sequences",
            "00",
            "--out",
            str(out),
            "--no-masks",
            "--set",
            "data.target_size=[32,64]",
            "--workers",
            "0",
            *extra,
        ]
    )


def test_a_busy_work_dir_exits_2(small_synth, tmp_path, capsys):
    out = tmp_path / "masks"
    with work_dir_lock(out / ".work"):  # another build-masks on the same output is running
        assert build(small_synth, out) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and BUSY in err and "Traceback" not in err
    assert not (out / "sequences").exists()
    root = fake_dataset(tmp_path)
    with work_dir_lock(tmp_path / "shards"):  # build-shards locks its shard folder
        assert _shards(root, tmp_path / "shards") == 2
    assert BUSY in capsys.readouterr().err
    assert not list((tmp_path / "shards").glob("*.h5"))


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scheduler", "127.0.0.1:8786"], "--scheduler must look like tcp://HOST:PORT"),
        (["--scheduler", "tls://127.0.0.1:8786"], "needs --tls-ca-file"),
        (["--tls-cert", "c.pem"], "go together"),
        (["--listen", "8.8.8.8"], "error: --listen 8.8.8.8 is not a loopback address"),
        (["--listen", "8.8.8.8", "--insecure-listen"], "error: --listen 8.8.8.8: not an address of this machine"),
        (
            ["--scheduler", f"tcp://127.0.0.1:{CLOSED_PORT}"],
            f"cannot connect to scheduler tcp://127.0.0.1:{CLOSED_PORT}",
        ),
    ],
)
def test_bad_cluster_options_exit_2_in_both_commands(small_synth, tmp_path, capsys, extra, message):
    # Not through mask_cli.build: it passes --workers 0, which argparse refuses beside --scheduler.
    argv = [
        "build-masks",
        "--config",
        CONFIG,
        "--dataset",
        str(small_synth),
        "--sequences",
        "00",
        "--out",
        str(tmp_path / "masks"),
        "--device",
        "cpu",
        *SMALL,
        *extra,
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "masks").exists()
    root = fake_dataset(tmp_path)
    assert (
        main(
            [
                "build-shards",
                "--dataset",
                str(root),
                "--sequences",
                "00",
                "--out",
                str(tmp_path / "shards"),
                "--no-masks",
                *extra,
            ]
        )
        == 2
    )
    assert message in capsys.readouterr().err
    assert not (tmp_path / "shards").exists()


def test_an_unknown_force_stage_exits_2_before_anything_is_written(small_synth, tmp_path, capsys):
    out = tmp_path / "masks"
    assert build(small_synth, out, "--force", "movng") == 2
    assert "unknown stage 'movng'" in capsys.readouterr().err
    assert not out.exists()


def test_both_commands_default_to_one_worker_per_core(tmp_path):
    parser = build_parser()
    masks = parser.parse_args(["build-masks", "--dataset", "d", "--sequences", "00", "--out", "o"])
    shards = parser.parse_args(["build-shards", "--dataset", "d", "--sequences", "00", "--out", "o", "--no-masks"])
    for args in (masks, shards):
        options = cluster_from_args(args, device="cpu")
        assert options.workers is None and options.scheduler is None and options.listen == "127.0.0.1"
    assert default_workers("cpu") == cpu_count()
    with connect(cluster_from_args(masks)) as conn:  # the local cluster it starts, and where to look
        assert conn.workers == cpu_count()
        assert conn.dashboard and conn.dashboard.startswith("http://127.0.0.1:")
