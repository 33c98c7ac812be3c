"""Where a run executes: a LocalCluster, an existing scheduler, or in-process.

* ``workers=None`` or ``N >= 1`` and no scheduler: a
  ``distributed.LocalCluster`` of N single-threaded worker *processes*
  (default: one per CPU core, or one per GPU for ``device="cuda"``). Its
  scheduler, workers and HTTP/dashboard server listen on ``listen``
  (127.0.0.1 unless told otherwise; dask's own default binds the dashboard
  to every interface). It authenticates: its scheduler, workers and client
  speak TLS with a certificate made for the run
  (``Security.temporary()``, in memory only), so a client without it, even
  one on this machine, cannot connect and run code in the workers. With the
  user's TLS files it uses those instead (other machines' workers may then
  join); a non-loopback ``listen`` needs them, or ``insecure_listen``
  (plain TCP, anyone who reaches the address can run code: the user said so).
  Its workers die with this process (:class:`ParentWatch`).
* ``scheduler="tcp://host:port"`` or ``"tls://..."``: connect to a scheduler
  the user started (``dask scheduler``, dask-jobqueue, dask-kubernetes). For
  ``tls://`` the CA, certificate and key files build a
  ``distributed.security.Security`` that requires encryption. Nothing else
  is ever connected to: a client is only made for an address given here.
* ``workers=0``: no dask at all; the in-process executor runs the graph.

GPU workers each see one device: the LocalCluster gives worker ``i`` the
environment ``CUDA_VISIBLE_DEVICES=<device i>`` through its Nanny, which sets
it in the worker process before any task runs (so before torch initialises
CUDA). On an existing cluster the user starts one worker per GPU (e.g.
``CUDA_VISIBLE_DEVICES=i dask worker ... --nworkers 1`` or dask-cuda).
"""

from __future__ import annotations

import contextlib
import importlib.util
import ipaddress
import logging
import os
import socket
from dataclasses import dataclass
from typing import Iterator, Optional, Sequence
from urllib.parse import urlsplit

from workflows.errors import ClusterError

LOCALHOST = "127.0.0.1"
SCHEMES = ("tcp", "tls")
CONNECT_TIMEOUT_S = 30  # how long to wait for a named scheduler
TLS_ROLES = ("scheduler", "worker", "client")  # a LocalCluster with the user's files: one certificate for all
PROBE_TIMEOUT_S = 10  # how long the check before a run waits for a named scheduler's port
WORKER_LOG_LEVEL = logging.ERROR  # dask's INFO chatter would drown the progress bars


@dataclass(frozen=True)
class TLSFiles:
    """PEM files for a ``tls://`` scheduler (see docs/scaling.md)."""

    ca_file: str
    cert: str
    key: str


@dataclass(frozen=True)
class ClusterOptions:
    """Where to run.

    Attributes:
        workers: worker processes of a LocalCluster; None = one per core
            (or GPU); 0 = in-process, no dask.
        scheduler: address of an existing scheduler (``tcp://`` or ``tls://``).
        listen: host the LocalCluster binds to.
        tls: files for a ``tls://`` scheduler, or the LocalCluster's own
            certificates (instead of the run's temporary one).
        device: ``"cpu"`` or ``"cuda"`` (already resolved from ``auto``).
        insecure_listen: the LocalCluster without TLS (plain TCP): anyone who
            reaches ``listen`` can run code in its workers.
    """

    workers: Optional[int] = None
    scheduler: Optional[str] = None
    listen: str = LOCALHOST
    tls: Optional[TLSFiles] = None
    device: str = "cpu"
    insecure_listen: bool = False

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 0:
            raise ClusterError(f"--workers must be >= 0, got {self.workers}")
        if self.scheduler is not None:
            if self.workers is not None:
                raise ClusterError(
                    "--workers and --scheduler exclude each other (the scheduler's cluster has its workers)"
                )
            scheme = self.scheduler.partition("://")[0] if "://" in self.scheduler else ""
            if scheme not in SCHEMES:
                raise ClusterError(
                    f"--scheduler must look like tcp://HOST:PORT or tls://HOST:PORT, got {self.scheduler!r}"
                )
            if scheme == "tls" and self.tls is None:
                raise ClusterError("a tls:// scheduler needs --tls-ca-file, --tls-cert and --tls-key")
            if scheme == "tcp" and self.tls is not None:
                raise ClusterError("--tls-* options need a tls:// scheduler address")
            if self.insecure_listen:
                raise ClusterError("--insecure-listen is for the local cluster, not for --scheduler")
        elif self.workers == 0:
            if self.tls is not None:
                raise ClusterError("--tls-* options only apply to a dask cluster (--scheduler tls://... or workers)")
        else:
            self._check_local()

    def _check_local(self) -> None:
        """The LocalCluster's rules: TLS unless the user opts out; a public address only with the user's TLS."""
        if self.tls is not None and self.insecure_listen:
            raise ClusterError("--insecure-listen (no TLS) and --tls-* options exclude each other")
        if self.tls is None and not self.insecure_listen and not is_loopback(self.listen):
            raise ClusterError(
                f"--listen {self.listen} is not a loopback address: anyone who reaches it could connect to the "
                "local cluster; give your own certificates (--tls-ca-file, --tls-cert, --tls-key), or "
                "--insecure-listen to listen there without TLS, anyone who reaches it able to run code in the workers"
            )

    @property
    def in_process(self) -> bool:
        """Whether tasks run in this process (no workers, no scheduler)."""
        return self.workers == 0 and self.scheduler is None


@dataclass(frozen=True)
class Connection:
    """An open cluster connection (``client`` is None in-process)."""

    client: object
    description: str
    dashboard: Optional[str] = None
    workers: int = 0


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1) or ``localhost``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:  # a host name: only where it resolves to loopback addresses alone
        return False


def check_cluster(options: ClusterOptions) -> None:
    """Check, before a command writes anything, that the cluster ``options`` name can be had.

    A LocalCluster's ``listen`` must be an address of this machine (a test
    bind to a free port) and its TLS must be possible (``cryptography``, or
    the user's files); a named scheduler's port must accept a connection;
    ``--tls-*`` files must exist. A run that cannot start then fails before
    its output folder exists.

    Raises:
        ClusterError: naming the address and why (exit code 2 in the CLI).
    """
    if options.in_process:
        return
    if options.tls is not None:
        security_for(options.tls)  # the files exist
    if options.scheduler is None:
        _check_bindable(options.listen)
        if options.tls is None and not options.insecure_listen and importlib.util.find_spec("cryptography") is None:
            local_security(options)  # raises the error naming the missing package
        return
    parts = urlsplit(options.scheduler)
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise ClusterError(f"--scheduler {options.scheduler}: expected tcp://HOST:PORT or tls://HOST:PORT")
    try:
        socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S).close()
    except OSError as exc:
        raise ClusterError(f"cannot connect to scheduler {options.scheduler}: {exc.strerror or exc}") from None


def _check_bindable(host: str) -> None:
    try:
        infos = socket.getaddrinfo(host.strip("[]"), 0, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ClusterError(f"--listen {host}: no such host ({exc.strerror or exc})") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(address)
        except OSError as exc:
            raise ClusterError(
                f"--listen {host}: not an address of this machine ({exc.strerror or exc}); "
                f"use one of its own interfaces, e.g. {LOCALHOST}"
            ) from None


def cpu_count() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def cuda_devices() -> list[str]:
    """Device ids to give one each to a worker (honours CUDA_VISIBLE_DEVICES)."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return [d.strip() for d in visible.split(",") if d.strip()]
    import torch  # only for GPU runs; the CPU path never imports torch here

    return [str(i) for i in range(torch.cuda.device_count())]


def default_workers(device: str) -> int:
    """One worker per GPU for cuda, else one per core."""
    if device == "cuda":
        return max(len(cuda_devices()), 1)
    return cpu_count()


def security_for(tls: TLSFiles):
    """A ``distributed.security.Security`` that requires TLS with these files."""
    from distributed.security import Security

    for path in (tls.ca_file, tls.cert, tls.key):
        if not os.path.isfile(path):
            raise ClusterError(f"TLS file not found: {path}")
    return Security(
        require_encryption=True,
        tls_ca_file=tls.ca_file,
        tls_client_cert=tls.cert,
        tls_client_key=tls.key,
    )


def local_security(options: ClusterOptions):
    """The LocalCluster's ``Security``: the user's files, none (``insecure_listen``) or the run's own certificate.

    Raises:
        ClusterError: a TLS file is missing, or ``cryptography`` (which makes
            the temporary certificate) is not installed.
    """
    if options.insecure_listen:
        return None
    if options.tls is not None:
        security_for(options.tls)  # the files exist
        tls = options.tls
        roles = {
            f"tls_{role}_{part}": path for role in TLS_ROLES for part, path in (("cert", tls.cert), ("key", tls.key))
        }
        from distributed.security import Security

        return Security(require_encryption=True, tls_ca_file=tls.ca_file, **roles)
    from distributed.security import Security

    try:
        return Security.temporary()  # one self-signed certificate, in memory: every role of this run shares it
    except ImportError:
        raise ClusterError(
            "the local cluster's TLS needs the cryptography package (pip install cryptography); "
            "--insecure-listen runs it without TLS"
        ) from None


def local_cluster(n_workers: int, listen: str = LOCALHOST, devices: Optional[Sequence[str]] = None, security=None):
    """A LocalCluster of single-threaded worker processes bound to ``listen``.

    Args:
        n_workers: worker processes.
        listen: host for the scheduler, the workers and the dashboard.
        devices: when given, worker ``i`` sees only ``devices[i % len]``
            (``CUDA_VISIBLE_DEVICES`` set by its Nanny).
        security: a ``distributed.security.Security``: the cluster speaks
            TLS (``tls://``) with it; None = plain TCP.
    """
    from distributed import LocalCluster

    class _OneDevicePerWorker(LocalCluster):
        """Each new worker's Nanny gets its own CUDA_VISIBLE_DEVICES."""

        def new_worker_spec(self):
            spec = super().new_worker_spec()
            ((name, worker),) = spec.items()
            options = dict(worker["options"])
            env = dict(options.get("env") or {})
            env["CUDA_VISIBLE_DEVICES"] = str(devices[int(name) % len(devices)])
            options["env"] = env
            return {name: {**worker, "options": options}}

    kwargs = dict(
        threads_per_worker=1,
        processes=True,
        host=listen,
        scheduler_port=0,
        dashboard_address=f"{listen}:0",
        silence_logs=WORKER_LOG_LEVEL,
    )
    if security is not None:
        kwargs.update(protocol="tls://", security=security)
    if devices:
        cluster = _OneDevicePerWorker(n_workers=0, **kwargs)
        cluster.scale(n_workers)
        return cluster
    return LocalCluster(n_workers=n_workers, **kwargs)


def _security_text(options: ClusterOptions) -> str:
    if options.insecure_listen:
        return "no TLS: --insecure-listen"
    return "TLS, your certificates" if options.tls is not None else "TLS, this run's own certificate"


def _dashboard_text(client) -> Optional[str]:
    link = getattr(client, "dashboard_link", None)
    if not link:
        return None
    try:
        import bokeh  # noqa: F401  (dask serves the dashboard pages only with bokeh)
    except ImportError:
        return f"{link} (pages need `pip install bokeh`)"
    return link


@contextlib.contextmanager
def connect(options: ClusterOptions) -> Iterator[Connection]:
    """Open what ``options`` describe; close what was opened on exit.

    Raises:
        ClusterError: bad options or an unreachable scheduler.
    """
    if options.in_process:
        yield Connection(None, "in-process (--workers 0, no dask)", None, 0)
        return
    from distributed import Client

    if options.scheduler is not None:
        security = security_for(options.tls) if options.tls is not None else None
        try:
            client = Client(options.scheduler, security=security, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot connect to scheduler {options.scheduler}: {exc}") from None
        try:
            n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
            yield Connection(client, f"scheduler {options.scheduler} ({n} workers now)", _dashboard_text(client), n)
        finally:
            client.close()
        return
    n_workers = options.workers if options.workers is not None else default_workers(options.device)
    devices = cuda_devices() if options.device == "cuda" else None
    if devices is not None and not devices:
        raise ClusterError("--device cuda but no GPU is visible")
    security = local_security(options)
    cluster = local_cluster(n_workers, options.listen, devices, security)
    try:
        client = Client(cluster, security=security, set_as_default=False)
        try:
            client.wait_for_workers(n_workers)
            from workflows.worker_exit import FastExit, ParentWatch

            client.register_plugin(FastExit())  # closing the cluster takes 0.1 s instead of seconds
            client.register_plugin(ParentWatch(os.getpid()))  # workers end with this process, even SIGKILLed
            what = f"LocalCluster: {n_workers} worker processes x 1 thread at {cluster.scheduler_address}"
            what += f" ({_security_text(options)})"
            yield Connection(client, what, _dashboard_text(client), n_workers)
        finally:
            client.close()
    finally:
        cluster.close()
