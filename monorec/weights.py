"""Pretrained torchvision weights: found in torch's hub cache, else downloaded into it, or refused offline.

One resolver for the three files the project uses (:data:`RESNET18_IMAGENET`,
:data:`MASKRCNN_COCO`, :data:`VGG16_IMAGENET`), as torchvision itself finds
them: the URL comes from torchvision's weights enum, the file keeps the URL's
name (``resnet18-f37072fd.pth``) in ``torch.hub.get_dir()/checkpoints``
(``$TORCH_HOME/hub/checkpoints``, by default ``~/.cache/torch/hub/checkpoints``),
and a missing file is fetched with ``torch.hub.download_url_to_file`` exactly as
``torch.hub.load_state_dict_from_url(url, check_hash=True)`` does: with a
progress bar, into a temporary ``<name>.<uuid>.partial`` beside the final name
that is moved there only after the SHA-256 matched the hash prefix in the name,
and removed on any failure. A cache filled by torchvision on another machine
works here unchanged, and the reverse.

Every name here carries a hash prefix, so a short transfer (a connection
closed mid-body, which ``urllib`` reports as a normal end) fails the checksum
and leaves nothing under the final name.

Offline (``runtime.offline: true``, ``--offline``, or ``MONOREC_OFFLINE=1`` in
the environment) nothing is downloaded: a missing file raises
:class:`WeightsError` naming the file, the cache folder and the config keys.
Commands resolve their weights at their edge, before any work, so that error
is exit code 2 with nothing written.

This module sits in the model library (the bottom layer that imports torch):
``monorec`` itself needs the ResNet-18 and ``datagen`` may import ``monorec``,
not the reverse; ``base`` stays free of torch. torchvision is imported only
when a URL is needed (it costs seconds).
"""

from __future__ import annotations

import http.client
import importlib
import os
import sys
import urllib.error
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Mapping, Optional, Union
from urllib.parse import urlparse

import torch

from base import CommandError

PathLike = Union[str, Path]
OFFLINE_KEY = "runtime.offline"
OFFLINE_ENV = "MONOREC_OFFLINE"
_ENV_TRUE, _ENV_FALSE = ("1", "true", "yes", "on"), ("", "0", "false", "no", "off")


@dataclass(frozen=True)
class WeightsSpec:
    """One pretrained weights file: which torchvision weights, and the config key that overrides it.

    Attributes:
        title: what the weights are, for messages (``"ImageNet ResNet-18"``).
        enum: torchvision's weights enum member, dotted
            (``"torchvision.models.ResNet18_Weights.IMAGENET1K_V1"``); its ``.url`` is the source.
        config_key: the config key that gives an explicit file instead.
        cache_value: the value of ``config_key`` that means "torch's cache" (for messages).
        download_url: another source (tests serve one on 127.0.0.1); None = the enum's URL.
    """

    title: str
    enum: str
    config_key: str
    cache_value: str = "null"
    download_url: Optional[str] = None

    @property
    def url(self) -> str:
        """Where the file is downloaded from: torchvision's URL unless ``download_url`` is set."""
        if self.download_url is not None:
            return self.download_url
        module, cls, member = self.enum.rsplit(".", 2)
        return getattr(getattr(importlib.import_module(module), cls), member).url

    @property
    def file_name(self) -> str:
        """The file's name in the cache: the URL's last part, as torch.hub names it (``vgg16-397923af.pth``)."""
        return PurePosixPath(urlparse(self.url).path).name

    @property
    def hash_prefix(self) -> str:
        """The SHA-256 prefix in the file name that ``check_hash`` compares (``397923af``).

        Raises:
            ValueError: the name has none (a download could not be checked).
        """
        match = torch.hub.HASH_REGEX.search(self.file_name)
        if match is None or not match.group(1):
            raise ValueError(f"{self.file_name}: no SHA-256 prefix in the name (name-<sha256>.ext); cannot check it")
        return match.group(1)


RESNET18_IMAGENET = WeightsSpec(
    "ImageNet ResNet-18", "torchvision.models.ResNet18_Weights.IMAGENET1K_V1", "model.pretrained_resnet", "imagenet"
)
MASKRCNN_COCO = WeightsSpec(
    "COCO Mask R-CNN (ResNet-50 FPN)",
    "torchvision.models.detection.MaskRCNN_ResNet50_FPN_Weights.COCO_V1",
    "instances.maskrcnn.weights",
)
VGG16_IMAGENET = WeightsSpec(
    "ImageNet VGG-16", "torchvision.models.VGG16_Weights.IMAGENET1K_V1", "perceptual.vgg16.weights"
)


class WeightsError(CommandError):
    """A pretrained weights file is missing, cannot be downloaded or is unreadable (exit code 2).

    A :class:`base.CommandError`, so both command-line tools report it as bad
    input (exit code 2) with its message.

    Attributes:
        spec: which weights.
        expected: the path that was looked for.
    """

    def __init__(self, message: str, spec: WeightsSpec, expected: Path):
        self.spec = spec
        self.expected = expected
        super().__init__(message)


def offline_from_env() -> bool:
    """Whether ``MONOREC_OFFLINE`` turns downloads off (``1``/``true``/``yes``/``on``; unset or ``0`` = on).

    Raises:
        CommandError: another value.
    """
    value = os.environ.get(OFFLINE_ENV, "").strip().lower()
    if value not in _ENV_TRUE + _ENV_FALSE:
        raise CommandError(f"{OFFLINE_ENV}={os.environ[OFFLINE_ENV]!r}: expected 1 or 0 (true/false, yes/no, on/off)")
    return value in _ENV_TRUE


def hub_checkpoint_dir() -> Path:
    """Torch's hub cache folder for weights: ``torch.hub.get_dir()/checkpoints``.

    That is ``$TORCH_HOME/hub/checkpoints`` (by default
    ``~/.cache/torch/hub/checkpoints``), where torchvision itself puts them.
    """
    return Path(torch.hub.get_dir()) / "checkpoints"


def resolve_weights(
    spec: WeightsSpec, explicit: Optional[PathLike] = None, *, offline: bool = False, progress: bool = True
) -> Path:
    """The weights file to load: ``explicit`` when given, else the cache file (downloaded when missing).

    Args:
        spec: which weights (:data:`RESNET18_IMAGENET`, :data:`MASKRCNN_COCO`, :data:`VGG16_IMAGENET`).
        explicit: the config's file (``None`` = torch's cache).
        offline: never download (``runtime.offline``); ``MONOREC_OFFLINE=1`` turns it on too.
        progress: show torch.hub's progress bar (stderr) while downloading.

    Returns:
        An existing file.

    Raises:
        WeightsError: ``explicit`` is not a file; the cache file is missing offline; the download
            failed or its checksum did not match (nothing is left under the final name).
    """
    if explicit is not None:
        path = Path(explicit).expanduser()
        if not path.is_file():
            raise WeightsError(
                f"{spec.title} weights not found: {spec.config_key} = {explicit} is not a file. Give the path "
                f"of torchvision's {spec.file_name} ({spec.url}), or set {spec.config_key}: {spec.cache_value} "
                f"to use torch's cache ({hub_checkpoint_dir()}, downloaded there when missing).",
                spec,
                path,
            )
        return path
    path = hub_checkpoint_dir() / spec.file_name
    if path.is_file():
        return path
    if offline or offline_from_env():
        raise WeightsError(
            f"{spec.title} weights not found: expected {path} (torch's hub cache, $TORCH_HOME/hub/checkpoints). "
            f"Nothing is downloaded offline ({OFFLINE_KEY}: true, set by --offline or {OFFLINE_ENV}=1): run once "
            f"online to download {spec.url} there, copy that file into {path.parent} from a machine with internet, "
            f"or give a file with --set {spec.config_key}=PATH.",
            spec,
            path,
        )
    download(spec, path, progress=progress)
    return path


def download(spec: WeightsSpec, path: Path, *, progress: bool = True) -> None:
    """Fetch ``spec.url`` to ``path`` through ``torch.hub.download_url_to_file``, checking the name's SHA-256 prefix.

    torch.hub writes ``<path>.<uuid>.partial``, moves it to ``path`` only when
    complete and matching, and removes it on any error; so a failed download
    leaves ``path`` absent.

    Raises:
        WeightsError: the server could not be reached, the transfer broke, or the checksum differs.
        OSError: the cache folder cannot be written (e.g. disk full), naming the path.
    """
    what = f"{spec.title} weights: download of {spec.url} to {path}"
    advice = (
        f"rerun, copy the file there from a machine with internet, or give a file with --set {spec.config_key}=PATH"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    print(f'Downloading: "{spec.url}" to {path}', file=sys.stderr)  # torch.hub's line (it writes it to stdout)
    try:
        torch.hub.download_url_to_file(spec.url, str(path), spec.hash_prefix, progress=progress)
    except urllib.error.URLError as exc:  # includes HTTPError; before OSError (URLError is one)
        raise WeightsError(f"{what} failed: {exc.reason}; {advice}", spec, path) from None
    except (http.client.HTTPException, ConnectionError, TimeoutError) as exc:
        raise WeightsError(f"{what} broke off: {exc!r}; {advice}", spec, path) from None
    except RuntimeError as exc:  # torch.hub: 'invalid hash value (expected "...", got "...")'
        raise WeightsError(
            f"{what} refused: the file's SHA-256 does not match the name ({exc}): an incomplete or altered "
            f"transfer; nothing was kept; {advice}",
            spec,
            path,
        ) from None


def load_state_dict(path: PathLike, spec: WeightsSpec) -> dict[str, torch.Tensor]:
    """Read a weights file as a state dict, on the CPU, without running pickled code.

    Files saved as ``{"state_dict": ...}`` or ``{"model": ...}`` are unwrapped.

    Raises:
        WeightsError: unreadable file, or not a mapping of tensors.
    """
    path = Path(path)
    try:
        # weights_only: a weights file needs no pickled objects, and refusing
        # them means a tampered file cannot run code.
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad file
        raise WeightsError(f"cannot read {spec.title} weights {path}: {exc}", spec, path) from None
    for wrapper in ("state_dict", "model"):
        if isinstance(state, Mapping) and isinstance(state.get(wrapper), Mapping):
            state = state[wrapper]
    if not isinstance(state, Mapping) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise WeightsError(f"{path} is not a state dict of {spec.title} weights", spec, path)
    return dict(state)


def load_into(module: torch.nn.Module, state: Mapping[str, torch.Tensor], spec: WeightsSpec, path: PathLike) -> None:
    """``module.load_state_dict(state, strict=True)`` with a :class:`WeightsError` on mismatch."""
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[:3]
        raise WeightsError(
            f"{path} does not hold {spec.title} weights (expected torchvision's {spec.file_name}): " + " ".join(first),
            spec,
            Path(path),
        ) from None
