"""The one weights resolver: torch's hub cache, the offline switch, and downloads from a server on 127.0.0.1."""

from __future__ import annotations

import dataclasses
import hashlib
import http.server
import threading
from pathlib import Path

import pytest
import torch
from torchvision.models import ResNet18_Weights, VGG16_Weights
from torchvision.models.detection import MaskRCNN_ResNet50_FPN_Weights

from base.cli import EXIT_BAD_INPUT, CommandError, run_guarded
from monorec.weights import (
    MASKRCNN_COCO,
    OFFLINE_ENV,
    RESNET18_IMAGENET,
    VGG16_IMAGENET,
    WeightsError,
    hub_checkpoint_dir,
    offline_from_env,
    resolve_weights,
)

SPECS = (RESNET18_IMAGENET, MASKRCNN_COCO, VGG16_IMAGENET)


@pytest.fixture
def hub(tmp_path, monkeypatch) -> Path:
    """An empty torch home for the test (``TORCH_HOME``, as a user sets it); returns its checkpoints folder."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    return tmp_path / "torch" / "hub" / "checkpoints"


@pytest.fixture
def online(monkeypatch):
    """Downloads on (the suite runs with MONOREC_OFFLINE=1), never through a proxy."""
    monkeypatch.delenv(OFFLINE_ENV)
    monkeypatch.setenv("no_proxy", "127.0.0.1")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")


class _Files(http.server.BaseHTTPRequestHandler):
    """Serves ``files`` (path -> bytes); a path in ``cut`` sends its full Content-Length, half the body, then closes."""

    files: dict[str, bytes] = {}
    cut: set[str] = set()
    requests: list[str] = []

    def do_GET(self):  # noqa: N802 (http.server's name)
        self.requests.append(self.path)
        body = self.files.get(self.path)
        if body is None:
            self.send_error(404)
            return
        self.send_response(200)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body[: len(body) // 2] if self.path in self.cut else body)
        self.wfile.flush()
        self.close_connection = True

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    """An HTTP server on 127.0.0.1 in a thread; returns ``(base_url, handler class)``."""

    class Handler(_Files):
        files, cut, requests = {}, set(), []

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}", Handler
    httpd.shutdown()
    httpd.server_close()
    thread.join()


def _weights_file(tmp_path: Path) -> bytes:
    """A small torch file (a state dict), as bytes."""
    torch.manual_seed(0)
    path = tmp_path / "small.pth"
    torch.save(torch.nn.Linear(4, 3).state_dict(), path)
    return path.read_bytes()


def _hash_name(body: bytes, stem: str = "small") -> str:
    """torchvision's naming: ``<stem>-<first 8 hex digits of the SHA-256>.pth``."""
    return f"{stem}-{hashlib.sha256(body).hexdigest()[:8]}.pth"


def test_names_urls_and_hashes_are_torchvisions():
    assert RESNET18_IMAGENET.url == ResNet18_Weights.IMAGENET1K_V1.url
    assert MASKRCNN_COCO.url == MaskRCNN_ResNet50_FPN_Weights.COCO_V1.url
    assert VGG16_IMAGENET.url == VGG16_Weights.IMAGENET1K_V1.url
    assert [s.file_name for s in SPECS] == [
        "resnet18-f37072fd.pth",
        "maskrcnn_resnet50_fpn_coco-bf2d0c1e.pth",
        "vgg16-397923af.pth",
    ]
    assert [s.hash_prefix for s in SPECS] == ["f37072fd", "bf2d0c1e", "397923af"]
    assert [s.config_key for s in SPECS] == [
        "model.pretrained_resnet",
        "instances.maskrcnn.weights",
        "perceptual.vgg16.weights",
    ]


def test_cache_is_torch_home(hub):
    assert hub_checkpoint_dir() == hub
    assert Path(torch.hub.get_dir()) / "checkpoints" == hub


def test_suite_cache_holds_the_encoder_file(torch_cache):
    # tests/conftest.py: the session's TORCH_HOME, downloads off, torchvision's ResNet-18 name.
    assert offline_from_env()
    assert resolve_weights(RESNET18_IMAGENET) == torch_cache / "resnet18-f37072fd.pth"


def test_a_cached_file_is_used_without_downloading(hub, online, monkeypatch):
    hub.mkdir(parents=True)
    for spec in SPECS:
        (hub / spec.file_name).write_bytes(b"x")
    monkeypatch.setattr(torch.hub, "download_url_to_file", lambda *a, **k: pytest.fail("downloaded"))
    assert [resolve_weights(spec) for spec in SPECS] == [hub / spec.file_name for spec in SPECS]


def test_offline_with_an_empty_cache_names_file_cache_and_keys(hub, monkeypatch):
    monkeypatch.delenv(OFFLINE_ENV)
    monkeypatch.setattr(torch.hub, "download_url_to_file", lambda *a, **k: pytest.fail("downloaded"))
    for spec in SPECS:
        with pytest.raises(WeightsError) as info:
            resolve_weights(spec, offline=True)
        message = str(info.value)
        assert str(hub / spec.file_name) in message and f"into {hub} " in message
        assert "runtime.offline" in message and "--offline" in message and "MONOREC_OFFLINE=1" in message
        assert spec.url in message and f"--set {spec.config_key}=PATH" in message
        assert info.value.expected == hub / spec.file_name
    assert not hub.exists()  # nothing created, not even the folder


def test_the_environment_switch(hub, monkeypatch):
    for value, offline in (("1", True), ("true", True), ("YES", True), ("0", False), ("", False), ("off", False)):
        monkeypatch.setenv(OFFLINE_ENV, value)
        assert offline_from_env() is offline
    monkeypatch.setenv(OFFLINE_ENV, "maybe")
    with pytest.raises(CommandError, match="MONOREC_OFFLINE='maybe': expected 1 or 0"):
        resolve_weights(RESNET18_IMAGENET)
    monkeypatch.setenv(OFFLINE_ENV, "1")
    with pytest.raises(WeightsError, match="Nothing is downloaded offline"):
        resolve_weights(RESNET18_IMAGENET)


def test_explicit_file(tmp_path, hub):
    own = tmp_path / "mine.pth"
    own.write_bytes(b"x")
    assert resolve_weights(RESNET18_IMAGENET, own) == own
    with pytest.raises(WeightsError, match=r"model\.pretrained_resnet = .*nope\.pth is not a file.*: imagenet"):
        resolve_weights(RESNET18_IMAGENET, tmp_path / "nope.pth")


def test_both_clis_report_it_as_bad_input(hub):
    def command(args):
        resolve_weights(VGG16_IMAGENET)

    assert run_guarded(command, None) == EXIT_BAD_INPUT


def test_download_into_the_cache_with_its_checksum(tmp_path, hub, online, server, capsys):
    base, handler = server
    body = _weights_file(tmp_path)
    name = _hash_name(body)
    handler.files[f"/models/{name}"] = body
    spec = dataclasses.replace(RESNET18_IMAGENET, download_url=f"{base}/models/{name}")
    path = resolve_weights(spec)
    assert path == hub / name and path.read_bytes() == body
    assert sorted(p.name for p in hub.iterdir()) == [name]  # no temporary file left
    assert f'Downloading: "{base}/models/{name}" to {path}' in capsys.readouterr().err
    # The second time it comes from the cache.
    assert resolve_weights(spec) == path and handler.requests == [f"/models/{name}"]
    assert torch.equal(torch.load(path, weights_only=True)["weight"], torch.load(tmp_path / "small.pth")["weight"])


def test_a_wrong_checksum_is_refused_and_nothing_kept(tmp_path, hub, online, server):
    base, handler = server
    body = _weights_file(tmp_path)
    handler.files["/small-deadbeef.pth"] = body
    spec = dataclasses.replace(VGG16_IMAGENET, download_url=f"{base}/small-deadbeef.pth")
    with pytest.raises(WeightsError) as info:
        resolve_weights(spec, progress=False)
    message = str(info.value)
    assert "SHA-256 does not match" in message and 'expected "deadbeef"' in message
    assert str(hub / "small-deadbeef.pth") in message and "perceptual.vgg16.weights=PATH" in message
    assert list(hub.iterdir()) == []


def test_an_interrupted_transfer_leaves_no_file(tmp_path, hub, online, server):
    base, handler = server
    body = _weights_file(tmp_path)
    name = _hash_name(body)
    handler.files[f"/{name}"] = body
    handler.cut.add(f"/{name}")  # Content-Length says all of it; half arrives, then the connection closes
    spec = dataclasses.replace(MASKRCNN_COCO, download_url=f"{base}/{name}")
    with pytest.raises(WeightsError, match="incomplete or altered transfer"):
        resolve_weights(spec, progress=False)
    assert list(hub.iterdir()) == []
    # Served whole the next time, it is kept.
    handler.cut.clear()
    assert resolve_weights(spec, progress=False).read_bytes() == body


def test_a_missing_file_on_the_server_or_no_server(tmp_path, hub, online, server):
    base, _ = server
    spec = dataclasses.replace(RESNET18_IMAGENET, download_url=f"{base}/gone-01234567.pth")
    with pytest.raises(WeightsError, match=r"download of .*gone-01234567\.pth.* failed: Not Found"):
        resolve_weights(spec, progress=False)
    assert list(hub.iterdir()) == []
    spec = dataclasses.replace(RESNET18_IMAGENET, download_url="http://127.0.0.1:9/none-01234567.pth")
    with pytest.raises(WeightsError, match="failed: .*refused"):
        resolve_weights(spec, progress=False)
    assert list(hub.iterdir()) == []


def test_a_name_without_a_hash_prefix_is_not_downloaded(hub, online):
    spec = dataclasses.replace(RESNET18_IMAGENET, download_url="http://127.0.0.1:9/plain.pth")
    with pytest.raises(ValueError, match="no SHA-256 prefix"):
        resolve_weights(spec)
