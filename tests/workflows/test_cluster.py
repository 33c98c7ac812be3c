"""Where runs execute: option checks, 127.0.0.1 binding, one GPU per worker, TLS, an existing scheduler."""

from __future__ import annotations

import json
import logging
import os
import shutil
import socket
import subprocess

import psutil
import pytest
from helpers.dask_helpers import external_cluster, write_tls_files
from toy_run import Behaviour
from wf_support import HERE, output_files, run_toy

from workflows.cluster import (
    ClusterError,
    ClusterOptions,
    TLSFiles,
    check_cluster,
    connect,
    is_loopback,
    local_cluster,
    security_for,
)

REPO = HERE.parents[1]
REFUSED_TIMEOUT_S = 5  # a client that cannot complete the handshake gives up after this


def test_options_are_checked():
    with pytest.raises(ClusterError, match="exclude"):
        ClusterOptions(workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ClusterError, match="tcp://HOST:PORT"):
        ClusterOptions(scheduler="127.0.0.1:8786")
    with pytest.raises(ClusterError, match="needs --tls-ca-file"):
        ClusterOptions(scheduler="tls://127.0.0.1:8786")
    with pytest.raises(ClusterError, match="only apply"):
        ClusterOptions(workers=0, tls=TLSFiles("a", "b", "c"))
    with pytest.raises(ClusterError):
        ClusterOptions(workers=-1)
    assert ClusterOptions(workers=0).in_process
    assert ClusterOptions(workers=2, tls=TLSFiles("a", "b", "c")).tls  # the local cluster with the user's files
    with pytest.raises(ClusterError, match="exclude each other"):
        ClusterOptions(workers=2, tls=TLSFiles("a", "b", "c"), insecure_listen=True)
    with pytest.raises(ClusterError, match="not for --scheduler"):
        ClusterOptions(scheduler="tcp://127.0.0.1:8786", insecure_listen=True)


@pytest.mark.parametrize("host", ["0.0.0.0", "10.1.2.3", "::", "example.org"])
def test_a_non_loopback_listen_needs_tls_files_or_the_insecure_flag(host):
    with pytest.raises(ClusterError) as err:
        ClusterOptions(workers=2, listen=host)
    assert str(err.value) == (
        f"--listen {host} is not a loopback address: anyone who reaches it could connect to the local cluster; "
        "give your own certificates (--tls-ca-file, --tls-cert, --tls-key), or --insecure-listen to listen there "
        "without TLS, anyone who reaches it able to run code in the workers"
    )
    assert ClusterOptions(workers=2, listen=host, insecure_listen=True).listen == host
    assert ClusterOptions(workers=2, listen=host, tls=TLSFiles("a", "b", "c")).listen == host
    for loopback in ("127.0.0.1", "127.0.0.2", "localhost", "::1"):
        assert is_loopback(loopback) and ClusterOptions(workers=2, listen=loopback).listen == loopback


def test_check_cluster_refuses_what_cannot_be_had():
    """No packet leaves the machine: a bind to 8.8.8.8 fails locally; the refused port is on 127.0.0.1."""
    with pytest.raises(ClusterError) as err:
        check_cluster(ClusterOptions(workers=2, listen="8.8.8.8", insecure_listen=True))
    assert str(err.value) == (
        "--listen 8.8.8.8: not an address of this machine (Cannot assign requested address); "
        "use one of its own interfaces, e.g. 127.0.0.1"
    )
    with socket.socket() as closed:  # a port nothing listens on: bound, never listening
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
        with pytest.raises(ClusterError) as err:
            check_cluster(ClusterOptions(scheduler=f"tcp://127.0.0.1:{port}"))
    assert str(err.value) == f"cannot connect to scheduler tcp://127.0.0.1:{port}: Connection refused"
    with pytest.raises(ClusterError, match="TLS file not found: /nope"):
        check_cluster(ClusterOptions(workers=2, tls=TLSFiles("/nope", "/nope", "/nope")))
    check_cluster(ClusterOptions(workers=1))
    check_cluster(ClusterOptions(workers=0, listen="8.8.8.8"))  # in-process: nothing listens


def _listening(proc: psutil.Process) -> set[str]:
    return {c.laddr.ip for c in proc.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}


def test_local_cluster_listens_on_localhost_only():
    with connect(ClusterOptions(workers=1)) as conn:
        assert conn.dashboard and conn.dashboard.startswith("http://127.0.0.1:")
        info = conn.client.scheduler_info()
        assert info["address"].startswith("tls://127.0.0.1:")
        assert all(addr.startswith("tls://127.0.0.1:") for addr in info["workers"])
        me = psutil.Process()
        ips = _listening(me)  # the scheduler and its HTTP server run in this process
        for child in me.children(recursive=True):
            ips |= _listening(child)  # nannies and workers
        assert ips == {"127.0.0.1"}


def _refused(address: str, security=None) -> str:
    """How a client connecting to ``address`` with ``security`` fails (it must)."""
    from distributed import Client

    try:
        Client(address, security=security, timeout=REFUSED_TIMEOUT_S, set_as_default=False).close()
    except Exception as exc:  # noqa: BLE001 - any refusal; connecting is the failure
        return type(exc).__name__
    raise AssertionError(f"a client without the run's certificate connected to {address}")


def test_a_client_without_the_runs_certificate_is_refused():
    from distributed.security import Security

    with connect(ClusterOptions(workers=1)) as conn:
        address = conn.client.scheduler_info()["address"]
        assert "TLS, this run's own certificate" in conn.description
        assert _refused(address)  # no certificate at all
        assert _refused(address, Security.temporary())  # a certificate of its own: not the run's CA
        assert _refused(address.replace("tls://", "tcp://"))  # plain TCP to the TLS port
        assert conn.client.submit(os.getpid).result() != os.getpid()  # the run's own client works


def test_insecure_listen_is_plain_tcp():
    with connect(ClusterOptions(workers=1, insecure_listen=True)) as conn:
        assert conn.client.scheduler_info()["address"].startswith("tcp://127.0.0.1:")
        assert "no TLS: --insecure-listen" in conn.description


def test_a_local_cluster_with_the_users_tls_files(reference, tmp_path):
    from distributed import Client

    files = write_tls_files(tmp_path / "tls")
    with connect(ClusterOptions(workers=1, tls=files)) as conn:
        address = conn.client.scheduler_info()["address"]
        assert address.startswith("tls://127.0.0.1:") and "TLS, your certificates" in conn.description
        with Client(address, security=security_for(files), set_as_default=False) as other:  # e.g. more workers
            assert len(other.scheduler_info()["workers"]) == 1
        assert _refused(address)
    dataset, expected = reference
    report, text = run_toy(dataset, tmp_path / "out", ClusterOptions(workers=2, tls=files))
    assert report.status == "ok", text
    assert output_files(tmp_path / "out") == expected


def test_each_gpu_worker_sees_one_device():
    """No GPU here: the devices are only names, the environment is what counts."""
    cluster = local_cluster(2, devices=["3", "5"])
    try:
        from distributed import Client

        with Client(cluster, set_as_default=False) as client:
            client.wait_for_workers(2)
            seen = client.run(os.getenv, "CUDA_VISIBLE_DEVICES")  # os.getenv pickles by reference
            assert sorted(seen.values()) == ["3", "5"]
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def external_scheduler(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1."""
    # Workers import toy_run by name; the repo root first so that `workflows`
    # is the package, not the tests/workflows folder.
    with external_cluster(tmp_path_factory.mktemp("dask"), workers=2, pythonpath=(REPO, HERE)) as address:
        yield address


def test_run_on_an_existing_scheduler(external_scheduler, reference, tmp_path):
    dataset, expected = reference
    report, text = run_toy(dataset, tmp_path / "out", ClusterOptions(scheduler=external_scheduler))
    assert report.status == "ok", text
    assert output_files(tmp_path / "out") == expected
    assert f"scheduler {external_scheduler} (2 workers now)" in text
    assert len({o.worker for o in report.outcomes if o.status == "computed"}) == 2  # both workers took tasks


def test_fail_fast_on_a_cluster(external_scheduler, reference, tmp_path):
    dataset, _ = reference
    broken = {"depth": Behaviour(fail_frames=(0,))}
    report, _ = run_toy(
        dataset,
        tmp_path / "out",
        ClusterOptions(scheduler=external_scheduler),
        behaviours=broken,
        fail_fast=True,
        retries=0,
    )
    assert report.exit_code == 1
    assert [(o.id.stage, o.id.frame) for o in report.with_status("failed")] == [("depth", 0)]
    assert report.with_status("cancelled")
    assert json.loads((tmp_path / "out" / "run-report.json").read_text())["cancelled"] > 0


@pytest.fixture
def tls_files(tmp_path) -> TLSFiles:
    """A self-signed certificate for 127.0.0.1, used as CA, certificate and key by every endpoint."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-days",
            "1",
            "-subj",
            "/CN=127.0.0.1",
            "-addext",
            "subjectAltName=IP:127.0.0.1",
        ],
        check=True,
        capture_output=True,
    )
    return TLSFiles(str(cert), str(cert), str(key))


def test_run_on_a_tls_scheduler(tls_files, reference, tmp_path):
    from distributed import LocalCluster
    from distributed.security import Security

    dataset, expected = reference
    pem = dict(
        tls_ca_file=tls_files.ca_file,
        tls_scheduler_cert=tls_files.cert,
        tls_scheduler_key=tls_files.key,
        tls_worker_cert=tls_files.cert,
        tls_worker_key=tls_files.key,
        tls_client_cert=tls_files.cert,
        tls_client_key=tls_files.key,
    )
    cluster = LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        protocol="tls://",
        security=Security(require_encryption=True, **pem),
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        report, text = run_toy(dataset, tmp_path / "out", ClusterOptions(scheduler=address, tls=tls_files))
        assert report.status == "ok", text
        assert output_files(tmp_path / "out") == expected
        with pytest.raises(ClusterError, match="TLS file not found"):
            run_toy(
                dataset,
                tmp_path / "out2",
                ClusterOptions(scheduler=address, tls=TLSFiles("/nope", tls_files.cert, tls_files.key)),
            )
    finally:
        cluster.close()
