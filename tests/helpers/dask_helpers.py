"""Helpers of the tests that start real dask processes and kill them.

Shared by the engine tests (tests/workflows, toy stages) and the build-masks
tests (tests/datagen/cli, the real stages):

* :func:`external_cluster`: ``dask scheduler`` and ``dask worker`` processes
  on 127.0.0.1, each in its own session so that teardown kills its tree;
* :func:`kill_group` / :func:`wait_group_gone`: SIGKILL a command's whole
  process group (the client, the scheduler, the nannies and the workers);
* :class:`FinalNameWatch`: reads every file under a final (non-hidden) name
  while a run goes on; any file that does not decode is a partial one;
* :func:`output_files`: user-facing outputs by relative path, for byte comparisons;
* :func:`write_tls_files`: a self-signed certificate and key as PEM files (the user's
  own TLS files of ``--tls-*``), so that a test's client can join a local cluster.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence

import numpy as np

DASK = Path(sys.executable).parent / "dask"
STARTUP_TIMEOUT_S = 90  # dask processes import torch (via monorec) on a loaded 2-core machine
GONE_TIMEOUT_S = 30  # a SIGKILLed group disappears within this
STOP_GRACE_S = 10  # SIGTERM, then this long, then SIGKILL
POLL_S = 0.02
NOT_OUTPUTS = (".work", "run-report.json", "summary.json")  # the cache; files holding timings


def start_session(cmd: Sequence[str], env: Optional[dict] = None, log: Optional[Path] = None) -> subprocess.Popen:
    """Start ``cmd`` in its own session (its own process group), output to ``log`` or nowhere."""
    out = open(log, "w") if log is not None else subprocess.DEVNULL
    try:
        return subprocess.Popen(
            list(map(str, cmd)), env=env, start_new_session=True, stdout=out, stderr=subprocess.STDOUT
        )
    finally:
        if log is not None:
            out.close()  # the child holds its own copy


def stop_sessions(procs: Iterable[subprocess.Popen]) -> None:
    """SIGTERM each process group, then SIGKILL what is left."""
    procs = list(procs)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for p in procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
        deadline = time.monotonic() + STOP_GRACE_S
        for p in procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL every process of ``proc``'s group and wait until all are gone."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    wait_group_gone(proc.pid)


def wait_group_gone(pgid: int) -> None:
    deadline = time.monotonic() + GONE_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(POLL_S)
    raise AssertionError(f"process group {pgid} still alive after SIGKILL")


def _wait_for_file(path: Path, procs: Sequence[subprocess.Popen]) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not path.is_file() or not path.read_text().strip():
        if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
            raise RuntimeError(f"dask scheduler did not start ({path})")
        time.sleep(POLL_S)


@contextlib.contextmanager
def external_cluster(root: Path, workers: int = 2, pythonpath: Sequence[Path] = ()) -> Iterator[str]:
    """A ``dask scheduler`` and ``workers`` single-threaded ``dask worker`` processes on 127.0.0.1.

    Args:
        root: folder for the scheduler file and the logs.
        workers: worker processes (each with its nanny).
        pythonpath: folders the workers import from first (test modules that specs name).

    Yields:
        the scheduler address, once every worker has joined.
    """
    root.mkdir(parents=True, exist_ok=True)
    sched_file = root / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(map(str, pythonpath))} if pythonpath else None
    procs = [
        start_session(
            [
                DASK,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--dashboard-address",
                "127.0.0.1:0",
                "--scheduler-file",
                sched_file,
            ],
            env,
            root / "scheduler.log",
        )
    ]
    try:
        _wait_for_file(sched_file, procs)
        for i in range(workers):
            procs.append(
                start_session(
                    [
                        DASK,
                        "worker",
                        "--scheduler-file",
                        sched_file,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--name",
                        f"test-worker-{i}",
                    ],
                    env,
                    root / f"worker-{i}.log",
                )
            )
        address = json.loads(sched_file.read_text())["address"]
        from distributed import Client

        with Client(address, set_as_default=False, timeout=STARTUP_TIMEOUT_S) as client:
            client.wait_for_workers(workers, timeout=STARTUP_TIMEOUT_S)
        yield address
    finally:
        stop_sessions(procs)


def _decode(path: Path) -> None:
    """Raise if ``path`` is not a whole file of its kind."""
    if path.suffix == ".npz":
        with np.load(path) as data:  # a truncated zip raises
            [data[k] for k in data.files]
    elif path.suffix == ".npy":
        np.load(path)  # a truncated array raises
    elif path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".png":
        from PIL import Image

        with Image.open(path) as img:
            img.load()  # a truncated PNG raises


class FinalNameWatch:
    """Keep decoding every file under a final (non-hidden) name below ``root`` in a thread.

    ``bad`` lists the files that did not decode: a partial file visible
    under its final name.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self.bad: list[str] = []
        self.reads = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> "FinalNameWatch":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            for path in list(self.root.rglob("*")):
                if any(part.startswith(".") and part != ".work" for part in path.relative_to(self.root).parts):
                    continue  # hidden: a temporary or partial result, never a final name
                if not path.is_file():
                    continue
                try:
                    _decode(path)
                    self.reads += 1
                except FileNotFoundError:
                    pass  # replaced between listing and opening
                except Exception as exc:  # noqa: BLE001 - any decode error means a partial file
                    self.bad.append(f"{path}: {exc!r}")
            time.sleep(POLL_S)


def output_files(out: Path, under: str = "") -> dict[str, bytes]:
    """Every user-facing output file below ``out/under`` by path relative to ``out``.

    Leaves out the cache and the files that hold timings (the run report,
    build-masks' summary.json).
    """
    files = {}
    for path in sorted((Path(out) / under).rglob("*")):
        rel = path.relative_to(out)
        if path.is_file() and rel.parts[0] not in NOT_OUTPUTS:
            files[rel.as_posix()] = path.read_bytes()
    return files


def executing(dask_worker) -> tuple[int, list[str]]:
    """``(pid, keys of the tasks running now)`` of a worker; call it with ``client.run``.

    The worker must be able to import this module (``PYTHONPATH`` holds tests/).
    """
    return os.getpid(), [str(ts.key) for ts in dask_worker.state.executing]


def write_tls_files(folder: Path):
    """A fresh self-signed certificate (CA, certificate and key of every role) in ``folder``: a TLSFiles."""
    from distributed.security import Security

    from workflows.cluster import TLSFiles

    made = Security.temporary()  # PEM text, in memory
    folder.mkdir(parents=True, exist_ok=True)
    cert, key = folder / "cert.pem", folder / "key.pem"
    cert.write_text(made.tls_ca_file)
    key.write_text(made.tls_client_key)
    return TLSFiles(str(cert), str(cert), str(key))
