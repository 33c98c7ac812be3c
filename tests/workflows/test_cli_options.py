"""The shared command-line flags and what they turn into."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from workflows.cli_options import add_cluster_options, cluster_from_args, run_options_from_args
from workflows.cluster import ClusterError, ClusterOptions, TLSFiles


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_cluster_options(parser)
    return parser.parse_args(argv)


def test_defaults_are_a_local_cluster_on_localhost():
    args = parse()
    assert cluster_from_args(args) == ClusterOptions(
        workers=None, scheduler=None, listen="127.0.0.1", tls=None, device="cpu", insecure_listen=False
    )
    opts = run_options_from_args(args, retries=2)
    assert (opts.retries, opts.fail_fast, opts.force, opts.work_dir) == (2, False, (), None)


def test_flags():
    args = parse("--workers", "0", "--fail-fast", "--force", "moving", "--force", "export")
    assert cluster_from_args(args, device="cuda").in_process
    opts = run_options_from_args(args, retries=0, work_dir="/scratch/cache")
    assert opts.fail_fast and opts.force == ("moving", "export") and opts.work_dir == Path("/scratch/cache")
    assert cluster_from_args(parse("--listen", "0.0.0.0", "--workers", "3", "--insecure-listen")).listen == "0.0.0.0"
    with pytest.raises(ClusterError, match="not a loopback address"):
        cluster_from_args(parse("--listen", "0.0.0.0", "--workers", "3"))
    tls = ("--tls-ca-file", "ca.pem", "--tls-cert", "c.pem", "--tls-key", "k.pem")
    assert cluster_from_args(parse("--listen", "0.0.0.0", *tls)).tls == TLSFiles("ca.pem", "c.pem", "k.pem")


def test_tls_scheduler():
    args = parse(
        "--scheduler", "tls://10.0.0.5:8786", "--tls-ca-file", "ca.pem", "--tls-cert", "c.pem", "--tls-key", "k.pem"
    )
    assert cluster_from_args(args).tls == TLSFiles("ca.pem", "c.pem", "k.pem")
    with pytest.raises(ClusterError, match="go together"):
        cluster_from_args(parse("--scheduler", "tls://h:1", "--tls-cert", "c.pem"))


@pytest.mark.parametrize(
    "argv",
    [("--workers", "-1"), ("--workers", "two"), ("--workers", "2", "--scheduler", "tcp://h:1")],
)
def test_bad_flags_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2
